"""One conformance suite for every registered planner (budget, constraints, determinism,
quality against random transects), plus the bad inputs every planner must refuse clearly."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
from affine import Affine

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import AuvMissionError, InputError, PlanningError
from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner, plan_multistart, planner_names
from auvmission.planners.start import choose_start
from auvmission.planners.transects import random_transects
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

NAMES = planner_names()
SEEDS = [0, 1, 2, 3]
REASONS = ("outside_operating_area", "seafloor_unknown", "shallower_than_operating", "depth_beyond_rating", "leg_too_long", "turn",
           "rise_too_steep", "descent_too_steep")


def checks(name):
    """What the planner declares the shared tests run it with (its small iteration counts keep
    the suite fast; the quality checks use more)."""
    return get_planner(name).checks


def _stop(name, iterations=None):
    return Termination(max_iterations=iterations or checks(name).iterations, time_limit_s=20.0)


def tight_vehicle():
    """A slow-turning vehicle (1 deg/s: a 57 m turn radius) limited to a 15 % rise."""
    return dataclasses.replace(load_vehicle("sparus2"), name="tight", max_turn_rate_deg_s=1.0,
                               max_rise_pct=15.0)


@pytest.fixture(scope="module")
def site():
    return make_site(rows=120, cols=120, seed=0)


@pytest.fixture(scope="module")
def synthetic(site):
    return build_problem(site.bathymetry, "sparus2", 500.0, habitat=site.habitat)


@pytest.fixture(scope="module")
def synthetic_tight(site):
    return build_problem(site.bathymetry, tight_vehicle(), 500.0, habitat=site.habitat)


@pytest.fixture(scope="module")
def crop(crop_path):
    return build_problem(crop_path, "sparus2", 800.0)


def _check_plan(problem, res):
    assert res.path.ndim == 2 and res.path.shape[1] == 2 and len(res.path) >= 2
    assert np.isfinite(res.path).all()
    assert res.length_m <= problem.budget_m + 1e-6
    ok, failures = problem.constraints.path_valid(res.path)
    assert ok, failures
    assert np.isfinite(res.metrics["m_k"])


# ---------------------------------------------------------------------- conformance
@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", NAMES)
def test_budget_and_constraints(name, seed, synthetic):
    res = get_planner(name).plan(synthetic, _stop(name), seed=seed)
    _check_plan(synthetic, res)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", NAMES)
def test_tight_vehicle(name, seed, synthetic_tight):
    res = get_planner(name).plan(synthetic_tight, _stop(name), seed=seed)
    _check_plan(synthetic_tight, res)


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_plan(name, synthetic):
    a = get_planner(name).plan(synthetic, _stop(name), seed=7)
    b = get_planner(name).plan(synthetic, _stop(name), seed=7)
    np.testing.assert_array_equal(a.path, b.path)


@pytest.mark.parametrize("name", NAMES)
def test_crop_within_budget_and_constraints(name, crop):
    res = get_planner(name).plan(crop, _stop(name), seed=0)
    _check_plan(crop, res)


@pytest.fixture(scope="module")
def crop_transect_metrics(crop):
    paths = random_transects(crop, n=20, seed=0)
    assert len(paths) == 20
    for p in paths:
        assert abs(np.hypot(*np.diff(p, axis=0).T).sum() - crop.budget_m) < 1e-6
        assert crop.constraints.path_valid(p)[0]
    return [crop.evaluate(p) for p in paths]


@pytest.fixture(scope="module")
def crop_transect_mk(crop_transect_metrics):
    return float(np.mean([m["m_k"] for m in crop_transect_metrics]))


#: The reward-driven ("informative") planners, judged on M_K (the paper's).
INFORMATIVE = [n for n in NAMES if checks(n).beats_transects_on == "m_k"]
#: The planners that target cluster coverage (Cluster-TSP), judged on M_C, not the reward.
COVERAGE = [n for n in NAMES if checks(n).beats_transects_on == "m_c"]


@pytest.mark.parametrize("name", INFORMATIVE)
def test_informative_planners_beat_random_transects(name, crop, crop_transect_mk):
    res = get_planner(name).plan(crop, _stop(name, checks(name).quality_iterations), seed=0)
    assert res.metrics["m_k"] < crop_transect_mk


@pytest.mark.parametrize("name", COVERAGE)
def test_coverage_planners_beat_random_transects_on_cluster_coverage(name, crop,
                                                                      crop_transect_metrics):
    transect_mc = float(np.mean([m["m_c"] for m in crop_transect_metrics]))
    res = get_planner(name).plan(crop, _stop(name, checks(name).quality_iterations), seed=0)
    _check_plan(crop, res)
    assert res.metrics["m_c"] > transect_mc


#: The adequate budget for the habitat tests: 2000 m on the 600 m x 600 m synthetic site, for a
#: vehicle (bluerov2) whose limits let it reach every class. Visiting all five classes means
#: crossing the site from the channel (west) to the slope (east) and from the reef (north) to the
#: rubble (south), about 1 km of straight legs; the rest of the budget explores within classes.
HABITAT_BUDGET_M = 2000.0
#: The planners that claim to visit every class there (their ``checks.habitat_iterations``
#: per restart, a fraction of the defaults, with the paper's three restarts).
HABITAT = [n for n in NAMES if checks(n).habitat_iterations is not None]


@pytest.fixture(scope="module")
def habitat_problem(site):
    return build_problem(site.bathymetry, "bluerov2", HABITAT_BUDGET_M, habitat=site.habitat)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("name", HABITAT)
def test_visits_every_habitat_class(name, seed, habitat_problem):
    # the planners never see the habitat labels: they explore the geometric feature space
    res = plan_multistart(get_planner(name), habitat_problem,
                          _stop(name, checks(name).habitat_iterations), seed=seed, restarts=3)
    assert res.metrics["m_h"] == 1.0
    assert res.length_m <= HABITAT_BUDGET_M + 1e-6


def test_rrt_is_anytime(synthetic):
    t0 = time.perf_counter()
    res = get_planner("rrt").plan(synthetic, Termination(time_limit_s=0.5), seed=0)
    assert res.status == "time_limit"
    assert time.perf_counter() - t0 < 10.0
    _check_plan(synthetic, res)


def test_informative_start_can_leave(synthetic, synthetic_tight):
    for problem in (synthetic, synthetic_tight):
        xy = choose_start(problem, np.random.default_rng(0))
        assert problem.constraints.state_valid(xy[None, :])[0]


def test_unknown_parameter_is_refused():
    with pytest.raises(InputError, match="no parameter"):
        get_planner("rrt", nonsense=1)


# ---------------------------------------------------------------------- bad input
def _grid(depth):
    return Bathymetry.from_array(depth, Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0),
                                 "EPSG:32619", values="depth")


@pytest.fixture(scope="module")
def mixed():
    """Deep water with land (west), a nodata hole and a shallow bank."""
    rng = np.random.default_rng(0)
    d = 20.0 + rng.normal(0, 0.05, (60, 60))
    d[:, :10] = -2.0  # land
    d[20:30, 30:40] = np.nan  # nodata
    d[45:58, 45:58] = 3.0  # too shallow for 3 m altitude + 2 m operating depth
    return _grid(d)


def test_budget_shorter_than_one_expansion(synthetic):
    with pytest.raises(InputError, match="shorter than one expansion"):
        build_problem(synthetic.bathymetry, "sparus2", 10.0)


@pytest.mark.parametrize("where, reason", [
    ((358020.0, 4679850.0), "seafloor_unknown"),  # on land
    ((358175.0, 4679875.0), "seafloor_unknown"),  # in the nodata hole
    ((358257.0, 4679743.0), "shallower_than_operating"),
    ((357000.0, 4679000.0), "outside the raster"),
])
def test_bad_start(mixed, where, reason):
    with pytest.raises(PlanningError, match=reason):
        build_problem(mixed, "sparus2", 500.0, start=where)


def test_good_start_is_used(mixed):
    problem = build_problem(mixed, "sparus2", 300.0, start=(358150.0, 4679800.0))
    res = get_planner("rrt").plan(problem, Termination(max_iterations=100), seed=0)
    np.testing.assert_allclose(res.path[0], [358150.0, 4679800.0])
    _check_plan(problem, res)


def test_no_feasible_start():
    d = np.full((40, 40), 3.0)  # everywhere too shallow ...
    d[18:21, 18:21] = 20.0  # ... but a pit far smaller than one 20 m leg
    problem = build_problem(_grid(d), "sparus2", 500.0)
    with pytest.raises(PlanningError, match=r"no feasible start.*shallower_than_operating \d+"):
        choose_start(problem, np.random.default_rng(0))


@pytest.mark.parametrize("name", NAMES)
def test_vehicle_too_deep_for_the_site(name, crop):
    v = dataclasses.replace(load_vehicle("sparus2"), min_operating_depth_m=500.0)
    problem = build_problem(crop.bathymetry, v, 500.0, features=crop.features)
    t0 = time.perf_counter()
    with pytest.raises(AuvMissionError, match="shallower_than_operating"):
        get_planner(name).plan(problem, _stop(name), seed=0)
    assert time.perf_counter() - t0 < 30.0


@pytest.mark.parametrize("name", NAMES)
def test_vehicle_limits_forbid_every_leg(name, crop):
    v = dataclasses.replace(load_vehicle("sparus2"), max_rise_pct=0.01, max_descent_pct=0.01)
    problem = build_problem(crop.bathymetry, v, 500.0, features=crop.features)
    t0 = time.perf_counter()
    with pytest.raises(AuvMissionError) as info:
        get_planner(name).plan(problem, _stop(name), seed=0)
    msg = str(info.value)
    assert "\n" not in msg
    assert any(f"{r} " in msg for r in ("rise_too_steep", "descent_too_steep")), msg
    assert time.perf_counter() - t0 < 30.0
