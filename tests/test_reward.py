"""Farthest-first reward: brute force and k-d tree agree; the tracker equals recomputation."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist, mahalanobis

from auvmission.core.errors import FeatureError
from auvmission.featurespace.reward import (NearestTracker, farthest_first, nearest_brute, nearest_kdtree,
                               use_kdtree)
from auvmission.featurespace.space import FeatureSpace


@pytest.mark.parametrize("seed,n,m,d", [(0, 50, 7, 2), (1, 300, 120, 5), (2, 1000, 2500, 5),
                                        (3, 200, 40, 17), (4, 1, 1, 3)])
def test_brute_kdtree_and_direct_agree(seed, n, m, d):
    rng = np.random.default_rng(seed)
    c, z = rng.normal(size=(n, d)), rng.normal(size=(m, d))
    direct = cdist(c, z).min(axis=1)
    for method in ("brute", "kdtree", "auto"):
        np.testing.assert_allclose(farthest_first(c, z, method=method), direct, rtol=1e-12,
                                   atol=1e-12)


def test_brute_exact_for_near_duplicates_and_small_blocks(monkeypatch):
    import auvmission.featurespace.reward as mod

    rng = np.random.default_rng(5)
    z = rng.normal(size=(500, 5)) * 1e3
    c = z[:100] + 1e-9  # the |a|^2 expansion alone would lose these distances entirely
    monkeypatch.setattr(mod, "BRUTE_BLOCK", 1000)
    np.testing.assert_allclose(nearest_brute(c, z), nearest_kdtree(c, z), rtol=1e-6)
    np.testing.assert_allclose(nearest_brute(c, z), np.full(100, np.sqrt(5) * 1e-9), rtol=1e-4)


def test_matches_mahalanobis_through_the_space():
    rng = np.random.default_rng(3)
    x = rng.normal(size=(800, 4)) @ rng.normal(size=(4, 4))
    space = FeatureSpace(n_pool=200).fit(x)
    vi = np.linalg.inv(np.cov(x, rowvar=False))
    cand, coll = x[:30], x[500:540]
    direct = np.array([min(mahalanobis(a, b, vi) for b in coll) for a in cand])
    got = farthest_first(space.transform(cand), space.transform(coll))
    np.testing.assert_allclose(got, direct, rtol=1e-9)


def test_empty_sets():
    c = np.zeros((4, 3))
    assert np.isinf(farthest_first(c, np.empty((0, 3)))).all()
    assert farthest_first(c, np.empty((0, 3))).shape == (4,)
    assert farthest_first(np.empty((0, 3)), c).shape == (0,)
    assert np.isinf(nearest_kdtree(c, np.empty((0, 3)))).all()


def test_dimension_mismatch_and_bad_method():
    with pytest.raises(FeatureError, match="3 feature"):
        farthest_first(np.zeros((2, 3)), np.zeros((2, 4)))
    with pytest.raises(FeatureError, match="method"):
        farthest_first(np.zeros((2, 3)), np.zeros((2, 3)), method="ball")


def test_rule_prefers_brute_for_small_sets_and_high_dimensions():
    assert not use_kdtree(10_000, 10, 5)
    assert use_kdtree(10_000, 5_000, 5)
    assert not use_kdtree(10_000, 10_000, 17)
    assert not use_kdtree(10, 10, 2)


def test_tracker_equals_recomputation():
    rng = np.random.default_rng(8)
    cand = rng.normal(size=(400, 5))
    tracker = NearestTracker(cand)
    assert np.isinf(tracker.distances).all()
    seen = []
    for k in (1, 5, 0, 30, 3, 1200):
        new = rng.normal(size=(k, 5))
        peek = tracker.peek(new)
        before = tracker.distances.copy()
        got = tracker.update(new)
        seen.append(new)
        np.testing.assert_array_equal(peek, got)
        assert (got <= before).all()
        allz = np.vstack(seen)
        if len(allz):
            np.testing.assert_allclose(got, cdist(cand, allz).min(axis=1), rtol=1e-12)
    assert tracker.n_collected == sum(len(s) for s in seen)
    assert tracker.total() == pytest.approx(float(got.sum()))


def test_tracker_copy_is_independent():
    rng = np.random.default_rng(9)
    t = NearestTracker(rng.normal(size=(50, 3)))
    t.update(rng.normal(size=(4, 3)))
    u = t.copy()
    u.update(rng.normal(size=(40, 3)))
    assert t.n_collected == 4 and u.n_collected == 44
    assert (u.distances <= t.distances).all() and not np.array_equal(u.distances, t.distances)
    assert len(t) == 50
