"""Launch and recovery, the operating area, no-go zones and navigation drift through the real
commands, on the 200 x 200 Duxbury crop: the one-step export a field team runs, the rules the
validator adds (each with a crafted mission and its clean twin) and the refusals."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from cli_helpers import CROP, assert_clean_error, run
from lxml import etree

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.geo import to_lonlat
from auvmission.planners.plan import SurveyPlan


@pytest.fixture(scope="module")
def bathy():
    return Bathymetry.open(CROP)


def lonlat(bathy, x, y):
    lon, lat = to_lonlat(bathy.crs, np.array([x]), np.array([y]))
    return float(lat[0]), float(lon[0])


def polygon_file(path, bathy, rings_xy, names=None):
    feats = []
    for i, ring in enumerate(rings_xy):
        pts = [lonlat(bathy, x, y)[::-1] for x, y in ring]
        feats.append({"type": "Feature", "properties": {"name": (names or [f"zone {i}"])[i]},
                      "geometry": {"type": "Polygon", "coordinates": [pts + [pts[0]]]}})
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def box(x, y, w, h):
    return [(x, y), (x + w, y), (x + w, y + h), (x, y + h)]


@pytest.fixture(scope="module")
def site(bathy, tmp_path_factory):
    """The crop's corner coordinates, a launch, a no-go zone and an operating area."""
    folder = tmp_path_factory.mktemp("field")
    x0, y0, x1, y1 = bathy.bounds
    launch_xy = (x0 + 500.0, y0 + 500.0)
    zones = polygon_file(folder / "zones.geojson", bathy,
                         [box(x0 + 560, y0 + 560, 120, 120)], ["moorings"])
    area = polygon_file(folder / "area.geojson", bathy, [box(x0 + 60, y0 + 60, 880, 880)])
    lat, lon = lonlat(bathy, *launch_xy)
    return {"folder": folder, "x0": x0, "y0": y0, "launch": f"{lat:.7f},{lon:.7f}",
            "launch_xy": np.array(launch_xy), "zones": zones, "area": area}


@pytest.fixture(scope="module")
def dive(site):
    """The README's field command on the crop: one-step export with launch, recovery and a zone."""
    out = site["folder"] / "dive.xml"
    res = run("export", CROP, "--vehicle", "sparus2", "--budget", 800, "--launch", site["launch"],
              "--recover", "launch", "--avoid", site["zones"], "--area", site["area"],
              "--iterations", 300, "--restarts", 1, "-o", out,
              "--plan-out", site["folder"] / "plan.geojson")
    assert res.exit_code == 0, res.output
    return out, res


def test_one_step_export_with_launch_recovery_and_zones(site, dive, bathy):
    out, res = dive
    assert "validation: PASS" in res.output and "transit" in res.output
    root = etree.parse(str(out)).getroot()
    assert root[0].tag == "version" and root[0].text == "2.0"
    steps = root.findall("mission_step")
    kinds = [s.find("maneuver").get("type") for s in steps]
    assert kinds[0] == "goto" and "section" in kinds and kinds[-1] == "goto"
    first = steps[0].find("maneuver")
    lat0, lon0 = float(first.findtext("final_latitude")), float(first.findtext("final_longitude"))
    want = [float(v) for v in site["launch"].split(",")]
    assert abs(lat0 - want[0]) < 1e-7 and abs(lon0 - want[1]) < 1e-7
    plan = SurveyPlan.load(site["folder"] / "plan.geojson")
    assert plan.transit_length_m > 0 and plan.length_m <= 800 + 1e-3
    assert np.hypot(*(plan.waypoints[-1] - plan.waypoints[0])) <= 3.0 + 1e-6
    fg = plan.field_geometry()
    assert fg is not None and fg.zones and fg.area is not None and fg.buffer_m == 10.0
    # the file, checked on its own with the same zones and area, passes
    res2 = run("validate", out, "--bathy", CROP, "--vehicle", "sparus2", "--avoid",
               site["zones"], "--area", site["area"])
    assert res2.exit_code == 0, res2.output
    # and the plan's own record is applied when the plan is validated
    res3 = run("validate", site["folder"] / "plan.geojson", "--vehicle", "sparus2")
    assert res3.exit_code == 0, res3.output


