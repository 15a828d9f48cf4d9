"""The compiled farthest-first reward equals its numpy reference bit for bit and a brute force
to rounding, over groups with invalid samples and empty prefixes."""

from __future__ import annotations

import numpy as np
import pytest

from auvmission.motion import kernels


@pytest.mark.parametrize("seed", range(5))
def test_farthest_first_matches_numpy_and_brute_force(seed):
    rng = np.random.default_rng(seed)
    n, d = int(rng.integers(5, 80)), int(rng.integers(1, 7))
    z = rng.normal(size=(n, d))
    good = rng.random(n) > 0.2
    prefix = rng.normal(size=(int(rng.integers(0, 30)), d))
    cuts = np.sort(rng.choice(np.arange(1, n), size=3, replace=False))
    bounds = np.concatenate([[0], cuts, [n]])
    got = kernels.farthest_first(z, good, prefix, bounds)
    ref = kernels.farthest_first_numpy(z, good, prefix, bounds)
    assert np.array_equal(got, ref)
    for g in range(len(bounds) - 1):
        for i in range(bounds[g], bounds[g + 1]):
            if not good[i]:
                assert got[i] == 0.0
                continue
            earlier = [j for j in range(bounds[g], i) if good[j]]
            pool = np.vstack([prefix, z[earlier]]) if len(prefix) or earlier else np.zeros((0, d))
            if not len(pool):
                assert np.isinf(got[i])
            else:
                assert got[i] == pytest.approx(np.linalg.norm(pool - z[i], axis=1).min(),
                                               rel=1e-12)
