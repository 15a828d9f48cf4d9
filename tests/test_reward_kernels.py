"""The compiled reward kernels (auvmission.featurespace.kernels) against their numpy references and
against plain recomputation: the same numbers, and the lazy aims pick what an eager pool picks."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from auvmission.featurespace import kernels as K
from auvmission.planners.toolkit import AimPool, LazyAims

needs_numba = pytest.mark.skipif(not K.AVAILABLE, reason="numba is not installed")


def _legs(rng, n_legs, d, per=(1, 25)):
    """Features in legs: a random walk per leg, as a leg's samples drift through feature space."""
    counts = rng.integers(per[0], per[1], n_legs)
    z = np.concatenate([rng.normal(size=(1, d)) + np.cumsum(0.2 * rng.normal(size=(c, d)), 0)
                        for c in counts])
    return z, counts


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_collect_is_the_minimum_over_every_pair(seed):
    rng = np.random.default_rng(seed)
    d = int(rng.integers(1, 9))
    cand = rng.normal(size=(300, d))
    cand_t = np.ascontiguousarray(cand.T)
    sq = np.full(300, np.inf)
    ref = sq.copy()
    seen = []
    for _ in range(4):
        new = rng.normal(size=(int(rng.integers(1, 60)), d))
        seen.append(new)
        K.collect(sq, cand_t, new)
        K.collect_numpy(ref, cand_t, new)
        np.testing.assert_array_equal(sq, ref)  # the same arithmetic, bit for bit
        np.testing.assert_allclose(sq, cdist(cand, np.vstack(seen)).min(axis=1) ** 2,
                                   rtol=1e-12)


@needs_numba
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_path_min_sq_compiled_equals_numpy(seed):
    rng = np.random.default_rng(seed)
    n, width, d = 80, 6, 4
    depth = np.zeros(n, dtype=np.int64)
    anc = np.zeros((n, 12), dtype=np.int64)
    for i in range(1, n):  # a random tree: each node's parent is an earlier node
        p = int(rng.integers(0, i)) if depth[:i].max() < 10 else 0
        depth[i] = depth[p] + 1
        anc[i] = anc[p]
        anc[i, depth[i]] = i
    legs = rng.normal(size=(n, width, d))
    q = rng.normal(size=(7, d))
    nodes = rng.integers(0, n, (7, 9))
    got = K.path_min_sq(q, nodes, anc, depth, legs)
    np.testing.assert_array_equal(got, K.path_min_sq_numpy(q, nodes, anc, depth, legs))
    # the path of a node is its ancestors' legs: check one against scipy
    node = int(nodes[3, 4])
    feats = legs[anc[node, :depth[node] + 1]].reshape(-1, d)
    assert got[3, 4] == pytest.approx(cdist(q[3:4], feats).min() ** 2, rel=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_lazy_aims_pick_what_an_up_to_date_pool_picks(seed):
    """Rounds of legs collected, then rows of sampled locations: the lazy picks (the compiled
    kernel, which skips groups by their bounding balls) equal the argmax over rewards brought
    up to date with every feature, and the rewards it brought up to date are exact."""
    rng = np.random.default_rng(seed)
    d = int(rng.integers(2, 7))
    xy = rng.uniform(0, 100, (500, 2))
    pool = AimPool(xy, rng.normal(size=(500, d)))
    lazy = LazyAims(pool)
    seen = []
    for _ in range(12):
        z, counts = _legs(rng, int(rng.integers(1, 8)), d)
        lazy.collect(z, counts)
        seen.append(z)
        rows = rng.integers(0, len(pool), (int(rng.integers(1, 20)), 30))
        picks = lazy.most_novel(rows)
        true = cdist(pool.z, np.vstack(seen)).min(axis=1) ** 2
        want = rows[np.arange(len(rows)), np.argmax(true[rows], axis=1)]
        np.testing.assert_array_equal(picks, want)
        fresh = lazy.applied == lazy.n_legs
        np.testing.assert_allclose(lazy.sq[fresh], true[fresh], rtol=1e-12)
        assert (lazy.sq >= true * (1 - 1e-12)).all()  # stale rewards are upper bounds


@needs_numba
def test_lazy_aims_numpy_reference_agrees():
    rng = np.random.default_rng(11)
    pool = AimPool(rng.uniform(0, 50, (200, 2)), rng.normal(size=(200, 3)))
    a, b = LazyAims(pool), LazyAims(pool)
    for _ in range(6):
        z, counts = _legs(rng, 4, 3)
        a.collect(z, counts)
        b.collect(z, counts)
        rows = rng.integers(0, 200, (10, 25))
        got = a.most_novel(rows)
        ref = K.most_novel_numpy(b.sq, b.applied, b.cand, b.z_t, b.starts, b.n_legs, rows)
        np.testing.assert_array_equal(got, ref)


def test_lazy_aims_groups_split_legs_and_keep_their_balls():
    rng = np.random.default_rng(3)
    pool = AimPool(rng.uniform(0, 10, (20, 2)), rng.normal(size=(20, 2)))
    lazy = LazyAims(pool, group=4)
    z, _ = _legs(rng, 1, 2, per=(10, 11))
    lazy.collect(z, [10])
    assert lazy.n_legs == 3 and list(lazy.starts[:4]) == [0, 4, 8, 10]
    for g in range(3):
        s = z[lazy.starts[g]:lazy.starts[g + 1]]
        np.testing.assert_allclose(lazy.cen_t[:, g], s.mean(axis=0))
        assert lazy.rad[g] == pytest.approx(np.sqrt(((s - s.mean(axis=0)) ** 2).sum(1)).max())


def test_the_fast_tracker_equals_recomputation():
    from auvmission.featurespace.reward import NearestTracker

    rng = np.random.default_rng(5)
    cand = rng.normal(size=(250, 5))
    fast, exact = NearestTracker(cand, exact=False), NearestTracker(cand)
    seen = []
    for k in (1, 7, 0, 40):
        new = rng.normal(size=(k, 5))
        seen.append(new)
        np.testing.assert_array_equal(fast.peek_sq(new), fast.peek_sq(new))
        fast.update(new)
        exact.update(new)
        if sum(map(len, seen)):
            np.testing.assert_allclose(fast.distances, exact.distances, rtol=1e-12)
