"""The bounds on every size that grows with the input (:mod:`auvmission.core.bounds`): the budget
against the vehicle and the site, legs, iterations, restarts, planner parameters, the raster
window and the drift-band masks. Each refusal is one line with the numbers and the fix, made
before anything is sized by it; the worst cases run as the real command, in a subprocess under a
memory limit, and must be refused (exit 2) without a traceback."""

from __future__ import annotations

import os
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from auvmission.core import bounds
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import Constraints
from auvmission.core.errors import InputError, PlanningError
from auvmission.terrain.features.geometric import geometric_features
from auvmission.planners import templates
from auvmission.planners.base import Termination, get_planner, plan_multistart
from auvmission.planners.problem import SurveyProblem
from auvmission.featurespace.space import FeatureSpace
from auvmission.vehicle.profile import load_vehicle

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
CROP = ROOT / "tests" / "data" / "duxbury_hull_5m_200x200.tif"


@pytest.fixture(scope="module")
def parts():
    bathy = Bathymetry.open(CROP)
    fr = geometric_features(bathy)
    space = FeatureSpace(n_pool=2000, n_centres=10, n_clusters=5, random_state=0).fit(fr)
    return bathy, fr, space, load_vehicle("sparus2")


def problem_of(parts, budget_m, **kw):
    bathy, fr, space, vehicle = parts
    return SurveyProblem(bathy, fr, space, vehicle, budget_m=budget_m, **kw)


@pytest.fixture(scope="module")
def big_vehicle(tmp_path_factory):
    """The Sparus II with an endurance no battery has (100 000 km): only the site bounds it."""
    lines = [ln for ln in (ROOT / "vehicles" / "sparus2.toml").read_text().splitlines()
             if not ln.startswith(("battery_capacity_wh", "cruise_power_w", "hotel_power_w",
                                   "name"))]
    top = lines.index("[software]")
    lines[top:top] = ["endurance_m = 1e8", ""]
    path = tmp_path_factory.mktemp("vehicle") / "bigsub.toml"
    path.write_text('name = "bigsub"\n' + "\n".join(lines) + "\n")
    return path


# ---------------------------------------------------------------------- the budget
def test_a_budget_beyond_the_vehicles_endurance_is_refused_with_the_numbers():
    v = load_vehicle("sparus2")
    with pytest.raises(InputError) as err:
        bounds.check_endurance(30000.0, v)
    msg = str(err.value)
    # 1400 Wh less the 20 % reserve at 130 + 45 W, and the payload's 20 W: 5.74 h at 1 m/s
    assert "usable endurance of 20677 m" in msg and "20 % reserve" in msg
    assert "the payload's 20 W while imaging" in msg and "--budget 20676 or less" in msg
    assert v.plannable_length_m == pytest.approx(1400 * 0.8 * 3600 / 195)
    bounds.check_endurance(v.plannable_length_m, v)  # the whole plannable length is allowed
    with pytest.raises(InputError):
        bounds.check_endurance(v.usable_endurance_m, v)  # not the cruise draw's endurance


def test_a_budget_beyond_the_site_is_refused(parts):
    bathy = parts[0]
    limit = bounds.site_length_m(bathy)
    assert limit == pytest.approx(int(bathy.valid.sum()) * bathy.cell_size)
    with pytest.raises(InputError, match="more than the site can use"):
        bounds.check_site(limit * 1.01, bathy)
    with pytest.raises(InputError, match="more than the site can use"):
        problem_of(parts, limit * 1.01)  # the library's own problems are held to it too
    bounds.check_site(limit, bathy)


def test_legs_too_short_for_the_budget_are_refused(parts):
    with pytest.raises(InputError, match="legs of 0.01 m") as err:
        problem_of(parts, 2000.0, expansion_m=0.01)
    assert str(bounds.MAX_LEGS) in str(err.value)


def test_the_raster_window_is_checked_before_it_is_read():
    with pytest.raises(InputError, match="200 x 200 = 40000 cells, more than the 1000"):
        Bathymetry.open(CROP, max_cells=1000)
    assert Bathymetry.open(CROP, max_cells=40000).shape == (200, 200)


# ---------------------------------------------------------------------- iterations, restarts
def test_iterations_and_restarts_have_upper_bounds():
    with pytest.raises(InputError, match="at most 100000000 per start"):
        Termination(max_iterations=10 ** 12)
    with pytest.raises(InputError, match="--restarts 1000000000000: at most 1000"):
        # refused before the seeds of the restarts are drawn or the problem looked at
        plan_multistart(get_planner("rrt"), None, Termination(max_iterations=10),
                        restarts=10 ** 12)


@pytest.mark.parametrize("name", ["rrt", "mcts"])
def test_a_search_tree_that_would_not_fit_is_refused_before_it_grows(parts, name):
    problem = problem_of(parts, 2000.0)
    planner = get_planner(name)
    per = planner.memory_estimate(problem, 10_000) / 10_000
    assert 1_000 < per < 100_000  # bytes an iteration: about the node's arrays
    with pytest.raises(InputError, match=r"iterations would hold about .* give --iterations"):
        planner.plan(problem, Termination(max_iterations=50_000_000))
    # a run bounded by time alone stops at the iterations that fit
    capped = planner.bounded(problem, Termination(time_limit_s=3600.0))
    assert capped.max_iterations is None  # nothing is sized by it in advance
    assert 10_000 < capped.iteration_cap < bounds.MAX_ITERATIONS
    assert planner.memory_estimate(problem, capped.iteration_cap) <= bounds.SEARCH_MEMORY_BYTES
    assert capped.start().done(capped.iteration_cap) and not capped.done(10)
    # the paper's 10 000 iterations are well within it
    assert planner.bounded(problem, Termination(max_iterations=10_000)).max_iterations == 10_000


