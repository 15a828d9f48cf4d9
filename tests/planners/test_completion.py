"""Path completion (``complete_path``) and InfoRRT's return rule on a synthetic site."""

import numpy as np
import pytest

from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner
from auvmission.planners.completion import (COMPLETION_INCLINE_MARGIN, complete_path,
                                            completion_constraints, coverage_gain)
from auvmission.planners.start import step_length_m
from auvmission.planners.toolkit import AimPool, pairwise_distances
from auvmission.terrain.synthetic import make_site

BUDGET_M = 1200.0


@pytest.fixture(scope="module")
def problem():
    site = make_site(rows=100, cols=100, seed=2)
    return build_problem(site.bathymetry, "sparus2", BUDGET_M, habitat=site.habitat)


def _pool(problem):
    pool = AimPool.draw(problem, 3000, np.random.default_rng(0))
    return pool, pairwise_distances(pool.z, problem.space.centres_w_)


@pytest.fixture(scope="module")
def pool(problem):
    return _pool(problem)


def _complete(problem, pool, path):
    step = step_length_m(problem)
    return complete_path(problem, path, BUDGET_M, step, 0.25 * step, *pool)


def test_coverage_gain_is_the_m_k_decrease():
    centre_d = np.array([1.0, 0.5, 2.0])
    pool_cd = np.array([[0.5, 0.5, 3.0], [2.0, 0.1, 0.0], [9.0, 9.0, 9.0]])
    np.testing.assert_allclose(coverage_gain(centre_d, pool_cd), [0.5, 2.4, 0.0])


@pytest.fixture(scope="module")
def open_problem():
    """The same site for a vehicle that climbs 50 %: every terrain type is open to it."""
    site = make_site(rows=100, cols=100, seed=2)
    return build_problem(site.bathymetry, "bluerov2", BUDGET_M, habitat=site.habitat)


def _prefix(problem, seed):
    start = problem.random_valid_xy(1, np.random.default_rng(seed))[0]
    prefix = np.array([start, start + [0.0, step_length_m(problem)]])
    assert problem.constraints.path_valid(prefix)[0]
    return prefix


def test_completion_spends_the_budget_within_the_constraints(open_problem):
    problem = open_problem
    prefix = _prefix(problem, 3)
    path, centre_d = _complete(problem, _pool(problem), prefix)
    np.testing.assert_array_equal(path[:2], prefix)
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    assert BUDGET_M - 0.25 * step_length_m(problem) <= length <= BUDGET_M + 1e-6
    ok, failures = problem.constraints.path_valid(path)
    assert ok, failures
    # the added legs keep more of the incline limits in hand than the tree's
    ok, failures = completion_constraints(problem.constraints).path_valid(path[1:])
    assert ok, failures
    # the tracked centre distances are the path's M_K as evaluated, and completing lowers it
    m_k = problem.evaluate(path)["m_k"]
    assert centre_d.sum() == pytest.approx(m_k, rel=1e-9)
    assert m_k < problem.evaluate(prefix)["m_k"]


def test_completion_stops_cleanly_in_a_dead_end(problem, pool):
    # From this start sparus2 (15 % climb) flies north along the channel floor to the site's
    # edge, where it can neither climb the walls nor turn round within one leg.
    prefix = _prefix(problem, 3)
    path, centre_d = _complete(problem, pool, prefix)
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    assert length < BUDGET_M - step_length_m(problem)
    ok, failures = problem.constraints.path_valid(path)
    assert ok, failures
    m_k = problem.evaluate(path)["m_k"]
    assert centre_d.sum() == pytest.approx(m_k, rel=1e-9)
    assert m_k < problem.evaluate(prefix)["m_k"]


def test_completion_constraints_are_never_looser(problem):
    c = problem.constraints
    strict = completion_constraints(c)
    assert strict.incline_margin == min(COMPLETION_INCLINE_MARGIN, c.incline_margin)
    assert strict.max_rise <= c.max_rise and strict.max_descent <= c.max_descent
    assert strict.max_turn_rad(50.0) == c.max_turn_rad(50.0)
    assert completion_constraints(strict) is strict


def test_completion_from_a_lone_start(problem, pool):
    start = problem.random_valid_xy(1, np.random.default_rng(4))[0]
    path, centre_d = _complete(problem, pool, start[None, :])
    assert len(path) > 2
    np.testing.assert_array_equal(path[0], start)
    assert problem.constraints.path_valid(path)[0]
    assert centre_d.sum() == pytest.approx(problem.evaluate(path)["m_k"], rel=1e-9)


def test_completion_is_deterministic(problem, pool):
    start = problem.random_valid_xy(1, np.random.default_rng(5))[0]
    a, _ = _complete(problem, pool, start[None, :])
    b, _ = _complete(problem, pool, start[None, :])
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("complete", [True, False])
def test_return_rule_ranks_candidates_by_m_k(problem, complete):
    res = get_planner("rrt", complete=complete).plan(problem, Termination(max_iterations=200),
                                                    seed=1)
    assert res.info["candidates"] >= 1
    assert res.info["m_k_ranked"] == pytest.approx(res.metrics["m_k"], rel=1e-9)
    assert (res.info["completion_legs"] > 0) == complete
    assert res.length_m <= BUDGET_M + 1e-6
    assert problem.constraints.path_valid(res.path)[0]


def test_completed_candidates_beat_the_tree_alone(problem):
    stop = Termination(max_iterations=200)
    full = get_planner("rrt").plan(problem, stop, seed=2)
    tree = get_planner("rrt", complete=False).plan(problem, Termination(max_iterations=200),
                                                   seed=2)
    assert full.metrics["m_k"] < tree.metrics["m_k"]