def _csv_mission(path, bathy, pts_xy, depth=None):
    """A CSV mission through ``pts_xy`` (altitude legs, or depth legs at ``depth``)."""
    rows = []
    for i, (x, y) in enumerate(pts_xy):
        lat, lon = lonlat(bathy, x, y)
        rows.append({"seq": i, "lat": f"{lat:.9f}", "lon": f"{lon:.9f}", "crs": "EPSG:4326",
                     "mode": "depth" if depth is not None else "altitude",
                     "depth_m": "" if depth is None else depth,
                     "altitude_m": 3.0 if depth is None else "", "speed_m_s": 1.0,
                     "kind": "survey"})
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    return path


@pytest.mark.parametrize("rule, pts, extra", [
    ("inside_no_go_zone", [(520, 620), (720, 620)], ["--avoid", "zones"]),
    ("outside_operating_area", [(100, 500), (20, 500), (20, 400)], ["--area", "area"]),
    ("unsafe_within_drift", [(520, 545), (720, 545)], ["--avoid", "zones"]),
])
def test_each_new_rule_fires_and_its_clean_twin_passes(site, bathy, tmp_path, rule, pts, extra):
    x0, y0 = site["x0"], site["y0"]
    opts = [e if e.startswith("--") else str(site[e]) for e in extra]
    bad = _csv_mission(tmp_path / "bad.csv", bathy, [(x0 + a, y0 + b) for a, b in pts])
    res = run("validate", bad, "--bathy", CROP, "--vehicle", "sparus2", "--json",
              tmp_path / "r.json", *opts)
    assert res.exit_code == 1, res.output
    rules = {f["rule"] for f in json.loads((tmp_path / "r.json").read_text())["findings"]}
    assert rule in rules, res.output
    twin = _csv_mission(tmp_path / "twin.csv", bathy,
                        [(x0 + 300, y0 + 300), (x0 + 400, y0 + 300), (x0 + 400, y0 + 380)])
    res = run("validate", twin, "--bathy", CROP, "--vehicle", "sparus2", *opts)
    assert res.exit_code == 0, res.output


def test_drift_sees_unsurveyed_seafloor_beside_the_track(tmp_path):
    # a hole of nodata 10 m beside a leg: fine without drift, unsafe with it
    with_hole = tmp_path / "hole.tif"
    import rasterio

    with rasterio.open(CROP) as src:
        z = src.read(1)
        prof = src.profile
    z[95:105, 95:105] = -9999.0
    prof.update(nodata=-9999.0)
    with rasterio.open(with_hole, "w", **prof) as dst:
        dst.write(z, 1)
    b = Bathymetry.open(with_hole)
    x0, y0, _, _ = b.bounds
    cx = x0 + 100 * 5.0
    cy = y0 + (200 - 100) * 5.0
    mission = _csv_mission(tmp_path / "m.csv", b, [(cx - 200, cy - 35), (cx + 200, cy - 35)])
    res = run("validate", mission, "--bathy", with_hole, "--vehicle", "sparus2", "--json",
              tmp_path / "r.json")
    findings = json.loads((tmp_path / "r.json").read_text())["findings"]
    assert [f for f in findings if f["rule"] == "unsafe_within_drift"], res.output
    assert not [f for f in findings if f["rule"] == "seafloor_unknown"]


def test_launch_on_land_is_refused_with_the_nearest_flyable_point(site, tmp_path):
    res = run("plan", CROP, "--vehicle", "sparus2", "--budget", 500, "--launch", "10,10",
              "-o", tmp_path / "p.geojson")
    assert_clean_error(res, "outside the raster", "nearest flyable point")
    res = run("plan", CROP, "--vehicle", "sparus2", "--budget", 500, "--launch",
              f"{site['x0'] + 600},{site['y0'] + 600}", "--avoid", site["zones"],
              "-o", tmp_path / "p.geojson")
    assert_clean_error(res, "inside_no_go_zone", "nearest flyable point")
    assert not (tmp_path / "p.geojson").exists()


