"""``auvmission export`` and ``auvmission validate`` end to end through the real command.

Runs on the 200 x 200 Duxbury crop (and a synthetic site), through click's CliRunner on the real
command group and, for a few cases, as a real subprocess of the installed ``auvmission`` script.
"""

from __future__ import annotations

import csv
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from lxml import etree
from pymavlink import mavutil, mavwp

from auvmission import formats
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.cli.main import cli
from auvmission.core.geo import from_lonlat, to_lonlat
from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.synthetic import make_site

M = mavutil.mavlink
ROOT = Path(__file__).resolve().parents[2]
ARDUSUB_REJECTS = {M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_CONDITION_YAW,
                   M.MAV_CMD_CONDITION_DELAY, M.MAV_CMD_CONDITION_DISTANCE}


# ----------------------------------------------------------------------------- helpers
def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_ok(res):
    assert res.exit_code == 0, res.output
    assert "error:" not in res.output and "Traceback" not in res.output


def assert_refused(res, code, needle):
    """Exit ``code``, exactly one ``error:`` line naming ``needle``, no traceback."""
    out = res.output
    assert res.exit_code == code, out
    # a clean exit, not an exception escaping the command
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    errors = [ln for ln in out.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1, out
    assert needle in errors[0], out
    assert "Traceback" not in out
    return errors[0]


def summary_format(output):
    m = re.search(r"^\s+format\s+(\S+)$", output, re.M)
    assert m, output
    return m.group(1)


def auvmission_command():
    exe = ROOT / ".venv" / "bin" / "auvmission"
    if exe.exists():
        return [str(exe)]
    found = shutil.which("auvmission")
    return [found] if found else [sys.executable, "-m", "auvmission"]


def run_process(*args, cwd):
    return subprocess.run([*auvmission_command(), *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


def files_in(folder):
    return sorted(p.name for p in Path(folder).iterdir())


# ----------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def crop(crop_path):
    return crop_path


@pytest.fixture(scope="module")
def bathy(crop):
    return Bathymetry.open(crop)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def plan_file(crop, work):
    """A plan made by `auvmission plan` on the crop."""
    out = work / "plan.geojson"
    res = run("plan", crop, "--vehicle", "sparus2", "--budget", 600, "--planner", "rrt",
              "--iterations", 200, "--restarts", 1, "--seed", 0, "-o", out)
    assert res.exit_code == 0, res.output
    return out


def hand_plan(bathy, pts, path, crs=None):
    """A SurveyPlan through ``pts`` (metres from the raster's south-west corner), saved."""
    x0, y0, _, _ = bathy.bounds
    wp = np.array([[x0 + px, y0 + py] for px, py in pts], dtype=float)
    plan = SurveyPlan(wp, bathy.crs if crs is None else crs, vehicle="sparus2",
                      bathymetry_sha256=bathy.sha256)
    plan.save(path, overwrite=True)
    return path


@pytest.fixture(scope="module")
def rock_plan(bathy, work):
    # A long leg straight over the crop's rock outcrops: in altitude mode it asks sparus2 for
    # more than its 15 % climb.
    return hand_plan(bathy, [(100, 100), (500, 150), (600, 600), (200, 800)], work / "rock.geojson")


@pytest.fixture(scope="module")
def blue_csv(plan_file, crop, work):
    """The plan as a bluerov2 (depth mode) mission in CSV, lat/lon."""
    out = work / "blue_latlon.csv"
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2", "--crs", "latlon",
                  "-o", out))
    return out


def rewrite_csv(src, dst, change):
    with open(src, newline="") as fh:
        rows = list(csv.DictReader(fh))
    fields = list(rows[0])
    rows = change(rows)
    with open(dst, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    return dst


# ----------------------------------------------------------------------------- export
def test_export_plan_to_cola2_and_validate_it(plan_file, crop, tmp_path):
    out = tmp_path / "dive.xml"
    res = run("export", plan_file, "--bathy", crop, "--vehicle", "sparus2", "-o", out)
    assert_ok(res)
    for key in ("waypoints", "length", "duration", "max depth", "min altitude", "written"):
        assert key in res.output, res.output
    assert summary_format(res.output) == "cola2" and str(out) in res.output
    root = etree.parse(str(out)).getroot()
    assert root.tag == "mission" and root[0].tag == "version" and root[0].text == "2.0"
    steps = root.findall("mission_step")
    assert len(steps) >= 3 and {s.find("maneuver").get("type") for s in steps} <= {"goto", "section"}
    # the pre-dive check of the written file, with its JSON report and dive profile
    rj, png = tmp_path / "report.json", tmp_path / "profile.png"
    res = run("validate", out, "--bathy", crop, "--vehicle", "sparus2", "--json", rj,
              "--profile", png)
    assert_ok(res)
    assert res.output.startswith("PASS")
    rep = json.loads(rj.read_text())
    assert rep["verdict"] == "PASS" and rep["errors"] == 0 and rep["vehicle"] == "sparus2"
    assert rep["totals"]["min_altitude_m"] >= 1.5 and rep["totals"]["distance_m"] > 500
    assert all(f["severity"] == "warning" for f in rep["findings"])
    import matplotlib.image as mpimg

    img = mpimg.imread(str(png))
    assert img.ndim == 3 and img.shape[0] > 100 and img.shape[1] > 100


def test_one_step_export_from_the_bathymetry(crop, tmp_path):
    out, plan_out = tmp_path / "dive.xml", tmp_path / "plan.geojson"
    res = run("export", crop, "--vehicle", "sparus2", "--budget", 600, "--planner", "rrt",
              "--iterations", 200, "--restarts", 1, "--plan-out", plan_out, "-o", out)
    assert_ok(res)
    assert out.exists() and plan_out.exists()
    plan = SurveyPlan.load(plan_out)
    assert plan.planner == "rrt" and plan.length_m <= 600 + 1e-2
    m = formats.read(out)
    assert m.source_format == "cola2" and m.waypoints[0].kind == "start"
    assert_ok(run("validate", out, "--bathy", crop, "--vehicle", "sparus2"))


def test_one_step_export_takes_every_planning_option_plan_takes(crop, tmp_path):
    # the same option set as `plan` (one declaration): --expansion and --param reach the planner
    out, plan_out = tmp_path / "dive.xml", tmp_path / "plan.geojson"
    res = run("export", crop, "--vehicle", "sparus2", "--budget", 600, "--planner", "rrt",
              "--iterations", 200, "--restarts", 1, "--expansion", 30, "--param", "k_nearest=7",
              "--plan-out", plan_out, "-o", out)
    assert_ok(res)
    plan = SurveyPlan.load(plan_out)
    assert plan.params["expansion_m"] == 30 and plan.params["k_nearest"] == 7
    bad = tmp_path / "bad.xml"
    assert_refused(run("export", crop, "--vehicle", "sparus2", "--budget", 600, "--planner",
                       "astar", "-o", bad), 2, "choose one of")
    assert_refused(run("export", crop, "--vehicle", "sparus2", "--budget", 600, "--param",
                       "no_such=1", "--iterations", 50, "-o", bad), 2, "no_such")
    assert not bad.exists()


@pytest.mark.parametrize("vehicle, name, extra, expected", [
    ("bluerov2", "d.xml", ["--format", "csv"], "csv"),        # --format beats the extension
    ("sparus2", "d.csv", ["--format", "cola2-v1"], "cola2-v1"),
    ("bluerov2", "d.plan", [], "qgc-plan"),                   # the extension beats the vehicle
    # another software family's format only when given and forced (plausibility tests)
    ("sparus2", "d.plan", ["--format", "qgc-plan", "--force"], "qgc-plan"),
    ("bluerov2", "d.mission", [], "mavlink"),                 # else the vehicle's default
    ("sparus2", "d.mission", [], "cola2"),
])
def test_format_precedence(plan_file, crop, tmp_path, vehicle, name, extra, expected):
    out = tmp_path / name
    res = run("export", plan_file, "--bathy", crop, "--vehicle", vehicle, *extra, "-o", out)
    assert_ok(res)
    assert summary_format(res.output) == expected
    m = formats.read(out, fmt=expected)
    assert m.source_format == expected and len(m.waypoints) >= 4
    head = out.read_text()[:200]
    sig = {"csv": "seq,", "cola2": "<", "cola2-v1": "<", "qgc-plan": "{", "mavlink": "QGC WPL 110"}
    assert head.lstrip().startswith(sig[expected]), head


def test_bluerov2_waypoints_load_with_pymavlink(plan_file, crop, tmp_path):
    out = tmp_path / "d.waypoints"
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2", "-o", out))
    lines = out.read_text().splitlines()
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(out))
    assert n == len(lines) - 1 and n >= 4
    items = [loader.wp(i) for i in range(n)]
    assert {it.frame for it in items} <= {M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_RELATIVE_ALT}
    assert not {it.command for it in items} & ARDUSUB_REJECTS
    nav = [it for it in items[1:] if it.command == M.MAV_CMD_NAV_WAYPOINT]
    assert nav and all(it.frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT and it.z < 0 for it in nav)
    assert items[-1].command == M.MAV_CMD_NAV_LAND
    # pymavlink's numbers are ours: the underwater waypoints in order, same places and depths
    ours = [w for w in formats.read(out).waypoints if w.mode == "depth"]
    assert len(ours) == len(nav)
    for it, w in zip(nav, ours):
        assert it.x == pytest.approx(w.lat, abs=1e-7) and it.y == pytest.approx(w.lon, abs=1e-7)
        assert -it.z == pytest.approx(w.depth_m, abs=1e-3)


def test_sparus2_to_mavlink_defaults_to_depth_mode(plan_file, crop, tmp_path):
    # sparus2 flies altitude legs in COLA2, but has no MAVLink terrain frame: the default
    # vertical mode for a .waypoints file is depth, and asking for altitude is refused.
    # (a MAVLink file for a COLA2 vehicle is written only when given and forced)
    out = tmp_path / "s.waypoints"
    forced = ("--format", "mavlink", "--force")
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "sparus2", *forced,
                  "-o", out))
    assert {w.mode for w in formats.read(out).waypoints} == {"surface", "depth"}
    res = run("export", plan_file, "--bathy", crop, "--vehicle", "sparus2", *forced,
              "--vertical-mode", "altitude", "-o", tmp_path / "a.waypoints")
    assert_refused(res, 2, "terrain frame 10")
    assert not (tmp_path / "a.waypoints").exists()


