"""The dive's ends through the real commands: `validate` and `upload` take --launch, --recover
and --recover-radius, a plan and a QGroundControl .plan bring their own, and the upload gate
refuses a mission that ends away from the recovery point."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from cli_helpers import ROOT, assert_clean_error, run

from auvmission import formats
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.geo import from_lonlat, to_lonlat
from auvmission.pipeline import parse_point
from auvmission.planners.plan import SurveyPlan

sys.path.insert(0, str(ROOT / "tests" / "link"))
from ardusub_responder import ArduSubResponder, free_udp_port  # noqa: E402
from conftest import export_bluerov2_dive  # noqa: E402

SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
#: The demo's launch and recovery (samples/demo.sh: --launch ... --recover launch).
BOAT = "42.243922,-70.705927"
#: A loop from the boat and back over waypoints of the demo's own plan (checked legs).
LOOP = [(0, 0), (-90.7, 42.1), (-171.7, 100.7), (-271.6, 105.9), (-257.7, 16.2), (-158.0, 8.2),
        (-58.4, 0.2), (0, 0)]


def moved(latlon: str, north_m: float, crs) -> str:
    """``latlon`` moved ``north_m`` metres north (grid north of ``crs``)."""
    lat, lon = (float(v) for v in latlon.split(","))
    x, y = from_lonlat(crs, np.array([lon]), np.array([lat]))
    lon2, lat2 = to_lonlat(crs, x, y + north_m)
    return f"{float(lat2[0]):.6f},{float(lon2[0]):.6f}"


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    """A dive as the demo makes it - a plan that starts and ends at the boat, on the sample,
    recording its launch and recovery - exported by `export` (whose gate checks them) to
    dive_sparus2.xml. Drawn from the demo's plan rather than planned again, to keep it quick."""
    folder = tmp_path_factory.mktemp("demo")
    b = Bathymetry.open(SAMPLE)
    boat = parse_point(BOAT, b, "--launch")
    plan = SurveyPlan(boat + np.array(LOOP, float), b.crs, vehicle="sparus2",
                      bathymetry_sha256=b.sha256, bathymetry_path=str(SAMPLE),
                      launch=list(boat), recover=list(boat), recover_radius_m=3.0)
    plan.save(folder / "plan.geojson")
    dive = folder / "dive_sparus2.xml"
    res = run("export", folder / "plan.geojson", "--vehicle", "sparus2", "-o", dive)
    assert res.exit_code == 0, res.output
    return {"folder": folder, "plan": folder / "plan.geojson", "dive": dive, "crs": b.crs}


def test_the_issues_commands_on_the_demo_dive(demo):
    res = run("validate", demo["dive"], "--bathy", SAMPLE, "--vehicle", "sparus2",
              "--recover", BOAT)
    assert res.exit_code == 0, res.output
    assert "end 0.0 m from the recovery point (radius 3 m)" in res.output
    away = moved(BOAT, 500.0, demo["crs"])
    res = run("validate", demo["dive"], "--bathy", SAMPLE, "--vehicle", "sparus2",
              "--recover", away)
    assert res.exit_code == 1, res.output
    line = next(ln for ln in res.output.splitlines() if "recovery_position" in ln)
    assert line.startswith("error") and "500.0 m from the recovery point" in line
    assert f"({away.replace(',', ', ')})" in line and "42.243922, -70.705927" in line
    # E,N in the raster's CRS is the same point
    lat, lon = (float(v) for v in BOAT.split(","))
    x, y = from_lonlat(demo["crs"], np.array([lon]), np.array([lat]))
    res = run("validate", demo["dive"], "--bathy", SAMPLE, "--vehicle", "sparus2",
              "--launch", f"{float(x[0]):.3f},{float(y[0]):.3f}", "--recover", "launch")
    assert res.exit_code == 0, res.output


def test_a_plan_is_checked_against_its_own_launch_and_recovery(demo):
    res = run("validate", demo["plan"], "--vehicle", "sparus2")
    assert res.exit_code == 0, res.output
    assert f"the launch {BOAT} and the recovery point {BOAT} (radius 3 m) recorded in" \
        in res.output
    # --launch replaces the record: the plan does not start at a launch 500 m away
    res = run("validate", demo["plan"], "--vehicle", "sparus2", "--launch",
              moved(BOAT, 500.0, demo["crs"]))
    assert res.exit_code == 1 and "launch_position" in res.output, res.output
    assert "checked against the recovery point" in res.output  # the other still recorded


