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
    assert list(t.N) == [4, 2, 1, 1]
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


# ---------------------------------------------------------------------- the compiled kernels
needs_numba = pytest.mark.skipif(not mcts.kernels.AVAILABLE, reason="numba is not installed")


def _random_tree(rng, n=60, eta=0.9):
    """A tree grown by random attachment, backed up with random values."""
    t = mcts.SearchTree(eta=eta, capacity=8)
    d = 3
    t.add(-1, (0.0, 0.0), math.nan, 0.0, 0.0, rng.normal(size=(1, d)))
    t.backprop(0, float(rng.uniform(0, 2)))
    for _ in range(n - 1):
        u = int(rng.integers(0, len(t)))
        v = t.add(u, rng.normal(size=2), float(rng.uniform(-3, 3)),
                  float(t.cost[u] + rng.uniform(1, 5)), float(rng.uniform(0, 3)),
                  rng.normal(size=(int(rng.integers(0, 6)), d)))
        t.backprop(v, float(rng.uniform(0, 5)))
    t.dead[rng.random(len(t)) < 0.2] = True
    t.dead[0] = False
    t.closed[rng.random(len(t)) < 0.5] = True
    return t


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tree_kernels_equal_their_references(seed):
    K = mcts.kernels
    rng = np.random.default_rng(seed)
    t = _random_tree(rng)
    for root_norm in (False, True):
        t.max_return = float(t.Q.max()) if root_norm else 0.0
        args = (t._first_kid, t._next_sib, t._dead, t._N, t._Q, t._depth, t._max_q,
                t.max_return, root_norm)
        for u in range(len(t)):
            for c_uct in (0.0, 0.7, 5.0):
                assert K._uct_compiled(u, c_uct, *args) == K.uct_child_numpy(u, c_uct, *args)
        for budget in (6.0, 12.0, 1e9):
            sel = []
            for f in (K._select_compiled, K.select_numpy):
                dead = t._dead.copy()
                sel.append((f(t._closed, dead, t._n_kids, t._first_kid, t._next_sib, t._cost,
                              t._depth, t._N, t._Q, t._max_q, t.max_return, root_norm, 1.4,
                              2, budget, 1e-9, 1.0), dead))
            assert sel[0][0] == sel[1][0]
            np.testing.assert_array_equal(sel[0][1], sel[1][1])
    # the backup: compiled and interpreted, bit for bit
    outs = []
    nodes = rng.permutation(len(t))[:20]
    for f in (K._backprop_compiled, K._backprop):
        N, Q, r, mq = t._N.copy(), t._Q.copy(), t._r.copy(), t._max_q.copy()
        for v in nodes:
            f(int(v), 1.5, t._parent, t._depth, t._first_kid, t._next_sib, N, Q, t._R, r,
              t.eta_pow, mq)
        outs.append((N, Q, r, mq))
    for a, b in zip(*outs):
        np.testing.assert_array_equal(a, b)


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_policy_and_reward_kernels_equal_their_references(seed):
    K = mcts.kernels
    rng = np.random.default_rng(seed)
    alt = np.radians(np.asarray(mcts.ALT_OFFSETS_DEG, dtype=float))
    # expansion candidates: with and without a heading, with siblings
    for _ in range(50):
        hp, h = rng.uniform(-math.pi, math.pi, 2)
        h = math.nan if rng.random() < 0.2 else h
        sib = rng.uniform(-math.pi, math.pi, int(rng.integers(0, 4)))
        args = (hp, h, float(rng.uniform(0.2, 3.2)), alt, sib, math.radians(20.0),
                float(rng.normal()), float(rng.normal()), float(rng.uniform(1, 100)))
        cand, ends = K.expansion_candidates(*args)
        ref_c, ref_e = K.expansion_candidates_numpy(*args)
        np.testing.assert_array_equal(cand, ref_c)
        np.testing.assert_array_equal(ends, ref_e)
    # the policy's arithmetic: Policy.candidates is the reference of the expansion candidates
    d2 = rng.uniform(0, 5, 300)
    d2[::17] = np.inf
    idx = rng.integers(0, 300, (4, 9, 10))
    xy = rng.normal(size=(300, 2))
    np.testing.assert_array_equal(K.rollout_targets(idx, d2, xy),
                                  K.rollout_targets_numpy(idx, d2, xy))
    # samples along polylines, their cells' features, rewards against a tree path
    wps = rng.uniform(0, 200, (5, 6, 2))
    n_wp = np.array([0, 3, 6, 1, 2], dtype=np.int64)
    ox, oy = rng.uniform(0, 200, 5), rng.uniform(0, 200, 5)
    pts, counts, bounds = K.polyline_samples(ox, oy, wps, n_wp, 7.3)
    ref = K.polyline_samples_numpy(ox, oy, wps, n_wp, 7.3)
    for a, b in zip((pts, counts, bounds), ref):
        np.testing.assert_array_equal(a, b)
    table = rng.normal(size=(30 * 40 + 1, 3))
    table[rng.random(len(table)) < 0.1] = np.nan
    table[-1] = np.nan
    geo = (-10.0, 5.0, 160.0, -4.0, 40.0, 30.0)  # c, a, f, e, rows, cols
    z = K.cell_features(pts, table, geo)
    np.testing.assert_array_equal(z, K.cell_features_numpy(pts, table, geo))
    assert np.isnan(z).any() and np.isfinite(z).any()
    t = _random_tree(rng)
    good = np.isfinite(z).all(axis=1)
    for node in (0, len(t) - 1, int(rng.integers(0, len(t)))):
        got = K.path_farthest(z, good, bounds, t.store, t._parent, t._f_lo, t._f_hi, node)
        want = K.path_farthest_numpy(z, good, bounds, t.store, t._parent, t._f_lo, t._f_hi,
                                     node)
        np.testing.assert_array_equal(got, want)
        # and against plain recomputation
        prefix = t.path_features(node)
        for s in np.flatnonzero(good)[:10]:
            g = np.searchsorted(bounds, s, side="right") - 1
            before = [j for j in range(bounds[g], s) if good[j]]
            pool = np.vstack([prefix, z[before]])
            assert got[s] == pytest.approx(np.linalg.norm(pool - z[s], axis=1).min())
        for tau in (0, 3):
            for a, b in zip(K.rollout_returns(got, counts, n_wp, t.eta_pow, tau),
                            K.rollout_returns_numpy(got, counts, n_wp, t.eta_pow, tau)):
                np.testing.assert_array_equal(a, b)
    # numpy's own summation (the rewards' sums and the simulation value's mean), bit for bit
    for n in list(range(0, 40)) + [127, 128, 129, 300, 1001]:
        a = rng.exponential(size=n) * 10.0 ** rng.uniform(-3, 3, n)
        assert K.np_sum(a) == a.sum()


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rollout_round_kernels_equal_their_references(seed):
    """One round of rollouts built and accepted, compiled and interpreted: the same legs, the
    same states, the same rejections."""
    K = mcts.kernels
    rng = np.random.default_rng(seed)
    n, k_max = 6, 12
    alt = np.radians(np.asarray(mcts.ALT_OFFSETS_DEG, dtype=float))
    # step, min step, budget, slack, turn limit, radius, tolerance, 1 - margin, formula
    pol = (10.0, 1.0, 100.0, 1e-7, 0.6, 5.0, 1.2, 0.95, float(seed % 2))
    st0 = np.column_stack([rng.uniform(0, 50, n), rng.uniform(0, 50, n),
                           rng.uniform(-3, 3, n), rng.uniform(0, 95, n)])
    st0[0, 2] = np.nan
    ist0 = np.zeros((n, 3), dtype=np.int64)
    ist0[:, 1] = rng.random(n) < 0.5
    ist0[:, 2] = rng.integers(0, 3, n)
    aim = rng.random((n, k_max)) < 0.5
    uu = rng.random((n, k_max))
    tgt = rng.uniform(0, 50, (n, k_max, 2))
    results = []
    for rnd, acc in ((K._round_compiled, K._accept_compiled),
                     (K._rollout_round, K._rollout_accept)):
        st, ist = st0.copy(), ist0.copy()
        short = np.full((n, 3), np.nan)
        L = 2 + n * (K.MAX_CANDIDATES + 8)
        bufs = [np.zeros((L, 2)), np.zeros((L, 2)), np.zeros(L), np.zeros(L), np.zeros(L)]
        plan = np.zeros((n, 3), dtype=np.int64)
        active = np.arange(n, dtype=np.int64)
        while True:
            m, need = rnd(active, n, st, ist, aim, uu, tgt, k_max, 8, pol, alt, short, 2,
                          *bufs, plan)
            if not need:
                break
            for i in np.flatnonzero(~np.isnan(short[:, 2])):
                short[i, :2] = short[i, 2], 0.5
        crng = np.random.default_rng(seed + 100)
        codes = np.where(crng.random(2 + m) < 0.3, crng.integers(1, 12, 2 + m), 0).astype(np.int8)
        wps = np.zeros((n, k_max, 2))
        rej = np.zeros(K.N_CODES, dtype=np.int64)
        still = np.empty(n, dtype=np.int64)
        n_still = acc(active, n, st, ist, wps, plan, codes, bufs[1], bufs[4], k_max, pol, rej,
                      still)
        results.append((m, [b[:2 + m] for b in bufs], plan, st, ist, wps, rej, still[:n_still]))
    a, b = results
    assert a[0] == b[0] and a[0] > 0
    for x, y in zip(a[1], b[1]):
        np.testing.assert_array_equal(x, y)
    for x, y in zip(a[2:], b[2:]):
        np.testing.assert_array_equal(x, y)