def test_csv_in_utm_and_latlon(plan_file, crop, bathy, tmp_path):
    utm, ll = tmp_path / "utm.csv", tmp_path / "ll.csv"
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2", "--crs", "utm",
                  "-o", utm))
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2", "--crs", "latlon",
                  "-o", ll))
    with open(utm, newline="") as fh:
        u = list(csv.DictReader(fh))
    with open(ll, newline="") as fh:
        g = list(csv.DictReader(fh))
    assert len(u) == len(g) >= 4
    assert {r["crs"] for r in u} == {"EPSG:32619"} and {r["crs"] for r in g} == {"EPSG:4326"}
    assert "easting_m" in u[0] and "northing_m" in u[0] and "lat" not in u[0]
    assert "lat" in g[0] and "lon" in g[0] and "easting_m" not in g[0]
    for col in ("depth_m", "mode", "speed_m_s", "along_track_m", "eta_s"):
        assert col in u[0] and col in g[0]
    e = np.array([[float(r["easting_m"]), float(r["northing_m"])] for r in u])
    xmin, ymin, xmax, ymax = bathy.bounds
    assert (e[:, 0] > xmin).all() and (e[:, 0] < xmax).all()
    assert (e[:, 1] > ymin).all() and (e[:, 1] < ymax).all()
    lon, lat = to_lonlat("EPSG:32619", e[:, 0], e[:, 1])
    assert np.allclose(lat, [float(r["lat"]) for r in g], atol=1e-7)
    assert np.allclose(lon, [float(r["lon"]) for r in g], atol=1e-7)


