"""Field geometry on synthetic sites with known answers: zones and areas read from GeoJSON and a
QGroundControl geofence, exact clearance and its raster pre-filter, the drift corridor, and the
constraints that use them."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import shapely
from affine import Affine
from shapely.geometry import Polygon

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import Constraints
from auvmission.motion.corridor import Corridor, exact_extremes
from auvmission.core.errors import InputError
from auvmission.motion.field import Drift, FieldGeometry, Zone, drift_corridor, read_area, read_zones
from auvmission.core.geo import parse_crs, to_lonlat
from auvmission.vehicle.profile import load_vehicle

CRS = parse_crs("EPSG:32619")
X0, Y0 = 358000.0, 4679000.0
CELL = 5.0


def grid(depth, cell=CELL):
    rows = depth.shape[0]
    return Bathymetry.from_array(depth, Affine(cell, 0, X0, 0, -cell, Y0 + rows * cell), CRS,
                                 values="depth")


def lonlat_ring(pts):
    pts = np.asarray(pts, dtype=float)
    lon, lat = to_lonlat(CRS, pts[:, 0] + X0, pts[:, 1] + Y0)
    ring = [[float(a), float(b)] for a, b in zip(lon, lat)]
    return ring + [ring[0]]


def square(x, y, size):
    return [(x, y), (x + size, y), (x + size, y + size), (x, y + size)]


def write_geojson(path, polys, names=None):
    feats = [{"type": "Feature", "properties": {"name": (names or [None] * len(polys))[i]},
              "geometry": {"type": "Polygon", "coordinates": [lonlat_ring(p)]}}
             for i, p in enumerate(polys)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def exact_nav(v):
    return dataclasses.replace(v, nav_drift_pct=0.0, initial_position_error_m=0.0)


# ---------------------------------------------------------------------- reading
def test_geojson_zones_are_projected_and_named(tmp_path):
    p = write_geojson(tmp_path / "z.geojson", [square(100, 100, 50), square(300, 200, 20)],
                      ["moorings", None])
    zones = read_zones(p, CRS)
    assert [z.name for z in zones] == ["moorings", "feature 2"]
    assert zones[0].geometry.area == pytest.approx(2500, rel=1e-3)
    assert zones[0].geometry.contains(shapely.Point(X0 + 125, Y0 + 125))


def test_qgroundcontrol_geofence_gives_area_and_zones(tmp_path):
    lon, lat = to_lonlat(CRS, np.array([X0 + 250]), np.array([Y0 + 250]))
    inc = lonlat_ring(square(0, 0, 500))
    exc = lonlat_ring(square(50, 50, 40))
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"items": []}, "rallyPoints": {"version": 2, "points": []},
            "geoFence": {"version": 2,
                         "polygons": [{"inclusion": True, "version": 1,
                                       "polygon": [[q[1], q[0]] for q in inc[:-1]]},
                                      {"inclusion": False, "version": 1,
                                       "polygon": [[q[1], q[0]] for q in exc[:-1]]}],
                         "circles": [{"inclusion": False, "version": 1,
                                      "circle": {"center": [float(lat[0]), float(lon[0])],
                                                 "radius": 30.0}}]}}
    path = tmp_path / "fence.plan"
    path.write_text(json.dumps(plan))
    area = read_area(path, CRS)
    assert area.area == pytest.approx(500 * 500, rel=1e-3)
    zones = read_zones(path, CRS)
    assert len(zones) == 2
    circle = zones[1].geometry
    assert circle.area == pytest.approx(np.pi * 30 ** 2, rel=0.01)
    assert circle.centroid.distance(shapely.Point(X0 + 250, Y0 + 250)) < 0.5


@pytest.mark.parametrize("obj, fragment", [
    ({"type": "Point", "coordinates": [-70.7, 42.2]}, "polygons or multipolygons"),
    ({"type": "Polygon", "coordinates": [[[0, 0], [1, 1], [1, 0], [0, 1], [0, 0]]]},
     "not a valid polygon"),
    ({"type": "Polygon", "coordinates": [[[358000, 4679000], [358100, 4679000],
                                          [358100, 4679100], [358000, 4679000]]]}, "lon/lat"),
    ({"no": "type"}, "not a GeoJSON object"),
])
def test_bad_zone_files_are_refused_clearly(tmp_path, obj, fragment):
    p = tmp_path / "bad.geojson"
    p.write_text(json.dumps(obj))
    with pytest.raises(InputError, match=fragment) as info:
        read_zones(p, CRS)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


# ---------------------------------------------------------------------- clearance
@pytest.fixture(scope="module")
def flat():
    return grid(np.full((100, 100), 30.0))


@pytest.fixture(scope="module")
def field_geom():
    zone = Polygon(np.array(square(200, 200, 60)) + [X0, Y0])
    area = Polygon(np.array(square(20, 20, 460)) + [X0, Y0])
    return FieldGeometry(crs=CRS, area=area, zones=(Zone("z", zone),), buffer_m=10.0)


def test_clearance_is_exact(field_geom):
    pts = np.array([[X0 + 230, Y0 + 230], [X0 + 200 - 25, Y0 + 230], [X0 + 30, Y0 + 100],
                    [X0 + 5, Y0 + 100]])
    c = field_geom.clearance(pts)
    np.testing.assert_allclose(c, [-30 - 10, 25 - 10, 10, -15])
    assert field_geom.zone_clearance(pts[:1])[0] == pytest.approx(-40)
    assert field_geom.area_clearance(pts[3:])[0] == pytest.approx(-15)
    # a leg passing the zone's corner keeps the distance of its nearest point
    # a leg passing the zone's corner (200, 260): clearance is its nearest point's
    leg = field_geom.leg_clearance(np.array([[X0 + 150, Y0 + 290]]),
                                   np.array([[X0 + 190, Y0 + 330]]))
    # the corner's foot on the leg is (160, 300), 40 * sqrt(2) away; less the 10 m buffer
    assert leg[0] == pytest.approx(40 * np.sqrt(2) - 10)


def test_clearance_raster_is_a_safe_prefilter(flat, field_geom):
    raster = field_geom.clearance_raster(flat)
    rng = np.random.default_rng(0)
    x0, y0, x1, y1 = flat.bounds
    pts = np.column_stack([rng.uniform(x0, x1, 4000), rng.uniform(y0, y1, 4000)])
    _, r, c = flat.lookup(pts[:, 0], pts[:, 1])
    exact = field_geom.clearance(pts)
    pre = raster[r, c] - 1.5 * CELL  # what the constraints trust without the exact check
    trusted = pre >= 0
    assert trusted.sum() > 1000
    assert (exact[trusted] >= pre[trusted] - 1e-9).all()


def test_a_leg_that_clips_a_zone_corner_between_samples_is_refused(flat):
    # a zone corner poking 0.4 m into a leg, between two samples (every 2.5 m)
    tri = Polygon([(X0 + 251.0, Y0 + 250.4), (X0 + 252.0, Y0 + 255), (X0 + 250.0, Y0 + 255)])
    fg = FieldGeometry(crs=CRS, zones=(Zone("spike", tri),), buffer_m=0.0)
    c = Constraints(flat, exact_nav(load_vehicle("sparus2")), field=fg, zone_margin_m=0.0)
    p0, p1 = np.array([X0 + 200, Y0 + 250]), np.array([X0 + 300, Y0 + 250])
    assert c.leg_reason(p0, p1, count=False) is None  # 0.4 m clear
    p1b = p1 + [0, 0.8]  # now the leg passes through the corner
    assert c.leg_reason(p0, p1b, count=False) == "inside_no_go_zone"
    ok = c.legs_valid(np.array([p0, p0]), np.array([p1, p1b]), count=False)
    assert ok.tolist() == [True, False]


# ---------------------------------------------------------------------- drift corridor
@pytest.fixture(scope="module")
def rough():
    rng = np.random.default_rng(3)
    d = 20 + np.cumsum(rng.normal(0, 0.4, (80, 80)), axis=0)
    d[30:34, 50:54] = np.nan  # a hole in the survey
    return grid(d)


def test_band_filters_are_never_less_cautious_than_the_exact_bound(rough):
    rng = np.random.default_rng(4)
    x0, y0, x1, y1 = rough.bounds
    pts = np.column_stack([rng.uniform(x0 + 30, x1 - 30, 500), rng.uniform(y0 + 30, y1 - 30, 500)])
    r = rng.uniform(0, 20, 500)
    sh_b, dp_b, ok_b = Corridor(rough).extremes(pts, r)
    sh_e, dp_e, ok_e = exact_extremes(rough, pts, r)
    assert (ok_b <= ok_e).all()  # known by the bands -> known exactly
    both = ok_b & ok_e
    assert (sh_b[both] <= sh_e[both] + 1e-9).all() and (dp_b[both] >= dp_e[both] - 1e-9).all()
    # 50 m east of the hole's centre its nearest cell centres are 42.5 m away: a radius of 40 m
    # (reach 40 + sqrt(2) x 5 m) sees it, one of 30 m does not
    point = np.array([[X0 + 52 * CELL + 50.0, Y0 + (80 - 32) * CELL]])
    for r, seen in ((40.0, True), (30.0, False)):
        _, _, ok = exact_extremes(rough, point, np.array([r]))
        assert (not ok[0]) == seen, r


def test_drift_radius_grows_with_the_distance_flown():
    d = Drift.of(load_vehicle("sparus2"))
    assert d.radius(0.0) == pytest.approx(5.0)
    assert d.radius(2500.0) == pytest.approx(5.0 + 25.0)
    corridor = drift_corridor(np.array([[0, 0], [100, 0], [100, 100]], float), d)
    assert corridor.contains(shapely.Point(50, 5.9)) and not corridor.contains(shapely.Point(50, 7))


def test_constraints_keep_the_corridor_clear_of_unknown_seafloor(rough):
    v = load_vehicle("sparus2")
    c = Constraints(rough, v)
    hole = np.array([X0 + 52 * CELL, Y0 + (80 - 32) * CELL])
    near = hole + [30.0, 0.0]
    assert c.state_valid(near[None, :], along_m=0.0)[0]  # 5 m of uncertainty at launch: fine
    # after 2500 m the radius is 30 m, the hole 30 m away: not safe
    assert c.state_reasons(near[None, :], along_m=2500.0)[0] == "unsafe_within_drift"
    assert Constraints(rough, exact_nav(v)).state_valid(near[None, :], along_m=2500.0)[0]


# ---------------------------------------------------------------------- on the raster
def swapped_geojson(path, polys, names):
    """Zones written [lat, lon] where GeoJSON wants [lon, lat] (the usual mistake)."""
    feats = [{"type": "Feature", "properties": {"name": n},
              "geometry": {"type": "Polygon",
                           "coordinates": [[[lat, lon] for lon, lat in lonlat_ring(p)]]}}
             for p, n in zip(polys, names)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


@pytest.fixture(scope="module")
def small():
    return grid(np.full((100, 100), 20.0))  # 500 x 500 m from (X0, Y0)


def test_zones_on_the_raster_give_no_warning(small, tmp_path):
    from auvmission.motion.field import check_field_on_raster, field_geometry

    on = write_geojson(tmp_path / "on.geojson", [square(100, 100, 50)], ["moorings"])
    # just off the edge, but its buffer reaches onto the raster: it still keeps the plan clear
    beside = write_geojson(tmp_path / "beside.geojson", [square(505, 100, 50)], ["beside"])
    fg = field_geometry(CRS, avoid=[on, beside], buffer_m=10.0)
    assert check_field_on_raster(fg, small.bounds, small.crs) == []
    assert check_field_on_raster(None, small.bounds) == []


def test_a_zone_off_the_raster_is_named_with_its_distance_and_the_swap(small, tmp_path):
    from auvmission.motion.field import check_field_on_raster, field_geometry

    swapped = swapped_geojson(tmp_path / "swapped.geojson", [square(100, 100, 50)],
                              ["moorings"])
    far = write_geojson(tmp_path / "far.geojson", [square(3000, 100, 50)], ["other site"])
    ok = write_geojson(tmp_path / "ok.geojson", [square(100, 100, 50)], ["fine"])
    fg = field_geometry(CRS, avoid=[swapped, far, ok], buffer_m=10.0)
    warnings = check_field_on_raster(fg, small.bounds, small.crs)
    assert len(warnings) == 2
    w_swap, w_far = warnings
    assert w_swap.startswith(f"{swapped}: no-go zone 'moorings' lies entirely off the raster")
    assert "km from it" in w_swap and "are lat and lon swapped?" in w_swap
    assert w_far.startswith(f"{far}: no-go zone 'other site'") and "2.5 km from it" in w_far
    assert "swapped" not in w_far  # exchanged, it would not be on the raster either
    assert "42." in w_far and "N" in w_far  # where the raster is, to compare with


def test_an_area_off_the_raster_is_refused(small, tmp_path):
    from auvmission.motion.field import check_field_on_raster, field_geometry

    area = swapped_geojson(tmp_path / "area.geojson", [square(0, 0, 400)], ["area"])
    fg = field_geometry(CRS, area=area)
    with pytest.raises(InputError, match="the operating area lies entirely off the raster") as e:
        check_field_on_raster(fg, small.bounds, small.crs)
    assert "are lat and lon swapped?" in str(e.value) and str(area) in str(e.value)
    inside = write_geojson(tmp_path / "inside.geojson", [square(0, 0, 400)])
    assert check_field_on_raster(field_geometry(CRS, area=inside), small.bounds) == []