def test_a_qgroundcontrol_plan_keeps_its_recovery_as_a_rally_point(demo, tmp_path):
    out = tmp_path / "dive.plan"
    res = run("export", demo["plan"], "--vehicle", "bluerov2", "-o", out)
    assert res.exit_code == 0, res.output
    doc = json.loads(out.read_text())
    assert doc["rallyPoints"]["points"] == [[42.243922, -70.705927, 0.0]]
    res = run("validate", out, "--bathy", SAMPLE, "--vehicle", "bluerov2")
    assert res.exit_code == 0, res.output
    assert f"the recovery point {BOAT} (radius 2 m) recorded in" in res.output
    # the boat moved 500 m, in the file: refused without any option; --recover replaces it
    lat, lon = (float(v) for v in moved(BOAT, 500.0, demo["crs"]).split(","))
    doc["rallyPoints"]["points"] = [[lat, lon, 0.0]]
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc))
    res = run("validate", bad, "--bathy", SAMPLE, "--vehicle", "bluerov2")
    assert res.exit_code == 1 and "recovery_position" in res.output, res.output
    res = run("validate", bad, "--bathy", SAMPLE, "--vehicle", "bluerov2", "--recover", BOAT)
    assert res.exit_code == 0, res.output
    # several rally points: none is guessed to be the recovery
    doc["rallyPoints"]["points"] = [[lat, lon, 0.0], [42.243922, -70.705927, 0.0]]
    bad.write_text(json.dumps(doc))
    res = run("validate", bad, "--bathy", SAMPLE, "--vehicle", "bluerov2")
    assert res.exit_code == 0 and "2 rally points" in res.output, res.output


def test_unusable_dive_end_options_are_one_line(demo):
    base = ("validate", demo["dive"], "--bathy", SAMPLE, "--vehicle", "sparus2")
    assert_clean_error(run(*base, "--recover", "launch"), "--recover launch needs a --launch")
    assert_clean_error(run(*base, "--recover", BOAT, "--recover-radius", -1),
                       "--recover-radius -1.0", "> 0")
    assert_clean_error(run(*base, "--recover-radius", 10), "--recover-radius applies")
    assert_clean_error(run(*base, "--launch", "42.2"), "--launch '42.2'", "two numbers")


@pytest.fixture(scope="module")
def rov_dive(crop_path, tmp_path_factory):
    """The demo-style BlueROV2 .waypoints of the link tests: it starts 140 m from where it
    ends."""
    return export_bluerov2_dive(crop_path, tmp_path_factory.mktemp("upload"))


def upload(dive, crop_path, port, *extra):
    return run("upload", dive, "--connect", f"udpin:127.0.0.1:{port}", "--bathy", crop_path,
               "--vehicle", "bluerov2", "--timeout", 5, *extra)


def test_upload_refuses_a_dive_that_ends_away_from_the_recovery_point(rov_dive, crop_path):
    end = formats.read(rov_dive).waypoints[-1]
    port = free_udp_port()
    with ArduSubResponder(port) as veh:
        # --recover launch: the file's home, 140 m from where it surfaces
        res = upload(rov_dive, crop_path, port, "--recover", "launch")
    assert res.exit_code == 3, res.output
    assert "recovery_position" in res.output and "nothing was uploaded" in res.stderr
    assert not [t for t, _ in veh.received if t == "MISSION_ITEM_INT"]
    port = free_udp_port()
    with ArduSubResponder(port):
        res = upload(rov_dive, crop_path, port, "--recover", f"{end.lat:.9f},{end.lon:.9f}")
    assert res.exit_code == 0, res.output + res.stderr
    assert "read them back: identical" in res.output


def test_upload_checks_a_plans_rally_point(crop_path, tmp_path):
    """A .plan whose rally point is 500 m from its end is refused at the gate, no option
    given."""
    export_bluerov2_dive(crop_path, tmp_path)  # and its plan.geojson, exported again as a .plan
    plan = tmp_path / "dive.plan"
    res = run("export", tmp_path / "plan.geojson", "--bathy", crop_path, "--vehicle", "bluerov2",
              "-o", plan)
    assert res.exit_code == 0, res.output
    doc = json.loads(plan.read_text())
    b = Bathymetry.open(crop_path)
    end = formats.read(plan).waypoints[-1]
    lat, lon = (float(v) for v in moved(f"{end.lat},{end.lon}", 500.0, b.crs).split(","))
    doc["rallyPoints"]["points"] = [[lat, lon, 0.0]]
    bad = tmp_path / "bad.plan"
    bad.write_text(json.dumps(doc))
    port = free_udp_port()
    with ArduSubResponder(port) as veh:
        res = upload(bad, crop_path, port)
    assert res.exit_code == 3 and "recovery_position" in res.output, res.output
    assert "500.0 m from the recovery point" in res.output
    assert not [t for t, _ in veh.received if t == "MISSION_ITEM_INT"]