def test_qgc_plan_loads_with_json(plan_file, crop, tmp_path):
    out = tmp_path / "d.plan"
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2", "-o", out))
    doc = json.loads(out.read_text())
    assert doc["fileType"] == "Plan" and doc["version"] == 1
    assert {"mission", "geoFence", "rallyPoints", "groundStation"} <= set(doc)
    items = doc["mission"]["items"]
    assert items and all(len(i["params"]) == 7 for i in items)
    assert [i["doJumpId"] for i in items] == list(range(1, len(items) + 1))


def test_export_on_a_synthetic_site(tmp_path):
    bathy_path, _ = make_site(rows=80, cols=80, seed=0).save(tmp_path)
    b = Bathymetry.open(bathy_path)
    plan = hand_plan(b, [(60, 60), (340, 80), (320, 340), (80, 320)], tmp_path / "p.geojson")
    out = tmp_path / "d.plan"
    assert_ok(run("export", plan, "--bathy", bathy_path, "--vehicle", "bluerov2", "-o", out))
    assert_ok(run("validate", out, "--bathy", bathy_path, "--vehicle", "bluerov2"))


@pytest.mark.parametrize("vehicle, name", [("sparus2", "lawn.xml"), ("bluerov2", "lawn.waypoints")])
def test_lawnmower_planned_at_the_limits_passes_the_gate(bathy, crop, tmp_path, vehicle, name):
    # 300 m legs 100 m apart with 90 degree turns, in depth mode: legs exactly at bluerov2's
    # 300 m limit and depth changes exactly at the incline limits must not fail because the file
    # keeps coordinates to a millimetre, or because the replay's turn arcs shorten the track.
    pts = []
    for j, y in enumerate(range(100, 900, 100)):
        pts += [(100, y), (400, y)] if j % 2 == 0 else [(400, y), (100, y)]
    plan = hand_plan(bathy, pts, tmp_path / "lawn.geojson")
    out = tmp_path / name
    res = run("export", plan, "--bathy", crop, "--vehicle", vehicle, "--vertical-mode", "depth",
              "-o", out)
    assert_ok(res)
    rj = tmp_path / "r.json"
    assert_ok(run("validate", out, "--bathy", crop, "--vehicle", vehicle, "--json", rj))
    assert json.loads(rj.read_text())["errors"] == 0


