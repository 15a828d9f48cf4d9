"""Plausibility of what the user gives: a format the vehicle cannot load, absurd numbers (the
recovery radius, the link timeout, the dives of a campaign, a vehicle profile's values), rasters
with sentinels, several bands or no relief, and the messages of a plan that cannot be made.

Each bad input is one ``error:`` line, exit 2, nothing written (``assert_clean_error``)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rasterio

from auvmission.core.geo import to_lonlat
from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.bathymetry import Bathymetry

from cli_helpers import CROP, ROOT, assert_clean_error, run

#: a few iterations: every planning run here fails or is a smoke run
FAST = ("--iterations", 30, "--restarts", 1)


def assert_ok(res):
    assert res.exit_code == 0, res.output
    assert "Traceback" not in res.output and "error:" not in res.stderr, res.stderr


def assert_planning_error(res, *fragments):
    """:func:`assert_clean_error` for a command that planned: its progress bar, erased with
    carriage returns (a terminal shows the one error line alone), is left out."""
    assert res.exit_code == 2, res.output
    err = res.stderr.rsplit("\r", 1)[-1].strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1, res.stderr
    assert "Traceback" not in res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    for f in fragments:
        assert f in err, err


def warning_lines(res) -> list[str]:
    return [ln for ln in res.stderr.splitlines() if ln.startswith("warning:")]


@pytest.fixture(scope="module")
def bathy():
    return Bathymetry.open(CROP)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("plausibility")


@pytest.fixture(scope="module")
def plan_file(bathy, work):
    """A short hand-made plan over the crop's deep middle (no planning run)."""
    x0, y0, _, _ = bathy.bounds
    wp = np.array([[x0 + px, y0 + py] for px, py in [(450, 450), (600, 450), (600, 560)]])
    path = work / "plan.geojson"
    SurveyPlan(wp, bathy.crs, vehicle="sparus2", bathymetry_sha256=bathy.sha256,
               bathymetry_path=str(CROP)).save(path)
    return path


def _polygon_file(path, bathy, rings):
    """A GeoJSON polygon of ``rings`` (each a list of raster-CRS points), in lon/lat."""
    coords = []
    for ring in rings:
        lon, lat = to_lonlat(bathy.crs, [p[0] for p in ring], [p[1] for p in ring])
        coords.append([[float(a), float(b)] for a, b in zip(lon, lat)])
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {}, "geometry": {"type": "Polygon",
                                                           "coordinates": coords}}]}))
    return path


def _box(cx, cy, h):
    return [(cx - h, cy - h), (cx + h, cy - h), (cx + h, cy + h), (cx - h, cy + h),
            (cx - h, cy - h)]


def _raster_like(path, data, count=1):
    """A GeoTIFF on the crop's grid holding ``data`` (one 2-D array per band)."""
    with rasterio.open(CROP) as src:
        profile = dict(src.profile)
    profile.update(count=count)
    with rasterio.open(path, "w", **profile) as dst:
        for i, band in enumerate(data, start=1):
            dst.write(np.asarray(band, dtype=profile["dtype"]), i)
    return path


@pytest.fixture(scope="module")
def crop_values():
    with rasterio.open(CROP) as src:
        return src.read(1)


# ---------------------------------------------------------------------- 1. formats
def test_a_format_of_another_software_family_is_refused(plan_file, tmp_path):
    out = tmp_path / "rov.xml"
    res = run("export", plan_file, "--vehicle", "bluerov2", "-o", out)
    assert_clean_error(res, "vehicle bluerov2", "mavlink", "qgc-plan", "cannot load cola2",
                       "--format cola2 --force")
    assert not out.exists()
    # --force alone does not make the extension's choice explicit
    assert_clean_error(run("export", plan_file, "--vehicle", "bluerov2", "--force", "-o", out),
                       "cannot load cola2")
    # the other way round: a MAVLink file for a COLA2 vehicle, named by --format or not
    assert_clean_error(run("export", plan_file, "--vehicle", "sparus2",
                           "-o", tmp_path / "s.waypoints"), "vehicle sparus2", "cola2")
    assert_clean_error(run("export", plan_file, "--vehicle", "sparus2", "--format", "qgc-plan",
                           "-o", tmp_path / "s.plan"), "cannot load qgc-plan", "--force")
    assert not any(tmp_path.iterdir())


def test_an_unloadable_format_given_with_force_is_written_with_a_warning(plan_file, tmp_path):
    out = tmp_path / "rov.xml"
    res = run("export", plan_file, "--vehicle", "bluerov2", "--format", "cola2", "--force",
              "-o", out)
    assert_ok(res)
    warned = [w for w in warning_lines(res) if "cannot load" in w]
    assert len(warned) == 1 and "bluerov2" in warned[0] and "cola2" in warned[0], res.stderr
    assert out.read_text().lstrip().startswith("<")


@pytest.mark.parametrize("name", ["rov.kml", "rov.geojson", "rov.csv", "rov.plan",
                                  "rov.waypoints"])