def test_planner_size_parameters_have_upper_bounds():
    with pytest.raises(InputError, match=r"aim_pool = 100000000: it takes a whole number in"):
        get_planner("rrt", aim_pool=100_000_000)
    with pytest.raises(InputError, match="max_nodes_per_cluster"):
        get_planner("tsp", max_nodes_per_cluster=100_000)


def test_tsp_refuses_more_nodes_than_it_can_pair(parts):
    problem = problem_of(parts, 800.0)
    with pytest.raises(InputError, match="candidate nodes, more than the 500"):
        get_planner("tsp", n_clusters=50, max_nodes_per_cluster=20).plan(
            problem, Termination(max_iterations=5))


# ---------------------------------------------------------------------- what the sizes allocate
def test_template_batches_shrink_with_the_templates_samples(parts):
    assert templates.TemplatePlacement.batch_size(problem_of(parts, 800.0)) == templates.BATCH
    long = problem_of(parts, 150_000.0)
    n = templates.TemplatePlacement.batch_size(long)
    assert 1 <= n < templates.BATCH
    per = 2.0 * long.budget_m / long.sample_spacing_m + 64.0
    assert n * per <= bounds.SAMPLES_PER_BATCH


def test_templates_and_transects_that_cannot_fit_on_the_raster_say_so(parts):
    long = problem_of(parts, 150_000.0)  # within the site's length, far beyond its extent
    with pytest.raises(PlanningError, match="fits on the raster"):
        get_planner("templates").plan(long, Termination(max_iterations=10))
    with pytest.raises(PlanningError, match="cannot fit on the raster"):
        get_planner("transect").plan(long, Termination(max_iterations=10))


def test_drift_band_masks_stop_at_the_band_wider_than_the_raster(parts):
    bathy, _, _, vehicle = parts
    cons = Constraints(bathy, vehicle, along_default_m=1e6)  # a 10 km drift radius at the end
    m = cons.masks
    cap = m.band_cap()
    assert int(m.band(cons.radius(1e6))) > 10 * cap
    p0 = np.array([[bathy.bounds[0] + 500.0, bathy.bounds[1] + 500.0]])
    cons.legs_valid(p0, p0 + [[0.0, 50.0]], np.array([np.nan]))
    n = bathy.rows * bathy.cols
    assert len(m._stack) // n <= cap  # one set of flags per band up to the cap, no more
    wide = int(m.band(cons.radius(1e6)))
    assert m._slot[wide] == m._slot[cap]
    assert not m.drift_ok(wide, exact=True).any()


# ---------------------------------------------------------------------- the real commands
MEMORY_LIMIT = 2 * 1024 ** 3  # address space: the refusals come before anything that large


def _limited():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def run_limited(*args):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "auvmission", *map(str, args)],
                          preexec_fn=_limited, capture_output=True, text=True, timeout=60,
                          env=env, cwd=ROOT)


def assert_refused(res, fragment):
    out = res.stdout + res.stderr
    assert res.returncode == 2, out
    errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error: ")]
    assert len(errors) == 1 and fragment in errors[0], out
    assert "Traceback" not in out and "out of memory" not in out


@pytest.mark.parametrize("planner", ["templates", "rrt", "mcts", "tsp"])
def test_a_huge_budget_is_refused_under_a_memory_limit(tmp_path, planner):
    res = run_limited("plan", SAMPLE, "--planner", planner, "--iterations", 200, "--restarts", 1,
                      "--budget", "1e7", "-o", tmp_path / "out.geojson")
    assert_refused(res, "usable endurance of 20677 m")
    assert not (tmp_path / "out.geojson").exists()


@pytest.mark.parametrize("planner", ["templates", "rrt"])
def test_a_budget_beyond_the_site_is_refused_under_a_memory_limit(tmp_path, big_vehicle,
                                                                   planner):
    res = run_limited("plan", SAMPLE, "--vehicle", big_vehicle, "--planner", planner,
                      "--iterations", 200, "--restarts", 1, "--budget", "1e7",
                      "-o", tmp_path / "out.geojson")
    assert_refused(res, "more than the site can use")


@pytest.mark.parametrize("extra, fragment", [
    (["--planner", "rrt", "--iterations", 10 ** 12], "at most 100000000 per start"),
    (["--planner", "mcts", "--iterations", 50_000_000], "of search state"),
    (["--planner", "rrt", "--iterations", 10, "--restarts", 10 ** 12], "--restarts"),
    (["--planner", "templates", "--param", f"n_candidates={10 ** 12}"], "n_candidates"),
    (["--planner", "mcts", "--iterations", 10, "--param", "n_rollouts=10000",
      "--param", "n_aim_rollout=100000"], "even one iteration"),
])
def test_absurd_iterations_and_sizes_are_refused_under_a_memory_limit(tmp_path, extra,
                                                                      fragment):
    res = run_limited("plan", CROP, "--budget", 2000, *extra, "-o", tmp_path / "out.geojson")
    assert_refused(res, fragment)
