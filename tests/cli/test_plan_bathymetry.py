"""A plan remembers its bathymetry (where it was, its SHA-256, how its values were read), so
``export``, ``validate`` and ``plot`` of a plan find it themselves; and every command says when
the bathymetry cannot resolve the survey."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import rasterio
from affine import Affine
from cli_helpers import CROP, assert_clean_error, run
from pymavlink import mavwp

from auvmission.planners.plan import SurveyPlan


@pytest.fixture(scope="module")
def planned(tmp_path_factory):
    """A folder with a copy of the crop and a BlueROV2 plan made on it."""
    folder = tmp_path_factory.mktemp("survey")
    shutil.copy(CROP, folder / "site.tif")
    res = run("plan", folder / "site.tif", "--vehicle", "bluerov2", "--budget", 600,
              "--iterations", 100, "--restarts", 1, "-o", folder / "plan.geojson")
    assert res.exit_code == 0, res.output
    return folder


def _copy(planned, tmp_path, raster=True):
    out = tmp_path / "copy"
    out.mkdir()
    shutil.copy(planned / "plan.geojson", out / "plan.geojson")
    if raster:
        shutil.copy(planned / "site.tif", out / "site.tif")
    return out


def test_plan_records_its_bathymetry(planned):
    props = json.loads((planned / "plan.geojson").read_text())["features"][0]["properties"]
    rec = props["bathymetry"]
    assert rec["path"] == str((planned / "site.tif").resolve())
    assert rec["relative_path"] == "site.tif"
    assert rec["values"] == "elevation" and rec["sha256"] == props["bathymetry_sha256"]


def test_export_of_a_plan_finds_its_bathymetry(planned, tmp_path):
    # the README's example, as written
    out = tmp_path / "dive.waypoints"
    res = run("export", planned / "plan.geojson", "--vehicle", "bluerov2", "-o", out)
    assert res.exit_code == 0, res.output
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(out)) >= 3


def test_validate_and_plot_of_a_plan_find_their_bathymetry(planned, tmp_path):
    res = run("validate", planned / "plan.geojson", "--vehicle", "bluerov2")
    assert res.exit_code == 0, res.output
    assert res.output.startswith("PASS")
    png = tmp_path / "map.png"
    res = run("plot", planned / "plan.geojson", "-o", png)
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_folder_moved_whole_still_works(planned, tmp_path):
    moved = _copy(planned, tmp_path)
    # the recorded absolute path must not be the one used: point it somewhere absent
    obj = json.loads((moved / "plan.geojson").read_text())
    obj["features"][0]["properties"]["bathymetry"]["path"] = str(tmp_path / "gone" / "site.tif")
    (moved / "plan.geojson").write_text(json.dumps(obj))
    res = run("export", moved / "plan.geojson", "--vehicle", "bluerov2", "-o",
              moved / "dive.waypoints")
    assert res.exit_code == 0, res.output


def test_missing_bathymetry_is_one_line_naming_the_fix(planned, tmp_path):
    alone = _copy(planned, tmp_path, raster=False)
    obj = json.loads((alone / "plan.geojson").read_text())
    obj["features"][0]["properties"]["bathymetry"]["path"] = str(tmp_path / "gone.tif")
    (alone / "plan.geojson").write_text(json.dumps(obj))
    out = alone / "dive.waypoints"
    res = run("export", alone / "plan.geojson", "--vehicle", "bluerov2", "-o", out)
    assert_clean_error(res, "gone.tif", "--bathy")
    assert not out.exists()
    res = run("validate", alone / "plan.geojson", "--vehicle", "bluerov2")
    assert_clean_error(res, "--bathy")


def test_a_changed_raster_is_never_used_silently(planned, tmp_path):
    changed = _copy(planned, tmp_path)
    with rasterio.open(changed / "site.tif", "r+") as dst:
        z = dst.read(1)
        z[:10, :10] -= 1.0
        dst.write(z, 1)
    out = changed / "dive.waypoints"
    res = run("export", changed / "plan.geojson", "--vehicle", "bluerov2", "-o", out)
    assert_clean_error(res, "site.tif", "SHA-256", "--bathy")
    assert not out.exists()
    # given deliberately with --bathy, it is used, with a warning saying it is another raster
    res = run("export", changed / "plan.geojson", "--vehicle", "bluerov2", "--bathy",
              changed / "site.tif", "-o", out)
    assert res.exit_code == 0, res.output
    assert "warning:" in res.stderr and "not the raster" in res.stderr


def test_mission_file_still_needs_bathy(planned, tmp_path):
    out = tmp_path / "dive.waypoints"
    assert run("export", planned / "plan.geojson", "--vehicle", "bluerov2", "-o",
               out).exit_code == 0
    res = run("validate", out, "--vehicle", "bluerov2")
    assert_clean_error(res, "--bathy")


def test_the_recorded_reading_of_the_values_is_reused(tmp_path):
    # numbers that need --values: 25 % slightly negative (drying banks), the rest 8..20 m
    z = np.tile(np.linspace(8.0, 20.0, 120), (120, 1))
    z[:, :30] = np.linspace(-2.0, -0.2, 30)
    p = tmp_path / "ambiguous.tif"
    with rasterio.open(p, "w", driver="GTiff", width=120, height=120, count=1, dtype="float32",
                       crs="EPSG:32619", transform=Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0),
                       ) as dst:
        dst.write(z.astype(np.float32), 1)
    assert run("info", p).exit_code == 2  # auto refuses to guess
    res = run("plan", p, "--values", "depth", "--vehicle", "bluerov2", "--budget", 400,
              "--iterations", 50, "--restarts", 1, "-o", tmp_path / "plan.geojson")
    assert res.exit_code == 0, res.output
    assert SurveyPlan.load(tmp_path / "plan.geojson").bathymetry_values == "depth"
    res = run("export", tmp_path / "plan.geojson", "--vehicle", "bluerov2", "-o",
              tmp_path / "dive.waypoints")
    assert res.exit_code == 0, res.output


# ---------------------------------------------------------------------- resolution
@pytest.fixture(scope="module")
def coarse(tmp_path_factory):
    """A 60 x 60 grid of 50 m cells (a regional model, 3 km across)."""
    p = tmp_path_factory.mktemp("coarse") / "coarse.tif"
    rng = np.random.default_rng(0)
    z = -(30.0 + np.cumsum(rng.normal(0, 1.0, (60, 60)), axis=1) * 0.5)
    with rasterio.open(p, "w", driver="GTiff", width=60, height=60, count=1, dtype="float32",
                       crs="EPSG:32619", transform=Affine(50.0, 0, 358000.0, 0, -50.0, 4680000.0),
                       ) as dst:
        dst.write(z.astype(np.float32), 1)
    return p


def test_plan_warns_when_the_budget_spans_few_cells(coarse, tmp_path):
    res = run("plan", coarse, "--vehicle", "bluerov2", "--budget", 600, "--iterations", 30,
              "--restarts", 1, "-o", tmp_path / "p.geojson")
    assert res.exit_code == 0, res.output
    warn = [line for line in res.stderr.splitlines() if line.startswith("warning:")]
    assert len(warn) == 1 and "12.0 cells of 50 m" in warn[0] and "1000 m" in warn[0]
    assert SurveyPlan.load(tmp_path / "p.geojson").warnings
    # the export of that plan says it too
    res = run("export", tmp_path / "p.geojson", "--vehicle", "bluerov2", "-o",
              tmp_path / "d.waypoints")
    assert "12.0 cells" in res.stderr


def test_short_expansion_is_warned(coarse, tmp_path):
    res = run("plan", coarse, "--vehicle", "bluerov2", "--budget", 2000, "--expansion", 60,
              "--iterations", 30, "--restarts", 1, "-o", tmp_path / "p.geojson")
    assert res.exit_code == 0, res.output
    assert "expansion distance is shorter than 2 cells (100 m)" in res.stderr


@pytest.mark.parametrize("command", ["plan", "export"])
def test_budget_under_two_cells_is_refused(coarse, tmp_path, command):
    res = run(command, coarse, "--vehicle", "bluerov2", "--budget", 90, "--iterations", 10,
              "-o", tmp_path / ("p.geojson" if command == "plan" else "d.waypoints"))
    assert_clean_error(res, "spans only 1.8 cell(s) of 50 m", "1000 m")


def test_info_says_what_budgets_it_serves(coarse):
    res = run("info", coarse)
    assert res.exit_code == 0, res.output
    assert "1000 m (20 cells) or more" in res.output and "under 100 m are refused" in res.output