def test_map_formats_csv_and_the_vehicles_own_family_are_allowed(plan_file, tmp_path, name):
    # CSV is the registry's interchange table (``interchange``), written for any vehicle
    out = tmp_path / name
    res = run("export", plan_file, "--vehicle", "bluerov2", "-o", out)
    assert_ok(res)
    assert not [w for w in warning_lines(res) if "cannot load" in w]
    assert out.exists()


def test_a_campaign_in_an_unloadable_format_is_refused_before_planning(tmp_path):
    folder = tmp_path / "camp"
    res = run("campaign", CROP, "--vehicle", "bluerov2", "--format", "cola2", "--budget", 300,
              *FAST, "-o", folder)
    assert_clean_error(res, "vehicle bluerov2", "cannot load cola2")
    assert not folder.exists() or not any(folder.iterdir())


# ---------------------------------------------------------------------- 2. numbers
@pytest.mark.parametrize("radius", ["0", "-5", "inf", "nan", "20000"])
def test_an_absurd_recovery_radius_is_refused_with_its_bound(tmp_path, radius):
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--budget", 300, "--recover", "launch", "--launch",
              "42.2494,-70.7341", "--recover-radius", radius, *FAST, "-o", out)
    assert_clean_error(res, "--recover-radius", "> 0", "10000 m")
    assert not out.exists()


def test_a_recovery_radius_without_a_recovery_point_is_an_error(plan_file, tmp_path):
    out = tmp_path / "p.geojson"
    for command in (("plan", CROP, "--budget", 300, "-o", out),
                    ("campaign", CROP, "--budget", 300, "-o", tmp_path / "camp"),
                    ("evaluate", CROP, "--budget", 300, "-o", tmp_path / "ev")):
        res = run(*command, "--recover-radius", 50, *FAST)
        assert_clean_error(res, "--recover-radius 50 applies to a recovery point", "--recover")
    # a plan without a recovery point, validated: the same refusal
    assert_clean_error(run("validate", plan_file, "--vehicle", "sparus2",
                           "--recover-radius", 50), "--recover-radius applies")
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("timeout", ["0", "-1", "inf", "nan"])
def test_an_absurd_link_timeout_is_refused(tmp_path, timeout):
    res = run("upload", tmp_path / "m.waypoints", "--connect", "udpin:127.0.0.1:14550",
              "--bathy", CROP, "--vehicle", "bluerov2", "--timeout", timeout)
    assert_clean_error(res, "--timeout", "> 0")


@pytest.mark.parametrize("dives", [0, 51, 1000])
def test_the_dives_of_a_campaign_are_bounded(tmp_path, dives):
    folder = tmp_path / "camp"
    res = run("campaign", CROP, "--budget", 300, "--dives", dives, *FAST, "-o", folder)
    assert_clean_error(res, f"--dives {dives}", "1 to 50", "--prior")
    assert not folder.exists()


PROFILE_CASES = {
    "drift": ("nav_drift_pct", "60.0", "at most 50 %"),
    "leg_short": ("max_leg_length_m", "0.5", "at least 1"),
    "battery": ("battery_capacity_wh", "2e6", "at most 1e+06 Wh"),
    "speed": ("cruise_speed_m_s", "20.0", "at most 10 m/s"),
    "depth": ("max_depth_m", "12000.0", "at most 11000 m"),
    "turn": ("max_turn_rate_deg_s", "400.0", "at most 360 deg/s"),
    "acceleration": ("acceleration_m_s2", "50.0", "at most 10 m/s^2"),
}


def _profile(tmp_path, changes: dict) -> Path:
    text = (ROOT / "vehicles" / "sparus2.toml").read_text()
    for key, value in changes.items():
        text, n = re.subn(rf"(?m)^{key}\s*=.*$", f"{key} = {value}", text)
        assert n == 1, key
    path = tmp_path / "bad.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("case", sorted(PROFILE_CASES))
def test_a_profile_value_beyond_its_physical_range_is_refused(plan_file, tmp_path, case):
    key, value, bound = PROFILE_CASES[case]
    path = _profile(tmp_path, {key: value})
    out = tmp_path / "d.xml"
    res = run("export", plan_file, "--vehicle", path, "-o", out)
    assert_clean_error(res, str(path), f"'{key}'", bound)
    assert not out.exists()


def test_a_profile_whose_endurance_makes_absurdly_many_legs_is_refused(plan_file, tmp_path):
    path = _profile(tmp_path, {"battery_capacity_wh": "1e6", "cruise_power_w": "1.0",
                               "hotel_power_w": "0.0"})
    res = run("export", plan_file, "--vehicle", path, "-o", tmp_path / "d.xml")
    assert_clean_error(res, "'max_leg_length_m'", "more than 1,000,000", "check the endurance")


