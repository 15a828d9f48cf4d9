"""The water level and the tide range a dive flies in (``--water-level``, ``--tide-range``).

A raster's depths are below its vertical datum; at water level W (m above the datum) the water
is d + W deep. Depth legs are computed for W; the validator replays the whole range, each
finding naming the level it fails at. The site is a synthetic one with its seafloor made flat
(20 m below the datum), so every expected number is plain arithmetic."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lxml import etree

from auvmission.planners.plan import SurveyPlan
from auvmission.predive.export import export_plan
from auvmission.predive.validate import validate, validate_file
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

from cli.cli_helpers import ROOT, assert_clean_error, run

FLOOR_M = 20.0
X0, Y0 = 358000.0, 4680000.0  # make_site's default top-left corner
LEGS = [(X0 + 200, Y0 - 200), (X0 + 450, Y0 - 200), (X0 + 450, Y0 - 300)]


@pytest.fixture(scope="module")
def site():
    return make_site(rows=120, cols=120, seed=3).bathymetry


@pytest.fixture(scope="module")
def flat(site):
    from dataclasses import replace

    return replace(site, depth=np.full(site.depth.shape, FLOOR_M))


@pytest.fixture(scope="module")
def flat_tif(flat, tmp_path_factory):
    return flat.save(tmp_path_factory.mktemp("tide") / "flat.tif")


def plan_of(bathy_path=None):
    return SurveyPlan(np.array(LEGS, dtype=float), "EPSG:32619", vehicle="bluerov2",
                      bathymetry_path=None if bathy_path is None else str(bathy_path))


def depth_legs(mission):
    return [w for w in mission.waypoints if w.mode == "depth"]


def test_depth_legs_pass_at_the_water_level_and_fail_at_the_lowest(flat):
    rov = load_vehicle("bluerov2")
    from auvmission.mission.model import Mission

    m = Mission.from_plan(plan_of(), rov, flat)
    assert all(w.depth_m == pytest.approx(FLOOR_M - rov.survey_altitude_m)
               for w in depth_legs(m))
    at_w = validate(m, flat, rov)
    assert "altitude_below_min" not in at_w.rules_fired()
    assert "water_level_m" not in at_w.to_dict()  # the datum, no tide: as before

    rep = validate(m, flat, rov, water_level_m=0.0, tide_range_m=(-1.5, 6.5))
    low = [f for f in rep.findings if f.rule == "altitude_below_min"]
    assert low and not rep.passed
    f = low[0]
    assert f.water_level_m == -1.5
    # at the lowest water the vehicle, held 18 m below the surface, is 0.5 m off the seafloor
    assert f.measured == pytest.approx(FLOOR_M - 1.5 - (FLOOR_M - rov.survey_altitude_m))
    assert f.message.startswith("at the lowest water, 1.50 m below the datum: altitude 0.50 m")
    assert f.to_dict()["water_level_m"] == -1.5
    # the imaging altitude at the highest water: 8.5 m over the payload's 8 m
    high = [f for f in rep.findings if f.rule == "imaging_altitude" and f.water_level_m == 6.5]
    assert high and high[0].measured == pytest.approx(8.5)
    assert high[0].message.startswith("at the highest water, 6.50 m above the datum: imaging at")
    assert "above the payload's 8.00 m" in high[0].message
    # the totals and the profile are the replay at the water level
    assert rep.totals["min_altitude_m"] == pytest.approx(at_w.totals["min_altitude_m"])
    assert rep.totals["min_altitude_low_water_m"] == pytest.approx(0.5, abs=1e-6)
    d = json.loads(rep.to_json())
    assert d["water_level_m"] == 0.0 and d["tide_range_m"] == 8.0
    assert (d["tide_low_m"], d["tide_high_m"]) == (-1.5, 6.5)
    assert "water level 0.00 m above the datum" in rep.to_text()
    from auvmission.predive.report import render

    page = render(rep, flat, rov).replace("\u00a0", " ")
    assert "0 m above datum" in page and "tide range 8.00 m" in page


def test_one_level_without_a_range_is_named_too(flat):
    from auvmission.mission.model import Mission

    rov = load_vehicle("bluerov2")
    m = Mission.from_plan(plan_of(), rov, flat)
    rep = validate(m, flat, rov, water_level_m=-1.5)
    f = [f for f in rep.findings if f.rule == "altitude_below_min"][0]
    assert f.message.startswith("at the water level, 1.50 m below the datum:")
    assert rep.to_dict()["tide_range_m"] == 0.0


def test_a_dive_within_the_range_passes_and_names_no_level(flat):
    rov = load_vehicle("bluerov2")
    from auvmission.mission.model import Mission

    m = Mission.from_plan(plan_of(), rov, flat, water_level_m=0.5)
    rep = validate(m, flat, rov, water_level_m=0.5, tide_range_m=(0.2, 1.0))
    assert rep.passed, rep.to_text()
    assert not [f for f in rep.findings if f.rule in ("altitude_below_min", "imaging_altitude")]


def test_depth_rating_at_the_highest_water(flat):
    """An altitude leg follows the seafloor: its depth grows with the water level."""
    from dataclasses import replace

    from auvmission.mission.model import Mission

    sparus = load_vehicle("sparus2")
    shallow = replace(sparus, max_depth_m=18.0)
    m = Mission.from_plan(plan_of(), sparus, flat, vertical_mode="altitude")
    assert {w.mode for w in m.waypoints[1:-1]} == {"altitude"}
    assert "depth_beyond_rating" not in validate(m, flat, shallow).rules_fired()
    rep = validate(m, flat, shallow, tide_range_m=(0.0, 2.0))
    deep = [f for f in rep.findings if f.rule == "depth_beyond_rating"]
    assert deep and deep[0].water_level_m == 2.0
    assert deep[0].measured == pytest.approx(FLOOR_M + 2.0 - sparus.survey_altitude_m)


@pytest.mark.parametrize("w", [0.0, 0.8, -1.2])
def test_exported_depths_shift_by_the_water_level(flat, tmp_path, w):
    from pymavlink import mavwp

    rov = load_vehicle("bluerov2")
    out = tmp_path / "dive.waypoints"
    res = export_plan(plan_of(), rov, flat, out, water_level_m=w, tide_range_m=(w - 0.3, w + 0.3))
    assert res.report.passed, res.report.to_text()
    loader = mavwp.MAVWPLoader()
    loader.load(str(out))
    z = [loader.wp(i).z for i in range(1, loader.count()) if loader.wp(i).command == 16
         and loader.wp(i).frame == 3]
    assert z  # negative z: metres below the surface, 20 m + W of water less the 2 m altitude
    assert z == pytest.approx([-(FLOOR_M + w - 2.0)] * len(z), abs=1e-6)

    sparus = load_vehicle("sparus2")
    xml = tmp_path / "dive.xml"
    export_plan(plan_of(), sparus, flat, xml, vertical_mode="depth", water_level_m=w)
    tree = etree.parse(str(xml))
    steps = tree.findall(".//mission_step/maneuver")
    depths = [float(m.findtext("final_depth")) for m in steps
              if m.findtext("heave_mode") == "0" and float(m.findtext("final_depth")) > 0]
    assert depths == pytest.approx([FLOOR_M + w - 3.0] * len(depths), abs=1e-6)


def test_the_file_replayed_over_the_tide(flat, tmp_path):
    rov = load_vehicle("bluerov2")
    out = tmp_path / "dive.waypoints"
    export_plan(plan_of(), rov, flat, out)
    rep = validate_file(out, flat, rov, tide_range_m=(-1.5, 0.0))
    assert [f.water_level_m for f in rep.findings if f.rule == "altitude_below_min"] == [-1.5]


def test_planners_hold_the_depth_limits_over_the_range(site):
    from auvmission.pipeline import build_problem

    rov = load_vehicle("bluerov2")
    p = build_problem(site, rov, 300.0, seed=0, water_level_m=0.5, tide_range_m=(-1.0, 2.0))
    c = p.constraints
    assert c.tide_m == (-1.0, 2.0)
    assert c.min_seafloor_depth_m == pytest.approx(rov.survey_altitude_m
                                                   + rov.min_operating_depth_m + 1.0)
    assert c.max_seafloor_depth_m == pytest.approx(rov.max_depth_m + rov.survey_altitude_m - 2.0)
    assert c.with_incline_margin(0.5).min_seafloor_depth_m == c.min_seafloor_depth_m
    assert build_problem(site, rov, 300.0, seed=0).constraints.tide_m is None


def test_levels_checked():
    from auvmission.core.errors import InputError
    from auvmission.mission.model import water_levels

    assert water_levels() == (0.0, 0.0, 0.0)
    assert water_levels(0.4) == (0.4, 0.4, 0.4)
    assert water_levels(0.4, (-1, 2)) == (0.4, -1.0, 2.0)
    for args in ((0.0, (2, 1)), (3.0, (-1, 1)), (float("nan"), None), ("x", None)):
        with pytest.raises(InputError):
            water_levels(*args)


# ------------------------------------------------------------------------------ the commands
def test_info_says_the_vertical_datum_is_unknown():
    res = run("info", ROOT / "samples" / "duxbury_hull_5m.tif")
    assert res.exit_code == 0, res.output
    line = [ln for ln in res.output.splitlines() if ln.startswith("vertical datum")]
    assert line and "unknown (depths are taken as below the sea surface at --water-level 0)" \
        in line[0]


def test_info_names_a_datum_from_the_metadata(tmp_path):
    import rasterio
    from affine import Affine

    path = tmp_path / "mllw.tif"
    with rasterio.open(path, "w", driver="GTiff", width=8, height=8, count=1, dtype="float32",
                       crs="EPSG:32619", transform=Affine(5, 0, X0, 0, -5, Y0)) as dst:
        dst.write(np.full((8, 8), 12.0, dtype="float32"), 1)
        dst.update_tags(VERTICAL_DATUM="MLLW")
    res = run("info", path, "--values", "depth")
    assert res.exit_code == 0, res.output
    assert "vertical datum   MLLW (from metadata VERTICAL_DATUM)" in res.output


def test_validate_over_the_tide_from_the_command_line(flat_tif, tmp_path):
    plan = tmp_path / "plan.geojson"
    plan_of(flat_tif).save(plan)
    js = tmp_path / "rep.json"
    res = run("validate", plan, "--vehicle", "bluerov2", "--bathy", flat_tif,
              "--tide-range=-1.5,0", "--json", js)
    assert res.exit_code == 1, res.output
    assert "at the lowest water, 1.50 m below the datum: altitude 0.50 m" in res.output
    d = json.loads(js.read_text())
    assert d["water_level_m"] == 0.0 and d["tide_range_m"] == 1.5
    assert run("validate", plan, "--vehicle", "bluerov2", "--bathy", flat_tif,
               "--water-level", "0.4", "--tide-range", "0.2,1").exit_code == 0


@pytest.mark.parametrize("args, words", [
    (["--tide-range", "2,1"], "LOW 2 is above HIGH 1"),
    (["--tide-range", "1"], "give LOW,HIGH"),
    (["--tide-range", "a,1"], "--tide-range 'a'"),
    (["--water-level", "deep"], "--water-level 'deep'"),
    (["--water-level", "nan"], "finite number"),
    (["--water-level", "3", "--tide-range=-1,1"], "outside --tide-range -1,1"),
])
@pytest.mark.parametrize("command", ["validate", "export", "plan"])
def test_bad_levels_are_one_line(flat_tif, tmp_path, command, args, words):
    base = {"validate": ["validate", flat_tif, "--vehicle", "bluerov2", "--bathy", flat_tif],
            "export": ["export", flat_tif, "--vehicle", "bluerov2", "-o", tmp_path / "d.csv",
                       "--budget", "300"],
            "plan": ["plan", flat_tif, "--budget", "300", "-o", tmp_path / "p.geojson"]}[command]
    assert_clean_error(run(*base, *args), words)


@pytest.mark.parametrize("command", ["upload", "campaign"])
def test_bad_levels_refused_by_upload_and_campaign(flat_tif, tmp_path, command):
    base = {"upload": ["upload", tmp_path / "d.waypoints", "--connect", "udpin:0.0.0.0:14550",
                       "--bathy", flat_tif, "--vehicle", "bluerov2"],
            "campaign": ["campaign", flat_tif, "--budget", "300", "-o", tmp_path / "c"]}[command]
    assert_clean_error(run(*base, "--water-level", "2", "--tide-range", "0,1"),
                       "outside --tide-range 0,1")
    assert "--tide-range LOW,HIGH" in run(command, "--help").output


def test_a_plan_records_its_water_levels_and_export_uses_them(tmp_path):
    """`plan --water-level` is recorded in the plan file; exporting or validating that plan
    without the options uses it (the depth legs are those of the level it was planned for),
    and an option given again overrides it."""
    from pymavlink import mavutil, mavwp

    def nav_z(path):  # read back with pymavlink's own loader
        wl = mavwp.MAVWPLoader()
        wl.load(str(path))
        return np.array([wl.wp(i).z for i in range(1, wl.count())  # after home
                         if wl.wp(i).command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT])

    site, _ = make_site(rows=60, cols=60, seed=3).save(tmp_path)
    plan = tmp_path / "plan.geojson"
    res = run("plan", site, "--vehicle", "bluerov2", "--budget", 300, "--iterations", 60,
              "--restarts", 1, "--water-level", "1.2", "--tide-range", "0.5,1.6", "-o", plan)
    assert res.exit_code == 0, res.output
    props = json.loads(plan.read_text())["features"][0]["properties"]
    assert props["water_level_m"] == 1.2 and props["tide_range_m"] == [0.5, 1.6]
    depths = {}
    for name, extra in (("recorded", ()), ("datum", ("--water-level", "0")),
                        ("again", ("--water-level", "1.2", "--tide-range", "0.5,1.6"))):
        out = tmp_path / f"{name}.waypoints"
        res = run("export", plan, "--vehicle", "bluerov2", "-o", out, *extra)
        assert res.exit_code == 0, res.output
        depths[name] = nav_z(out)
    np.testing.assert_allclose(depths["recorded"], depths["again"])
    # planned for 1.2 m of extra water: the legs sit 1.2 m deeper than at the datum's level
    assert np.allclose(np.abs(depths["recorded"]) - np.abs(depths["datum"]), 1.2, atol=0.02)
    rep = tmp_path / "rep.json"
    res = run("validate", plan, "--vehicle", "bluerov2", "--json", rep)
    assert res.exit_code in (0, 1), res.output
    rec = json.loads(rep.read_text())
    assert rec["water_level_m"] == 1.2 and rec["tide_low_m"] == 0.5 and rec["tide_high_m"] == 1.6