# ----------------------------------------------------------------------------- the gate
def test_failing_mission_is_not_written_unless_forced(rock_plan, crop, tmp_path):
    out = tmp_path / "g.xml"
    before = files_in(tmp_path)
    res = run("export", rock_plan, "--bathy", crop, "--vehicle", "sparus2", "-o", out)
    line = assert_refused(res, 3, "failed validation")
    assert "nothing was written" in line and "--force" in line
    # the report is printed
    assert res.stdout.startswith("FAIL") and "rise_too_steep" in res.stdout
    assert "distance" in res.stdout and "minimum altitude" in res.stdout
    assert files_in(tmp_path) == before  # not even a temporary file is left
    # --force writes it anyway, and says so
    res = run("export", rock_plan, "--bathy", crop, "--vehicle", "sparus2", "--force", "-o", out)
    assert res.exit_code == 0, res.output
    assert out.exists() and "FORCED" in res.output
    # and the pre-dive check fails it: exit 1, the findings in the JSON report
    rj = tmp_path / "r.json"
    res = run("validate", out, "--bathy", crop, "--vehicle", "sparus2", "--json", rj)
    assert res.exit_code == 1, res.output
    assert res.output.startswith("FAIL") and "Traceback" not in res.output
    rep = json.loads(rj.read_text())
    assert rep["verdict"] == "FAIL" and rep["errors"] >= 1
    f = next(f for f in rep["findings"] if f["rule"] == "rise_too_steep")
    assert f["severity"] == "error" and f["measured"] > f["limit"] == 15.0
    for key in ("waypoint", "lat", "lon", "easting", "northing", "along_track_m"):
        assert f[key] is not None
    # an existing output is refused without --overwrite, and left untouched
    old = out.read_bytes()
    mtime = out.stat().st_mtime_ns
    res = run("export", rock_plan, "--bathy", crop, "--vehicle", "sparus2",
              "--vertical-mode", "depth", "-o", out)
    assert_refused(res, 2, "already exists")
    assert out.read_bytes() == old and out.stat().st_mtime_ns == mtime
    # with --overwrite the safe (depth mode) mission replaces it, and passes
    res = run("export", rock_plan, "--bathy", crop, "--vehicle", "sparus2",
              "--vertical-mode", "depth", "--overwrite", "-o", out)
    assert_ok(res)
    assert out.read_bytes() != old
    assert_ok(run("validate", out, "--bathy", crop, "--vehicle", "sparus2"))
    # the report is not replaced either without --overwrite
    res = run("validate", out, "--bathy", crop, "--vehicle", "sparus2", "--json", rj)
    assert_refused(res, 2, "already exists")
    assert json.loads(rj.read_text())["verdict"] == "FAIL"


