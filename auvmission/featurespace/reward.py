"""Farthest-first reward: the minimum Mahalanobis distance of a feature to the collected set.

The paper's reward (its "Information Reward") is

    R_m(z_a; Z) = min_{z_i in Z} D_m(z_a, z_i).

Distances here are Euclidean between WHITENED features (see :class:`auvmission.featurespace.space.FeatureSpace`),
which equals the Mahalanobis distance between the raw features.
"""

from __future__ import annotations

import numpy as np

from ..core.errors import FeatureError
from . import kernels

#: Largest (n_candidates x chunk) block of squared distances held at once (float64 entries).
BRUTE_BLOCK = 1 << 18

# When to use a k-d tree instead of brute force. Measured with benchmarks/bench_reward.py on the
# development machine (2 shared cores, one thread, tree build included, standard normal data;
# results in benchmarks/results/reward.json, median of up to 5 runs; the machine was shared, so
# single cells are noisy by up to 2x; the pattern below held across three full runs, ranges are
# over the runs):
#  - d = 2: the tree wins from ~300 collected points (10 000 candidates: m = 300 brute 9-14 ms vs
#    tree 3-7 ms; m = 10 000 brute 97-210 ms vs tree 7-16 ms); below ~100 brute wins (m = 10:
#    0.7 ms vs 1.6 ms);
#  - d = 5 (geometric features): the tree wins from ~1 000 collected points (10 000 candidates:
#    m = 1 000 brute 19-35 ms vs tree 12-27 ms; m = 10 000 brute 142-209 ms vs tree 28-44 ms);
#    at m = 300 it is a tie (6-18 ms each), below brute mostly wins (m = 10: 0.8 ms vs 1.8-4 ms);
#  - d = 8: roughly a tie up to m = 3 000 (10 000 candidates, m = 3 000: 56-106 ms vs 66-136 ms),
#    the tree ahead only at m = 10 000 (148-286 ms vs 118-231 ms);
#  - d >= 12 (and d = 17, encoded features): brute force always wins, by 2x to 15x at m >= 1 000
#    (d = 17, 10 000 x 10 000: brute 163-339 ms vs tree 1.6-3.2 s).
# Rows: (largest dimension, min collected with >= KDTREE_MIN_CANDIDATES candidates, min collected
# with fewer candidates). Larger dimensions always use brute force.
KDTREE_RULE = ((3, 300, 1_000), (6, 1_000, 3_000), (9, 10_000, 10_000))
KDTREE_MIN_CANDIDATES = 500


def use_kdtree(n_candidates: int, n_collected: int, dim: int) -> bool:
    """The measured rule: True when a k-d tree beats brute force for this problem size."""
    for max_dim, min_collected, min_collected_few in KDTREE_RULE:
        if dim <= max_dim:
            need = min_collected if n_candidates >= KDTREE_MIN_CANDIDATES else min_collected_few
            return n_collected >= need
    return False


def as_features(a, name):
    """``a`` as an (n, d) float64 array of whitened features (one row for a 1-d vector)."""
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 1:
        a = a[None, :] if a.size else a.reshape(0, 0)
    if a.ndim != 2:
        raise FeatureError(f"{name} must be an (n, d) array of whitened features, not shape {a.shape}")
    return a


def _check_pair(candidates_w, collected_w):
    c = as_features(candidates_w, "candidates")
    z = as_features(collected_w, "collected")
    if c.shape[0] and z.shape[0] and c.shape[1] != z.shape[1]:
        raise FeatureError(
            f"candidates have {c.shape[1]} feature(s) but the collected set has {z.shape[1]}"
        )
    return c, z