def test_plan_without_the_feature_table_is_the_same(problem, monkeypatch):
    """Where the problem's features are not a table lookup, the features are asked of the
    problem: the same plan."""
    from auvmission.planners.mcts import rollouts
    _, a = run(problem, seed=4, iterations=60)
    monkeypatch.setattr(rollouts, "feature_table", lambda problem: None)
    _, b = run(problem, seed=4, iterations=60)
    assert b.run_state.engine.table is None
    np.testing.assert_array_equal(a.path, b.path)
    assert a.rewards == b.rewards


@needs_numba
def test_plan_without_numba_is_the_same(problem, monkeypatch):
    """The references of the compiled kernels give the same plan."""
    _, a = run(problem, seed=5, iterations=40)
    monkeypatch.setattr(mcts.kernels, "AVAILABLE", False)
    _, b = run(problem, seed=5, iterations=40)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.rewards == b.rewards
    assert len(a.run_state.tree) == len(b.run_state.tree)


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_kernel_draws_are_numpys(seed):
    """The kernels' draws (numpy's PCG64, its ``random()`` and ``integers(0, n)``) are numpy's
    own, bit for bit, and the generator goes on from where they stopped."""
    K = mcts.kernels
    ours, ref = np.random.default_rng(seed), np.random.default_rng(seed)
    ours.integers(0, 10, 3)  # a kept 32-bit half to start from
    ref.integers(0, 10, 3)
    bits = K.bits_of(ours)
    for n_double, n_below, below in ((1, 100, 2000), (108, 1080, 2000), (0, 7, 1), (3, 5, 7),
                                     (2, 9, 2 ** 31 + 5), (1, 3, 2 ** 32)):
        d, k = K.draws(bits, n_double, n_below, below)
        np.testing.assert_array_equal(d, ref.random(n_double))
        np.testing.assert_array_equal(k, ref.integers(0, below, n_below))
    K.store_bits(ours, bits)
    assert ours.random() == ref.random()
    np.testing.assert_array_equal(ours.integers(0, 100, 9), ref.integers(0, 100, 9))
    assert K.bits_of(np.random.Generator(np.random.MT19937(seed))) is None


def test_plan_with_numpys_draws_and_asked_turn_limits_is_the_same(problem, monkeypatch):
    """The draws made by numpy instead of the kernels, and the turn limit of every shorter step
    asked of the policy instead of computed in the kernel: the same plan."""
    from auvmission.planners.mcts import rollouts
    _, a = run(problem, seed=6, iterations=80)
    assert a.run_state.engine.pol_t[8] == 1.0  # the formula is the constraints' here
    monkeypatch.setattr(mcts.kernels, "bits_of", lambda rng: None)
    args = rollouts.Policy.kernel_args
    monkeypatch.setattr(rollouts.Policy, "kernel_args", lambda self: args(self)[:8] + (0.0,))
    _, b = run(problem, seed=6, iterations=80)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.rewards == b.rewards