# ----------------------------------------------------------------------------- refusals
def _plan_in_epsg32618(bathy, plan_file, folder):
    plan = SurveyPlan.load(plan_file)
    ll = plan.lonlat()
    x, y = from_lonlat("EPSG:32618", ll[:, 0], ll[:, 1])
    return SurveyPlan(np.column_stack([x, y]), "EPSG:32618").save(folder / "p18.geojson")


def _empty_plan(bathy, plan_file, folder):
    return SurveyPlan(np.zeros((0, 2)), bathy.crs).save(folder / "empty.geojson")


def _plan_leaving_the_raster(bathy, plan_file, folder):
    return hand_plan(bathy, [(100, 100), (500, 150), (1500, 150)], folder / "out.geojson")


def _the_plan(bathy, plan_file, folder):
    return plan_file


@pytest.mark.parametrize("make, args, needle", [
    (_the_plan, ["--vehicle", "bluerov2", "--vertical-mode", "altitude", "--format", "mavlink"],
     "cannot fly altitude"),
    (_plan_in_epsg32618, ["--vehicle", "sparus2"], "differs from the bathymetry"),
    (_empty_plan, ["--vehicle", "sparus2"], "fewer than 2 waypoints"),
    (_the_plan, ["--vehicle", "sparus2", "--format", "dxf"], "unknown mission format 'dxf'"),
    (_the_plan, ["--vehicle", "submarine9"], "unknown vehicle 'submarine9'"),
    (_plan_leaving_the_raster, ["--vehicle", "sparus2"], "outside the bathymetry raster"),
    (_the_plan, ["--vehicle", "sparus2", "--crs", "utm"], "does not apply to format cola2"),
], ids=["altitude-depth-only", "crs-mismatch", "empty-plan", "unknown-format", "unknown-vehicle",
        "outside-raster", "csv-option-for-xml"])
def test_export_refusals_name_the_reason(bathy, plan_file, crop, tmp_path, make, args, needle):
    plan = make(bathy, plan_file, tmp_path)
    out = tmp_path / "dive.xml"
    before = files_in(tmp_path)
    res = run("export", plan, "--bathy", crop, *args, "-o", out)
    assert_refused(res, 2, needle)
    assert files_in(tmp_path) == before


def test_export_of_a_plan_that_records_no_bathymetry_needs_bathy(bathy, tmp_path):
    # a plan drawn elsewhere records no raster: the export asks for one
    plan = hand_plan(bathy, [(60, 60), (340, 80)], tmp_path / "p.geojson")
    res = run("export", plan, "--vehicle", "sparus2", "-o", tmp_path / "d.xml")
    assert_refused(res, 2, "--bathy")
    assert not (tmp_path / "d.xml").exists()


