"""InfoMCTS (``mcts``): tree shape rules, value normalisation, the Patten backup, constraint-checked
legs and determinism, on the real 200 x 200 Duxbury crop with the Sparus II profile."""

import math

import numpy as np
import pytest

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import angle_diff
from auvmission.core.errors import InputError
from auvmission.terrain.features.geometric import geometric_features
from auvmission.planners import mcts
from auvmission.planners.base import Termination, get_planner, planner_names
from auvmission.planners.problem import SurveyProblem
from auvmission.featurespace.space import FeatureSpace
from auvmission.vehicle.profile import load_vehicle

BUDGET_M = 800.0


@pytest.fixture(scope="module")
def problem(crop_path):
    bathy = Bathymetry.open(crop_path)
    fr = geometric_features(bathy)
    space = FeatureSpace(n_pool=2000, n_centres=10, n_clusters=5, random_state=0).fit(fr)
    return SurveyProblem(bathy, fr, space, load_vehicle("sparus2"), budget_m=BUDGET_M)


def run(problem, seed=0, iterations=120, **params):
    planner = get_planner("mcts", **params)
    res = planner.plan(problem, Termination(max_iterations=iterations), seed=seed)
    return planner, res


@pytest.fixture(scope="module")
def planned(problem):
    return run(problem, seed=3, iterations=150, max_children=3, min_sibling_angle_deg=30.0)


def test_registered():
    assert "mcts" in planner_names()


def test_children_cap_and_sibling_angle(planned):
    _, res = planned
    tree = res.run_state.tree
    assert len(tree) > 20
    assert max(len(c) for c in tree.children) <= 3
    assert max(len(c) for c in tree.children) == 3  # the cap is reached somewhere
    for kids in tree.children:
        hs = [tree.heading[c] for c in kids]
        for i in range(len(hs)):
            for j in range(i + 1, len(hs)):
                assert angle_diff(hs[i], hs[j]) >= math.radians(30.0) - 1e-9


def test_tree_legs_are_valid_motions(planned, problem):
    _, res = planned
    tree = res.run_state.tree
    cons = problem.constraints
    for v in range(1, len(tree)):
        u = tree.parent[v]
        h = tree.heading[u]
        assert cons.leg_reason(tree.xy[u], tree.xy[v], None if math.isnan(h) else h,
                               count=False) is None
        assert tree.cost[v] <= BUDGET_M + 1e-6


@pytest.mark.parametrize("mode", ["depth", "root"])
def test_normalised_values_in_unit_interval(problem, mode):
    _, res = run(problem, seed=1, iterations=80, normalise=mode)
    tree = res.run_state.tree
    vals = np.array([tree.normalised(c) for c in range(1, len(tree))])
    assert np.all(vals >= 0.0) and np.all(vals <= 1.0)
    assert vals.max() > 0.0
    if mode == "depth":
        # each value is divided by the running max of the values seen at its depth
        depths = np.array(tree.depth[1:])
        q = np.array(tree.Q[1:])
        for d in np.unique(depths):
            m = tree.max_q_depth[d]
            assert m >= q[depths == d].max() > 0.0
            np.testing.assert_allclose(vals[depths == d], q[depths == d] / m)
    else:
        assert tree.max_return >= max(tree.Q[1:])


def _direct_q(tree, v):
    """The Patten value computed recursively from the definitions."""
    s = tree.r[v] + sum(tree.N[c] * _direct_q(tree, c) for c in tree.children[v])
    return tree.eta ** tree.depth[v] * tree.R[v] + s / tree.N[v]


def test_backprop_matches_the_patten_formula():
    t = mcts.SearchTree(eta=0.9)
    z = np.zeros((1, 2))
    root = t.add(-1, (0, 0), math.nan, 0.0, 0.0, z)
    t.backprop(root, 1.0)
    a = t.add(root, (0, 1), 0.0, 1.0, 2.0, z)
    t.backprop(a, 4.0)
    b = t.add(root, (1, 0), math.pi / 2, 1.0, 1.0, z)
    t.backprop(b, 2.0)
    c = t.add(a, (0, 2), 0.0, 2.0, 3.0, z)
    t.backprop(c, 5.0)
    # by hand: Q_c = 0.9^2 * 3 + 5; Q_a = 0.9 * 2 + (4 + Q_c) / 2; Q_b = 0.9 + 2;
    # Q_root = (1 + 2 Q_a + Q_b) / 4
    q_c = 0.81 * 3 + 5
    q_a = 0.9 * 2 + (4 + q_c) / 2
    q_b = 0.9 * 1 + 2
    q_root = (1 + 2 * q_a + q_b) / 4
    assert t.N == [4, 2, 1, 1]
    assert t.Q[c] == pytest.approx(q_c)
    assert t.Q[a] == pytest.approx(q_a)
    assert t.Q[b] == pytest.approx(q_b)
    assert t.Q[root] == pytest.approx(q_root)
    for v in range(len(t)):
        assert t.Q[v] == pytest.approx(_direct_q(t, v))
    # running max per depth and the normalised values
    assert t.max_q_depth[1] == pytest.approx(max(q_a, q_b, 0.9 * 2 + 4))
    assert 0.0 <= t.normalised(b) < t.normalised(a) <= 1.0
    # UCT picks the better child when visits are equal, and explores the less visited one
    assert t.uct_child(root, 0.0) == a
    assert t.uct_child(root, 100.0) == b