def test_a_qgroundcontrol_geofence_is_read_as_zones(site, bathy, tmp_path):
    x0, y0 = site["x0"], site["y0"]
    ring = [lonlat(bathy, x0 + a, y0 + b) for a, b in box(560, 560, 120, 120)]
    plan = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
            "mission": {"version": 2, "items": []}, "rallyPoints": {"version": 2, "points": []},
            "geoFence": {"version": 2, "circles": [],
                         "polygons": [{"inclusion": False, "version": 1,
                                       "polygon": [list(p) for p in ring]}]}}
    fence = tmp_path / "fence.plan"
    fence.write_text(json.dumps(plan))
    bad = _csv_mission(tmp_path / "bad.csv", bathy, [(x0 + 520, y0 + 620), (x0 + 720, y0 + 620)])
    res = run("validate", bad, "--bathy", CROP, "--vehicle", "sparus2", "--avoid", fence)
    assert res.exit_code == 1 and "inside_no_go_zone" in res.output


def test_bad_zone_file_is_one_line(site, tmp_path):
    p = tmp_path / "z.geojson"
    p.write_text(json.dumps({"type": "Point", "coordinates": [-70.7, 42.2]}))
    res = run("plan", CROP, "--vehicle", "sparus2", "--budget", 500, "--avoid", p,
              "-o", tmp_path / "p.geojson")
    assert_clean_error(res, "z.geojson", "polygons")


@pytest.fixture(scope="module")
def plan_dive(site):
    """The field export to a QGroundControl .plan for the BlueROV2: its geofence carries the
    operating area and the no-go zone."""
    out = site["folder"] / "dive.plan"
    res = run("export", site["folder"] / "plan.geojson", "--vehicle", "bluerov2", "-o", out)
    return out, res


def test_plan_export_writes_area_and_zones_as_its_geofence(site, dive, plan_dive, bathy):
    from shapely.geometry import Polygon

    from auvmission.motion.field import read_area, read_zones

    out, res = plan_dive
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    fence = doc["geoFence"]
    assert fence["version"] == 2 and fence["circles"] == []
    inclusion = [p for p in fence["polygons"] if p["inclusion"]]
    exclusion = [p for p in fence["polygons"] if not p["inclusion"]]
    assert len(inclusion) == 1 and len(exclusion) == 1
    for p in fence["polygons"]:
        assert p["version"] == 1 and len(p["polygon"]) >= 3
        lat, lon = p["polygon"][0]
        assert 42 < lat < 43 and -71 < lon < -70  # [lat, lon], as QGroundControl lists them
        assert p["polygon"][0] != p["polygon"][-1]  # the ring is not closed
    # read back, they are the plan's own area and zone (to a few cm: 9 decimals of a degree,
    # and the edges between the written vertices drawn straight again)
    own = SurveyPlan.load(site["folder"] / "plan.geojson").field_geometry()
    area = read_area(out, bathy.crs)
    assert area.symmetric_difference(own.area).area < 1e-6 * own.area.area
    (zone,) = read_zones(out, bathy.crs)
    z = own.zones[0].geometry
    assert zone.geometry.symmetric_difference(z).area < 1e-6 * z.area
    x0, y0 = site["x0"], site["y0"]
    assert area.symmetric_difference(Polygon(box(x0 + 60, y0 + 60, 880, 880))).area \
        < 1e-4 * area.area  # and the box the user drew


def test_plan_export_without_a_field_has_an_empty_geofence(tmp_path):
    out = tmp_path / "free.plan"
    res = run("export", CROP, "--vehicle", "bluerov2", "--budget", 500, "--iterations", 200,
              "--restarts", 1, "-o", out)
    assert res.exit_code == 0, res.output
    assert json.loads(out.read_text())["geoFence"] == {"circles": [], "polygons": [], "version": 2}