# ----------------------------------------------------------------------------- validate
def test_validate_passes_with_warnings(blue_csv, crop, tmp_path):
    # a survey waypoint given twice: a zero-length leg is a warning, not a failure
    def dup(rows):
        return rows[:3] + [dict(rows[2])] + rows[3:]

    p = rewrite_csv(blue_csv, tmp_path / "dup.csv", dup)
    rj = tmp_path / "r.json"
    res = run("validate", p, "--bathy", crop, "--vehicle", "bluerov2", "--json", rj)
    assert_ok(res)
    rep = json.loads(rj.read_text())
    assert rep["verdict"] == "PASS" and rep["errors"] == 0 and rep["warnings"] >= 1
    assert "zero_length_leg" in {f["rule"] for f in rep["findings"]}
    assert "warning" in res.output


def test_validate_a_mission_partly_off_the_raster_fails(bathy, crop, tmp_path):
    # a 400 m leg from 500 m to 900 m east of the crop's west edge (1000 m wide) ...
    plan = hand_plan(bathy, [(500, 500), (900, 500)], tmp_path / "p.geojson")
    src = tmp_path / "in.csv"
    assert_ok(run("export", plan, "--bathy", crop, "--vehicle", "bluerov2", "--crs", "latlon",
                  "-o", src))

    def shift(rows):
        for r in rows:
            r["lon"] = f"{float(r['lon']) + 0.004:.9f}"  # ... moved 330 m east: its end is off
        return rows

    p = rewrite_csv(src, tmp_path / "east.csv", shift)
    rj = tmp_path / "r.json"
    res = run("validate", p, "--bathy", crop, "--vehicle", "bluerov2", "--json", rj)
    assert res.exit_code == 1, res.output
    rep = json.loads(rj.read_text())
    assert "seafloor_unknown" in {f["rule"] for f in rep["findings"] if f["severity"] == "error"}


def _truncate_bytes(n):
    def cut(src, dst):
        dst.write_bytes(src.read_bytes()[:n])
    return cut


def _truncate_lines(n, tail=""):
    def cut(src, dst):
        dst.write_text("\n".join(src.read_text().splitlines()[:n]) + "\n" + tail)
    return cut


def _replace(pattern, repl):
    def edit(src, dst):
        dst.write_text(re.sub(pattern, repl, src.read_text(), count=1))
    return edit


def _empty(src, dst):
    dst.write_text("")


@pytest.mark.parametrize("vehicle, suffix, damage, needle", [
    ("sparus2", ".xml", _truncate_bytes(1500), "malformed XML"),
    ("sparus2", ".xml", _replace(r"<final_depth>[^<]*<", "<final_depth>abc<"), "<final_depth>"),
    ("sparus2", ".xml", _replace(r"<final_latitude>[^<]*</final_latitude>", ""),
     "missing <final_latitude>"),
    ("sparus2", ".xml", _empty, "empty file"),
    ("bluerov2", ".waypoints", _truncate_lines(5, "5\t0\t3\t16\t0.0"), "line 6"),
    ("bluerov2", ".waypoints", _replace(r"\n(\d+)\t0\t3\t", r"\n\1\t0\tx\t"), "line 3"),
    ("bluerov2", ".plan", _truncate_bytes(400), "malformed JSON"),
    ("bluerov2", ".csv", _truncate_lines(4, "4,survey,depth,42.25"), "line 5"),
], ids=["xml-truncated", "xml-not-a-number", "xml-missing-tag", "xml-empty",
        "waypoints-truncated", "waypoints-bad-field", "plan-truncated", "csv-truncated"])