def test_backprop_on_a_planned_tree(planned):
    _, res = planned
    tree = res.run_state.tree
    assert tree.N[0] == len(tree)  # one simulation per node
    for v in range(len(tree)):
        assert tree.N[v] == 1 + sum(tree.N[c] for c in tree.children[v])
        assert tree.Q[v] == pytest.approx(_direct_q(tree, v), rel=1e-9)


def test_plan_is_valid_and_within_budget(planned, problem):
    _, res = planned
    assert res.length_m <= BUDGET_M + 1e-6
    ok, failures = problem.constraints.path_valid(res.path)
    assert ok, failures
    assert res.status == "iteration_limit" and res.iterations == 150
    assert res.info["extracted"] in ("greedy", "rollout")
    assert res.metrics["m_k"] == pytest.approx(
        min(res.info["m_k_greedy"], res.info["m_k_rollout"]), rel=1e-6)


def test_completion_spends_the_budget(problem):
    # the extracted path is completed to the budget unless it ends in a dead end (and then
    # only when that path explains the feature space better than a continuation would)
    lengths = [run(problem, seed=s, iterations=60)[1].length_m for s in range(6)]
    assert max(lengths) <= BUDGET_M + 1e-6
    assert sum(length > 0.9 * BUDGET_M for length in lengths) >= 5, lengths


def test_given_start_is_used(problem):
    start = problem.random_valid_xy(1, np.random.default_rng(5))[0]
    p2 = SurveyProblem(problem.bathymetry, problem.features, problem.space, problem.vehicle,
                       budget_m=BUDGET_M, start=start)
    _, res = run(p2, seed=0, iterations=30)
    np.testing.assert_allclose(res.path[0], start)


def test_same_seed_same_plan(problem):
    _, a = run(problem, seed=7, iterations=60)
    _, b = run(problem, seed=7, iterations=60)
    _, c = run(problem, seed=8, iterations=60)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.rewards == b.rewards
    assert a.path.shape != c.path.shape or not np.array_equal(a.path, c.path)


def test_legs_valid_matches_one_leg_checks(problem):
    """The constraints' many-start check (what InfoMCTS's rollouts use) gives the one-leg
    answers, heading carried."""
    rng = np.random.default_rng(0)
    cons = problem.constraints
    p0 = problem.random_valid_xy(60, rng)
    bearing = rng.uniform(-math.pi, math.pi, 60)
    length = rng.uniform(10.0, 60.0, 60)
    p1 = p0 + length[:, None] * np.column_stack([np.sin(bearing), np.cos(bearing)])
    heading = rng.uniform(-math.pi, math.pi, 60)
    heading[::7] = np.nan
    ok, reasons = cons.legs_valid(p0, p1, heading, return_reasons=True, count=False)
    expect = [cons.leg_reason(a, b, None if math.isnan(h) else h, count=False)
              for a, b, h in zip(p0, p1, heading)]
    assert reasons == expect
    np.testing.assert_array_equal(ok, [e is None for e in expect])
    assert (~ok).any() and ok.any()
    # one shared start
    ok1, reasons1 = cons.legs_valid(np.repeat(p0[:1], 60, axis=0), p1 - p0 + p0[0],
                                    np.full(60, heading[1]), return_reasons=True, count=False)
    expect1 = [cons.leg_reason(p0[0], b, heading[1], count=False) for b in p1 - p0 + p0[0]]
    assert reasons1 == expect1


def test_sequential_rewards_brute_force():
    rng = np.random.default_rng(1)
    new = rng.normal(size=(7, 3))
    prefix = rng.normal(size=(4, 3))
    got = mcts.sequential_rewards(new, prefix)
    for j in range(7):
        pool = np.vstack([prefix, new[:j]])
        assert got[j] == pytest.approx(np.linalg.norm(pool - new[j], axis=1).min())
    first = mcts.sequential_rewards(new, np.zeros((0, 3)))
    assert math.isinf(first[0]) and np.isfinite(first[1:]).all()


@pytest.mark.parametrize("params", [{"eta": 0.0}, {"max_children": 0}, {"normalise": "max"},
                                    {"aim_probability": 1.5}, {"extract": "last"}])
def test_bad_parameters(problem, params):
    with pytest.raises(InputError):
        run(problem, iterations=1, **params)