# ---------------------------------------------------------------------- 3. rasters
def test_an_undeclared_sentinel_is_nodata_with_one_warning(tmp_path, crop_values):
    data = crop_values.copy()
    data[:20, :20] = -1e30
    path = _raster_like(tmp_path / "sentinel.tif", [data])
    res = run("info", path)
    assert_ok(res)
    warned = warning_lines(res)
    assert len(warned) == 1, res.stderr
    assert "400 cell(s)" in warned[0] and "-1e+30" in warned[0] and "11000 m" in warned[0]
    assert "39600 cells" in res.stdout
    # a plan on it says it once too
    res = run("plan", path, "--budget", 300, *FAST, "-o", tmp_path / "p.geojson")
    assert_ok(res)
    assert len([w for w in warning_lines(res) if "-1e+30" in w]) == 1, res.stderr


def test_a_raster_of_sentinels_only_is_refused(tmp_path, crop_values):
    path = _raster_like(tmp_path / "all.tif", [np.full_like(crop_values, -1e30)])
    assert_clean_error(run("info", path), "implausible value", "-1e+30", "nodata")
    out = tmp_path / "f.tif"
    assert_clean_error(run("features", path, "-o", out), "implausible value")
    assert not out.exists()


def test_a_multi_band_raster_needs_band(tmp_path, crop_values):
    path = _raster_like(tmp_path / "two.tif", [crop_values, crop_values * 2.0], count=2)
    out = tmp_path / "p.geojson"
    for command in (("info", path), ("features", path, "-o", tmp_path / "f.tif"),
                    ("plan", path, "--budget", 300, *FAST, "-o", out)):
        assert_clean_error(run(*command), "has 2 bands", "--band N (1 to 2)")
    assert_clean_error(run("info", path, "--band", 3), "--band 3 does not exist")
    assert_clean_error(run("info", path, "--band", 0), "--band 0 does not exist")
    assert not any(p.name in ("f.tif", "p.geojson") for p in tmp_path.iterdir())
    res = run("info", path, "--band", 2)
    assert_ok(res)
    assert re.search(r"depth\s+15\.1\d \.\. 51\.0\d m", res.stdout), res.stdout
    # the plan records the band: exporting it needs no --band
    assert_ok(run("plan", path, "--band", 2, "--budget", 300, *FAST, "-o", out))
    assert_ok(run("export", out, "--vehicle", "sparus2", "-o", tmp_path / "d.xml"))


def test_a_flat_raster_prints_no_library_warnings(tmp_path, crop_values):
    path = _raster_like(tmp_path / "flat.tif", [np.full_like(crop_values, -20.0)])
    proc = subprocess.run(
        [sys.executable, "-m", "auvmission", "plan", str(path), "--budget", "200", *map(str, FAST),
         "-o", str(tmp_path / "p.geojson")], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert not [ln for ln in proc.stderr.splitlines() if "Warning" in ln], proc.stderr[-2000:]
    ours = [ln for ln in proc.stderr.splitlines() if ln.startswith("warning:")]
    assert len(ours) <= 1 and all("flat" in ln for ln in ours), proc.stderr[-2000:]


# ---------------------------------------------------------------------- 4. messages
def _no_misleading_words(res):
    err = res.stderr
    assert "rejections: none" not in err and "longer budget" not in err, err


@pytest.mark.parametrize("planner", ["rrt", "templates", "transect"])
def test_zones_over_the_whole_site_are_named_as_the_cause(bathy, tmp_path, planner):
    x0, y0, x1, y1 = bathy.bounds
    zones = _polygon_file(tmp_path / "all.geojson", bathy,
                          [_box((x0 + x1) / 2, (y0 + y1) / 2, 2 * (x1 - x0))])
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--planner", planner, "--budget", 300, "--avoid", zones, *FAST,
              "-o", out)
    assert_planning_error(res, "zones", "cover every flyable cell", "--avoid-buffer")
    _no_misleading_words(res)
    assert not out.exists()


def test_a_recovery_point_beyond_the_budget_says_how_far_it_is(bathy, tmp_path):
    x0, y0, x1, y1 = bathy.bounds
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--planner", "templates", "--budget", 300,
              "--launch", f"{x1 - 45:.1f},{y1 - 21:.1f}", "--recover",
              f"{x0 + 55:.1f},{y0 + 79:.1f}", *FAST, "-o", out)
    assert_clean_error(res, "the recovery point is", "in a straight line", "300 m budget",
                       "recovery_position", "--budget")
    assert "rejections: none" not in res.stderr
    assert not out.exists()


@pytest.mark.parametrize("planner", ["templates", "tsp"])
def test_a_recovery_point_cut_off_by_the_zones_is_named(bathy, tmp_path, planner):
    x0, y0, x1, y1 = bathy.bounds
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    # a ring of no-go water around the recovery point: inside it, nothing leads out
    zones = _polygon_file(tmp_path / "ring.geojson", bathy,
                          [_box(cx, cy, 200), _box(cx, cy, 60)[::-1]])
    out = tmp_path / "p.geojson"
    res = run("plan", CROP, "--planner", planner, "--budget", 600, "--avoid", zones,
              "--avoid-buffer", 5, "--recover", f"{cx:.1f},{cy:.1f}", *FAST, "-o", out)
    assert_planning_error(res, "the recovery point is cut off", "move --recover")
    _no_misleading_words(res)
    assert not out.exists()