def test_validate_refuses_damaged_files(plan_file, crop, tmp_path, vehicle, suffix, damage, needle):
    good = tmp_path / f"good{suffix}"
    extra = ["--vertical-mode", "depth"] if suffix == ".xml" else []
    assert_ok(run("export", plan_file, "--bathy", crop, "--vehicle", vehicle, *extra, "-o", good))
    bad = tmp_path / f"bad{suffix}"
    damage(good, bad)
    res = run("validate", bad, "--bathy", crop, "--vehicle", vehicle)
    line = assert_refused(res, 2, needle)
    assert str(bad.name) in line


@pytest.mark.parametrize("args, needle", [
    (["--vehicle", "submarine9"], "unknown vehicle"),
    (["--vehicle", "bluerov2", "--format", "dxf"], "unknown mission format"),
], ids=["unknown-vehicle", "unknown-format"])
def test_validate_bad_options(blue_csv, crop, args, needle):
    assert_refused(run("validate", blue_csv, "--bathy", crop, *args), 2, needle)


def test_validate_unknown_format_and_missing_file(crop, tmp_path):
    p = tmp_path / "notes.txt"
    p.write_text("hello\n")
    assert_refused(run("validate", p, "--bathy", crop, "--vehicle", "sparus2"), 2,
                   "cannot tell the mission format")
    assert_refused(run("validate", tmp_path / "none.xml", "--bathy", crop, "--vehicle", "sparus2"),
                   2, "no such mission file")


def test_validate_a_mission_in_the_other_hemisphere(blue_csv, crop, tmp_path):
    def flip(rows):
        for r in rows:
            r["lat"] = f"{-float(r['lat']):.9f}"
        return rows

    p = rewrite_csv(blue_csv, tmp_path / "south.csv", flip)
    line = assert_refused(run("validate", p, "--bathy", crop, "--vehicle", "bluerov2"), 2,
                          "lost sign")
    assert " S " in line and " N" in line and "latitudes" in line


def test_validate_against_a_bathymetry_that_does_not_cover_the_mission(blue_csv, tmp_path):
    # the synthetic site lies a few hundred metres north-east of the crop, not under the mission
    bathy_path, _ = make_site(rows=80, cols=80, seed=0).save(tmp_path)
    res = run("validate", blue_csv, "--bathy", bathy_path, "--vehicle", "bluerov2")
    assert_refused(res, 2, "does not cover the mission")


# ----------------------------------------------------------------------------- real processes
def test_real_process_export_and_refusal(plan_file, rock_plan, crop, tmp_path):
    res = run_process("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2",
                      "-o", "dive.waypoints", cwd=tmp_path)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "Traceback" not in res.stderr and "written" in res.stdout
    n = mavwp.MAVWPLoader().load(str(tmp_path / "dive.waypoints"))
    assert n == len((tmp_path / "dive.waypoints").read_text().splitlines()) - 1
    # a truncated copy: exit 2, one line on stderr naming the line, no traceback
    lines = (tmp_path / "dive.waypoints").read_text().splitlines()
    (tmp_path / "cut.waypoints").write_text("\n".join(lines[:4]) + "\n4\t0\t3\n")
    res = run_process("validate", "cut.waypoints", "--bathy", crop, "--vehicle", "bluerov2",
                      cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "line 5" in errors[0], res.stderr
    assert "Traceback" not in res.stderr + res.stdout
    # an existing output is kept
    res = run_process("export", plan_file, "--bathy", crop, "--vehicle", "bluerov2",
                      "-o", "dive.waypoints", cwd=tmp_path)
    assert res.returncode == 2 and "already exists" in res.stderr
    # the gate in a real process: exit 3, the report on stdout, nothing written
    res = run_process("export", rock_plan, "--bathy", crop, "--vehicle", "sparus2",
                      "-o", "rock.xml", cwd=tmp_path)
    assert res.returncode == 3, res.stdout + res.stderr
    assert res.stdout.startswith("FAIL") and "rise_too_steep" in res.stdout
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error:")]
    assert len(errors) == 1 and "nothing was written" in errors[0]
    assert "Traceback" not in res.stderr and not (tmp_path / "rock.xml").exists()
