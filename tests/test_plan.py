import json

import numpy as np
import pytest

from auvmission.core.errors import InputError, OutputExistsError
from auvmission.planners.plan import SurveyPlan

WP = np.array([[358000.0, 4678000.0], [358300.0, 4678400.0], [358900.0, 4678400.0]])


def test_geojson_roundtrip_is_rfc7946_and_keeps_metadata(tmp_path):
    p = SurveyPlan(WP, "EPSG:32619", planner="rrt", params={"k": np.int64(50), "p": 0.8},
                   seed=7, budget_m=2500.0, vehicle="sparus2", bathymetry_sha256="ab" * 32,
                   metrics={"m_k": np.float64(3.5), "m_h": float("nan")})
    out = p.save(tmp_path / "plan.geojson")
    obj = json.loads(out.read_text())  # plain JSON, as QGIS reads it
    feat = obj["features"][0]
    assert obj["type"] == "FeatureCollection" and feat["geometry"]["type"] == "LineString"
    lon, lat = np.array(feat["geometry"]["coordinates"]).T
    assert (-71 < lon).all() and (lon < -70).all() and (42 < lat).all() and (lat < 43).all()
    props = feat["properties"]
    assert props["metrics"]["m_h"] is None and props["params"]["k"] == 50
    q = SurveyPlan.load(out)
    np.testing.assert_allclose(q.waypoints, WP, atol=1e-4)
    assert (q.planner, q.seed, q.budget_m, q.vehicle, q.crs) == ("rrt", 7, 2500.0, "sparus2",
                                                                 "EPSG:32619")
    assert q.length_m == pytest.approx(500.0 + 600.0)
    with pytest.raises(OutputExistsError):
        p.save(out)


def test_linestring_drawn_elsewhere_is_projected_to_its_utm_zone():
    obj = {"type": "Feature", "properties": {}, "geometry": {"type": "LineString",
           "coordinates": [[-70.72, 42.24], [-70.71, 42.245]]}}
    p = SurveyPlan.from_geojson(obj)
    assert p.crs == "EPSG:32619" and p.length_m == pytest.approx(994.7, rel=0.002)  # geodesic 994.8 m


def test_bad_plan_files(tmp_path):
    with pytest.raises(InputError, match="no such plan"):
        SurveyPlan.load(tmp_path / "missing.geojson")
    bad = tmp_path / "bad.geojson"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        SurveyPlan.load(bad)
    bad.write_text(json.dumps({"type": "FeatureCollection", "features": []}))
    with pytest.raises(InputError, match="no LineString"):
        SurveyPlan.load(bad)
    with pytest.raises(InputError, match="fewer than 2"):
        SurveyPlan.from_geojson({"type": "Feature", "properties": {}, "geometry": {
            "type": "LineString", "coordinates": [[-70.7, 42.2]]}})