def nearest_brute(candidates_w, collected_w) -> np.ndarray:
    """Min Euclidean distance by blocked brute force (|a|^2 + |b|^2 - 2ab, then an exact refine)."""
    c, z = _check_pair(candidates_w, collected_w)
    n, m = c.shape[0], z.shape[0]
    if m == 0:
        return np.full(n, np.inf)
    out = np.empty(n)
    z2 = np.einsum("ij,ij->i", z, z)
    rows = max(1, BRUTE_BLOCK // max(m, 1))
    for s in range(0, n, rows):
        a = c[s:s + rows]
        d2 = z2[None, :] - 2.0 * (a @ z.T)
        j = np.argmin(d2, axis=1)
        # The expansion loses precision for near-identical points; recompute the winner exactly.
        out[s:s + rows] = np.linalg.norm(a - z[j], axis=1)
    return out


def nearest_kdtree(candidates_w, collected_w) -> np.ndarray:
    """Min Euclidean distance with scipy's cKDTree over the collected set."""
    from scipy.spatial import cKDTree

    c, z = _check_pair(candidates_w, collected_w)
    if z.shape[0] == 0:
        return np.full(c.shape[0], np.inf)
    if c.shape[0] == 0:
        return np.empty(0)
    dist, _ = cKDTree(z).query(c, k=1)
    return np.asarray(dist, dtype=np.float64)


def farthest_first(candidates_w, collected_w, method: str = "auto") -> np.ndarray:
    """R_m of every candidate: its min distance (whitened = Mahalanobis) to the collected set.

    ``candidates_w`` (n, d) and ``collected_w`` (m, d) are whitened features. Returns (n,) float64,
    all ``inf`` when the collected set is empty. ``method``: "auto" (the measured rule
    :func:`use_kdtree`), "brute" or "kdtree"; all give the same distances.
    """
    c, z = _check_pair(candidates_w, collected_w)
    if method == "auto":
        method = "kdtree" if use_kdtree(c.shape[0], z.shape[0], c.shape[1]) else "brute"
    if method == "brute":
        return nearest_brute(c, z)
    if method == "kdtree":
        return nearest_kdtree(c, z)
    raise FeatureError(f"farthest_first method must be auto, brute or kdtree, not {method!r}")


class NearestTracker:
    """Current min distance of a fixed candidate set to a growing collected set.

    ``update(new)`` costs O(n_candidates * n_new). The planners keep one over their pool of aim
    locations (each new leg's features lower every location's reward) and over the k-means
    centres.

    ``exact=True`` (the default) gives the distances of :func:`farthest_first`. ``exact=False``
    is the planners' fast mode: squared distances in double precision from the compiled
    :func:`auvmission.featurespace.kernels.collect` (the candidates in its vector lanes).
    :attr:`sq` holds the squared distances, :attr:`distances` their square roots.
    """

    def __init__(self, candidates_w, exact: bool = True):
        self.candidates_w = as_features(candidates_w, "candidates")
        self.exact = bool(exact)
        n = self.candidates_w.shape[0]
        self.sq = np.full(n, np.inf)
        self.n_collected = 0
        if not self.exact:
            self._cand_t = np.ascontiguousarray(self.candidates_w.T, dtype=np.float64)

    def __len__(self):
        return self.candidates_w.shape[0]

    @property
    def distances(self) -> np.ndarray:
        return np.sqrt(np.maximum(self.sq, 0.0))

    def peek_sq(self, new_collected_w) -> np.ndarray:
        """The squared distances an :meth:`update` with these features would give."""
        new = as_features(new_collected_w, "collected")
        out = self.sq.copy()
        if new.shape[0]:
            self._lower(out, new)
        return out

    def peek(self, new_collected_w) -> np.ndarray:
        """The distances an :meth:`update` with these features would give (nothing changes)."""
        return np.sqrt(np.maximum(self.peek_sq(new_collected_w), 0.0))

    def add(self, new_collected_w) -> None:
        """Add features to the collected set (the planners' call: nothing is returned)."""
        new = as_features(new_collected_w, "collected")
        if new.shape[0]:
            self._lower(self.sq, new)
            self.n_collected += new.shape[0]

    def _lower(self, sq, new) -> None:
        if self.exact:
            np.minimum(sq, farthest_first(self.candidates_w, new) ** 2, out=sq)
        else:
            kernels.collect(sq, self._cand_t, new)

    def update(self, new_collected_w) -> np.ndarray:
        """Add features to the collected set; returns the updated distances."""
        self.add(new_collected_w)
        return self.distances

    def set_sq(self, sq) -> None:
        """Replace the squared distances (e.g. by a :meth:`peek_sq` that was kept)."""
        self.sq = np.asarray(sq, dtype=float)

    def total(self) -> float:
        """Sum of the current distances (M_K for the centres, M_SD for the pool)."""
        return float(self.distances.sum())

    def copy(self) -> "NearestTracker":
        """An independent tracker with the same state (candidates are shared, read-only)."""
        other = NearestTracker.__new__(NearestTracker)
        other.__dict__.update(self.__dict__)
        other.sq = self.sq.copy()
        return other