def test_validate_checks_a_plan_against_its_own_geofence(site, plan_dive, bathy, tmp_path):
    out, _ = plan_dive
    res = run("validate", out, "--bathy", CROP, "--vehicle", "bluerov2")
    assert res.exit_code == 0, res.output
    assert "geofence of" in res.output and "1 no-go zone(s)" in res.output
    # the same mission with a zone over its first survey waypoint in the geofence: refused
    doc = json.loads(out.read_text())
    wps = [it for it in doc["mission"]["items"] if it["command"] == 16]
    lat, lon = wps[1]["params"][4], wps[1]["params"][5]
    d = 0.0004
    doc["geoFence"]["polygons"].append({"inclusion": False, "version": 1, "polygon": [
        [lat - d, lon - d], [lat - d, lon + d], [lat + d, lon + d], [lat + d, lon - d]]})
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc))
    res = run("validate", bad, "--bathy", CROP, "--vehicle", "bluerov2")
    assert res.exit_code == 1 and "inside_no_go_zone" in res.output, res.output
    # --avoid replaces the geofence: with another file's zones only, the new zone is not checked
    res = run("validate", bad, "--bathy", CROP, "--vehicle", "bluerov2", "--avoid", site["zones"])
    assert "inside_no_go_zone" not in res.output and "geofence of" not in res.output


def test_area_holes_are_written_as_exclusion_polygons(bathy):
    from shapely.geometry import Polygon

    from auvmission.motion.field import FieldGeometry, Zone, qgc_geofence

    x0, y0, _, _ = bathy.bounds
    outer = box(x0 + 50, y0 + 50, 800, 800)
    hole = box(x0 + 300, y0 + 300, 100, 100)
    zone_hole = box(x0 + 620, y0 + 620, 20, 20)
    field = FieldGeometry(crs=bathy.crs, area=Polygon(outer, [hole]),
                          zones=(Zone("z", Polygon(box(x0 + 600, y0 + 600, 100, 100),
                                                   [zone_hole])),))
    fence = qgc_geofence(field)
    inclusion = [len(p["polygon"]) for p in fence["polygons"] if p["inclusion"]]
    exclusion = [len(p["polygon"]) for p in fence["polygons"] if not p["inclusion"]]
    assert inclusion == [4] and exclusion == [4, 4]  # the area's hole, the zone (its hole left out)
    assert qgc_geofence(None) == {"circles": [], "polygons": [], "version": 2}


def swapped_file(path, bathy, rings_xy, names):
    """Polygons written [lat, lon] where GeoJSON wants [lon, lat]."""
    feats = [{"type": "Feature", "properties": {"name": n},
              "geometry": {"type": "Polygon", "coordinates": [
                  [list(lonlat(bathy, x, y)) for x, y in ring + ring[:1]]]}}
             for ring, n in zip(rings_xy, names)]
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    return path


def test_plan_warns_of_a_zone_off_the_raster_and_keeps_the_warning(site, tmp_path):
    x0, y0 = site["x0"], site["y0"]
    zones = swapped_file(tmp_path / "swapped.geojson", Bathymetry.open(CROP),
                         [box(x0 + 560, y0 + 560, 120, 120)], ["moorings"])
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--vehicle", "sparus2", "--budget", 400, "--planner", "templates",
              "--iterations", 30, "--restarts", 1, "--avoid", zones, "-o", out)
    assert res.exit_code == 0, res.output
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(lines) == 1, res.stderr
    assert f"{zones}: no-go zone 'moorings' lies entirely off the raster" in lines[0]
    assert "km from it" in lines[0] and "are lat and lon swapped?" in lines[0]
    assert any("moorings" in w for w in SurveyPlan.load(out).warnings)


def test_plan_refuses_an_area_off_the_raster(site, tmp_path):
    x0, y0 = site["x0"], site["y0"]
    area = swapped_file(tmp_path / "area.geojson", Bathymetry.open(CROP),
                        [box(x0 + 60, y0 + 60, 880, 880)], ["area"])
    res = run("plan", CROP, "--budget", 400, "--iterations", 10, "--area", area,
              "-o", tmp_path / "p.geojson")
    assert_clean_error(res, "does not overlap the raster", "are lat and lon swapped?")
    # a box in degrees with the two exchanged, the same
    res = run("plan", CROP, "--budget", 400, "--iterations", 10,
              "--area", "lonlat:42.244,-70.74,42.25,-70.72", "-o", tmp_path / "p.geojson")
    assert_clean_error(res, "are lat and lon swapped?")
