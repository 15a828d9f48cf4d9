"""``auvmission evaluate`` and ``auvmission plot`` end to end on a small site, bad input included."""

from __future__ import annotations

import json

import numpy as np
import pytest
from matplotlib.image import imread

from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.synthetic import make_site
from cli_helpers import assert_clean_error, run


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    s = make_site(rows=100, cols=100, seed=0)
    bathy, habitat = s.save(folder, name="small")
    return folder, bathy, habitat


@pytest.fixture(scope="module")
def plan_file(site):
    folder, _, _ = site
    wp = np.array([[358100.0, 4679600.0], [358200.0, 4679900.0], [358300.0, 4679650.0]])
    p = SurveyPlan(waypoints=wp, crs="EPSG:32619", planner="manual", vehicle="sparus2",
                   budget_m=400.0)
    path = folder / "plan.geojson"
    p.save(path)
    return path


EVAL = ["--budget", "400", "--planners", "rrt,mcts", "--runs", "2", "--iterations", "20",
        "--restarts", "1", "--transects", "5", "--jobs", "1"]


def test_evaluate_end_to_end(site, tmp_path):
    _, bathy, habitat = site
    out = tmp_path / "results"
    res = run("evaluate", bathy, "--habitat", habitat, *EVAL, "--param", "mcts.n_rollouts=2",
              "--no-figures", "-o", out)
    assert res.exit_code == 0, res.output
    assert "| M_K |" in res.stdout and "| M_H |" in res.stdout and "L_B" in res.stdout
    assert "## Held-out feature spaces" in res.stdout and "| M_K (held-out) |" in res.stdout
    d = json.loads((out / "results.json").read_text())
    assert d["settings"]["params"]["mcts"] == {"n_rollouts": 2}
    assert len(d["runs"]) == 4 and all(r["ok"] for r in d["runs"])
    assert (out / "results.md").read_text().strip() in res.stdout
    # A second run into the same folder needs --overwrite, and is refused before any work.
    again = run("evaluate", bathy, *EVAL, "--no-figures", "-o", out)
    assert_clean_error(again, "already exists", "--overwrite")
    ok = run("evaluate", bathy, *EVAL, "--no-figures", "-o", out, "--overwrite")
    assert ok.exit_code == 0, ok.output
    assert "| M_H |" not in ok.stdout


def test_evaluate_budget_sweep(site, tmp_path):
    _, bathy, _ = site
    out = tmp_path / "sweep"
    res = run("evaluate", bathy, "--budgets", "200,400", "--planners", "mcts", "--runs", "1",
              "--iterations", "10", "--restarts", "1", "--transects", "3", "--jobs", "1",
              "--no-figures", "-o", out)
    assert res.exit_code == 0, res.output
    assert "# Budget study" in res.stdout
    assert (out / "sweep.json").exists() and (out / "budget_400m" / "results.json").exists()


@pytest.mark.parametrize("args, fragment", [
    (["--planners", "rrt,nope"], "unknown planner 'nope'"),
    (["--planners", ","], "at least one planner"),
    (["--budgets", "1000,abc"], "--budgets"),
    (["--param", "k_nearest=3"], "PLANNER.KEY=VALUE"),
    (["--param", "tsp.time_limit_s=3"], "not in --planners"),
    (["--runs", "0"], "--runs"),
    (["--vehicle", "submarine9000"], "submarine9000"),
    (["--features", "missing.tif"], "missing.tif"),
    (["--eval-fits", "4"], "at least 5 fits"),
    (["--k-sweep", "5,x"], "--k-sweep"),
    (["--eval-centres", "0"], "--eval-centres"),
])
def test_evaluate_bad_input(site, tmp_path, args, fragment):
    _, bathy, _ = site
    base = ["evaluate", bathy, "--budget", "400", "--planners", "mcts", "--runs", "1",
            "--iterations", "5", "--transects", "2", "--jobs", "1", "--no-figures",
            "-o", tmp_path / "r"]
    # later options win in click: the bad one comes last
    res = run(*base, *args)
    assert_clean_error(res, fragment)


def test_evaluate_needs_a_budget(site, tmp_path):
    _, bathy, _ = site
    res = run("evaluate", bathy, "--planners", "mcts", "-o", tmp_path / "r")
    assert_clean_error(res, "--budget")


def test_evaluate_missing_raster(tmp_path):
    res = run("evaluate", tmp_path / "nope.tif", "--budget", "400", "-o", tmp_path / "r")
    assert_clean_error(res, "nope.tif")


@pytest.mark.parametrize("extra", [[], ["--background", "clusters"], ["--kind", "profile"],
                                   ["--kind", "feature-distance"]])
def test_plot_plan(site, plan_file, tmp_path, extra):
    _, bathy, _ = site
    out = tmp_path / "fig.png"
    res = run("plot", plan_file, "--bathy", bathy, "-o", out, *extra)
    assert res.exit_code == 0, res.output
    img = imread(out)
    assert img.shape[0] > 300 and img.shape[1] > 300


def test_plot_mission_file(site, plan_file, tmp_path):
    from auvmission import formats
    from auvmission.terrain.bathymetry import Bathymetry
    from auvmission.mission.model import Mission
    from auvmission.vehicle.profile import load_vehicle

    _, bathy_path, _ = site
    bathy = Bathymetry.open(bathy_path)
    v = load_vehicle("sparus2")
    m = Mission.from_plan(SurveyPlan.load(plan_file), v, bathy)
    mfile = tmp_path / "dive.csv"
    formats.write(m, mfile, vehicle=v)
    out = tmp_path / "map.png"
    res = run("plot", mfile, "--bathy", bathy_path, "-o", out)
    assert res.exit_code == 0, res.output
    assert imread(out).shape[1] > 300
    prof = run("plot", mfile, "--bathy", bathy_path, "-o", tmp_path / "p.png", "--kind",
               "profile", "--vehicle", "sparus2")
    assert prof.exit_code == 0, prof.output


def test_plot_bad_input(site, plan_file, tmp_path):
    folder, bathy, _ = site
    assert_clean_error(run("plot", plan_file, "--bathy", bathy, "-o", tmp_path / "fig.jpg"),
                       ".png")
    assert_clean_error(run("plot", tmp_path / "none.geojson", "--bathy", bathy, "-o",
                           tmp_path / "a.png"), "none.geojson")
    assert_clean_error(run("plot", plan_file, "--bathy", tmp_path / "none.tif", "-o",
                           tmp_path / "a.png"), "none.tif")
    # A plan far from the raster.
    far = SurveyPlan(waypoints=np.array([[500000.0, 4600000.0], [500100.0, 4600100.0]]),
                     crs="EPSG:32619")
    far_path = tmp_path / "far.geojson"
    far.save(far_path)
    res = run("plot", far_path, "--bathy", bathy, "-o", tmp_path / "b.png")
    assert res.exit_code == 2 and "Traceback" not in res.output
    # A profile needs a vehicle when the plan names none.
    anon = SurveyPlan(waypoints=SurveyPlan.load(plan_file).waypoints, crs="EPSG:32619")
    anon_path = tmp_path / "anon.geojson"
    anon.save(anon_path)
    assert_clean_error(run("plot", anon_path, "--bathy", bathy, "-o", tmp_path / "c.png",
                           "--kind", "profile"), "--vehicle")
    # An existing figure needs --overwrite.
    out = tmp_path / "d.png"
    assert run("plot", plan_file, "--bathy", bathy, "-o", out).exit_code == 0
    assert_clean_error(run("plot", plan_file, "--bathy", bathy, "-o", out), "--overwrite")
