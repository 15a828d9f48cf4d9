"""No command writes over what it reads: an output that is one of its inputs (the same path,
another spelling of it, a symbolic or hard link) or another of its outputs is refused before any
work, with or without --overwrite: exit 2, one line naming both options, the input unchanged."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest
from cli_helpers import CROP, assert_clean_error, run

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.cli.common import check_outputs
from auvmission.core.errors import InputError
from auvmission.planners.plan import SurveyPlan


@pytest.fixture
def site(tmp_path):
    """A copy of the crop (never the test data itself: a failing check would overwrite it), a
    plan over it recording where it is, and the BlueROV2 dive exported from the plan."""
    raster = tmp_path / "site.tif"
    shutil.copy(CROP, raster)
    b = Bathymetry.open(raster)
    x0, y0, _, _ = b.bounds
    pts = [(300, 300), (400, 320), (460, 420), (380, 500), (300, 440)]
    plan = SurveyPlan(np.array([[x0 + a, y0 + c] for a, c in pts], float), b.crs,
                      vehicle="bluerov2", bathymetry_sha256=b.sha256,
                      bathymetry_path=str(raster))
    plan.save(tmp_path / "plan.geojson")
    dive = tmp_path / "dive.waypoints"
    res = run("export", tmp_path / "plan.geojson", "--vehicle", "bluerov2", "-o", dive)
    assert res.exit_code == 0, res.output + res.stderr
    return {"raster": raster, "plan": tmp_path / "plan.geojson", "dive": dive,
            "folder": tmp_path}


class Unchanged:
    """The bytes of some files, to check that a refused command left them as they were."""

    def __init__(self, *paths):
        self.before = {p: p.read_bytes() for p in paths}

    def check(self):
        for p, data in self.before.items():
            assert p.read_bytes() == data, f"{p} was changed"


def refused(res, *fragments):
    assert_clean_error(res, *fragments, code=2)
    assert "already exists" not in res.stderr  # not the advice to pass --overwrite


# ------------------------------------------------------------------------------- export
def test_export_onto_its_plan(site):
    keep = Unchanged(site["plan"])
    for extra in ((), ("--overwrite",)):
        res = run("export", site["plan"], "--vehicle", "bluerov2", "-o", site["plan"], *extra)
        refused(res, f"-o {site['plan']} is the same file as SOURCE {site['plan']}",
                "give -o another path")
    keep.check()


def test_export_onto_its_plan_spelled_otherwise_or_through_a_link(site, tmp_path):
    keep = Unchanged(site["plan"])
    sub = tmp_path / "sub"
    sub.mkdir()
    os.symlink(site["plan"], tmp_path / "link.geojson")
    os.link(site["plan"], tmp_path / "hard.geojson")
    for out in (sub / ".." / "plan.geojson", tmp_path / "." / "plan.geojson",
                tmp_path / "link.geojson", tmp_path / "hard.geojson"):
        res = run("export", site["plan"], "--vehicle", "bluerov2", "-o", out, "--overwrite")
        refused(res, f"-o {out} is the same file as SOURCE")
    keep.check()


def test_export_of_a_plan_onto_the_raster_it_was_made_on(site):
    keep = Unchanged(site["raster"], site["plan"])
    res = run("export", site["plan"], "--vehicle", "bluerov2", "-o", site["raster"],
              "--format", "mavlink", "--overwrite")
    refused(res, f"-o {site['raster']} is the same file as the plan's raster")
    res = run("export", site["plan"], "--vehicle", "bluerov2", "-o", site["folder"] / "d.xml",
              "--report", site["raster"], "--overwrite")
    refused(res, f"--report {site['raster']} is the same file as the plan's raster")
    keep.check()


def test_export_in_one_step_onto_the_raster(site):
    keep = Unchanged(site["raster"])
    for flags in (("-o", site["raster"], "--format", "mavlink"),
                  ("-o", site["folder"] / "d.waypoints", "--plan-out", site["raster"])):
        res = run("export", site["raster"], "--vehicle", "bluerov2", "--budget", 400,
                  "--planner", "rrt", "--iterations", 50, "--restarts", 1, *flags, "--overwrite")
        refused(res, "is the same file as SOURCE", str(site["raster"]))
        assert "planning" not in res.output  # refused before any work
    keep.check()


def test_export_two_outputs_on_one_path(site):
    out = site["folder"] / "d.waypoints"
    res = run("export", site["plan"], "--vehicle", "bluerov2", "-o", out, "--report", out)
    refused(res, f"-o {out} and --report {out} are the same file",
            "give each output its own path")
    assert not out.exists()


# ----------------------------------------------------------------------------- validate
def test_validate_report_onto_the_mission_or_the_bathymetry(site):
    keep = Unchanged(site["dive"], site["raster"])
    dive, raster = site["dive"], site["raster"]
    for flag, out, what in (("--json", dive, "MISSION_FILE"), ("--report", dive, "MISSION_FILE"),
                            ("--profile", raster, "--bathy"), ("--json", raster, "--bathy")):
        res = run("validate", dive, "--bathy", raster, "--vehicle", "bluerov2", flag, out,
                  "--overwrite")
        refused(res, f"{flag} {out} is the same file as {what} ")
        assert "verdict" not in res.output and "validation" not in res.output
    keep.check()


def test_validate_of_a_plan_onto_its_raster(site):
    keep = Unchanged(site["raster"], site["plan"])
    res = run("validate", site["plan"], "--vehicle", "bluerov2", "--json", site["raster"],
              "--overwrite")
    refused(res, f"--json {site['raster']} is the same file as the plan's raster")
    keep.check()


def test_validate_through_a_link_onto_the_mission(site, tmp_path):
    keep = Unchanged(site["dive"])
    os.symlink(site["dive"], tmp_path / "report.html")
    res = run("validate", site["dive"], "--bathy", site["raster"], "--vehicle", "bluerov2",
              "--report", tmp_path / "report.html", "--overwrite")
    refused(res, "--report", "is the same file as MISSION_FILE")
    keep.check()


def test_validate_two_outputs_on_one_path(site, tmp_path):
    out = tmp_path / "r.json"
    res = run("validate", site["dive"], "--bathy", site["raster"], "--vehicle", "bluerov2",
              "--json", out, "--report", tmp_path / "." / "r.json")
    refused(res, f"--json {out} and --report", "are the same file")
    assert not out.exists()


# --------------------------------------------------------------- plan, features, plot
def test_plan_onto_its_raster_or_its_zones(site, tmp_path):
    zones = tmp_path / "zones.geojson"
    zones.write_text('{"type": "FeatureCollection", "features": []}\n')
    keep = Unchanged(site["raster"], zones)
    res = run("plan", site["raster"], "--vehicle", "bluerov2", "--budget", 400, "-o",
              site["raster"], "--overwrite")
    refused(res, f"-o {site['raster']} is the same file as BATHY")
    res = run("plan", site["raster"], "--vehicle", "bluerov2", "--budget", 400, "--avoid", zones,
              "-o", zones, "--overwrite")
    refused(res, f"-o {zones} is the same file as --avoid {zones}")
    keep.check()


def test_features_onto_its_raster(site):
    keep = Unchanged(site["raster"])
    res = run("features", site["raster"], "-o", site["raster"], "--overwrite")
    refused(res, f"-o {site['raster']} is the same file as BATHY")
    keep.check()


def test_plot_onto_what_it_draws(site, tmp_path):
    keep = Unchanged(site["plan"], site["dive"])
    res = run("plot", site["plan"], "-o", site["plan"], "--overwrite")
    refused(res, f"-o {site['plan']} is the same file as PLAN_OR_MISSION")
    os.symlink(site["dive"], tmp_path / "map.png")
    res = run("plot", site["dive"], "--bathy", site["raster"], "-o", tmp_path / "map.png",
              "--overwrite")
    refused(res, "is the same file as PLAN_OR_MISSION")
    keep.check()


# ------------------------------------------------------------------- campaign, evaluate
def test_campaign_onto_a_prior_dive_in_its_folder(site, tmp_path):
    """An earlier campaign's dive1.geojson given as --prior, with -o that campaign's folder and
    --overwrite, would be replaced by the new dive 1."""
    camp = tmp_path / "camp"
    camp.mkdir()
    prior = camp / "dive1.geojson"
    shutil.copy(site["plan"], prior)
    keep = Unchanged(prior)
    res = run("campaign", site["raster"], "--vehicle", "bluerov2", "--budget", 400, "--dives", 2,
              "--prior", prior, "-o", camp, "--overwrite")
    refused(res, f"-o {prior} is the same file as --prior {prior}")
    assert "planning" not in res.stderr
    keep.check()


def test_evaluate_onto_an_input_in_its_folder(site, tmp_path):
    res_dir = tmp_path / "res"
    res_dir.mkdir()
    cands = res_dir / "campaign.json"  # written by evaluate --campaign into that folder
    cands.write_text('{"type": "FeatureCollection", "features": []}\n')
    keep = Unchanged(cands)
    res = run("evaluate", site["raster"], "--vehicle", "bluerov2", "--budget", 400,
              "--campaign", "--launch-candidates", cands, "-o", res_dir, "--overwrite")
    refused(res, f"-o {cands} is the same file as --launch-candidates {cands}")
    keep.check()


# --------------------------------------------------------------------- the check itself
def test_check_outputs_cases(tmp_path):
    a = tmp_path / "a.tif"
    a.write_bytes(b"x")
    # inputs that are not files (a box, a shipped vehicle's name, a missing file) are left out
    check_outputs({"--area": "0,0,1,1", "--vehicle": "sparus2", "--bathy": tmp_path / "no.tif"},
                  {"-o": tmp_path / "no.tif"})
    check_outputs({"BATHY": a, "--avoid": (), "--prior": [None]}, {"-o": tmp_path / "b.tif",
                                                                   "--json": None})
    with pytest.raises(InputError, match=r"-o .*a.tif is the same file as --avoid"):
        check_outputs({"--avoid": [tmp_path / "z.geojson", a]}, {"-o": a})
    with pytest.raises(InputError, match="are the same file"):
        check_outputs({}, {"-o": tmp_path / "new.json", "--json": f"{tmp_path}/./new.json"})
