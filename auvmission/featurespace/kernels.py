"""Compiled nearest-feature kernels of the planners' rewards (numba), with numpy references that
give the same numbers.

* :func:`collect` lowers the squared farthest-first reward of a fixed candidate set (the
  planners' aim pool) by new collected features, the candidates in the vector lanes.
* :func:`most_novel` picks, of rows of sampled candidates, the one with the highest reward,
  evaluated lazily: a candidate's reward is brought up to date with the features collected since
  it was last evaluated only when it is the highest of its row (rewards only fall, so a stale
  one is an upper bound), and a leg whose samples' bounding ball lies too far from it to bring
  it closer is skipped with one distance (the triangle inequality). InfoRRT's aims: most of the
  pool is never compared with most legs.
* :func:`path_min_sq` is, for each query feature and each of its tree nodes, the squared
  distance to the nearest feature sampled on the node's path (the root to the node: every
  ancestor's leg). Paths share ancestors, so a query's distance to each leg is computed once.

All compute squared distances as a sum over the features of squared differences, term by term
in order, in double precision; the numpy references use the same arithmetic, so answers are the
same with and without numba (:data:`AVAILABLE`).
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is optional: the numpy references give the same answers, more slowly
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Whether the compiled kernels run here.
AVAILABLE = numba is not None

def _sum_sq(diff):
    """Sum of squares over the last axis, term by term in order (as the compiled loops)."""
    acc = diff[..., 0] * diff[..., 0]
    for k in range(1, diff.shape[-1]):
        acc = acc + diff[..., k] * diff[..., k]
    return acc


# ---------------------------------------------------------------------- collect
def _collect(sq, cand_t, new):
    d, n = cand_t.shape
    acc = np.empty(n)
    for s in range(new.shape[0]):
        z = new[s, 0]
        for i in range(n):  # over the candidates: one vector lane each
            t = z - cand_t[0, i]
            acc[i] = t * t
        for k in range(1, d):
            z = new[s, k]
            for i in range(n):
                t = z - cand_t[k, i]
                acc[i] = acc[i] + t * t
        for i in range(n):
            if acc[i] < sq[i]:
                sq[i] = acc[i]


def collect_numpy(sq, cand_t, new, block: int = 64) -> None:
    """:func:`collect` in numpy (the reference)."""
    cand = cand_t.T
    for s in range(0, len(new), block):
        chunk = new[s:s + block]
        np.minimum(sq, _sum_sq(chunk[:, None, :] - cand[None, :, :]).min(axis=0), out=sq)


def collect(sq, cand_t, new) -> None:
    """``sq[i] = min(sq[i], min_s |new[s] - cand[i]|^2)`` in place: ``sq`` (n,) the candidates'
    squared distances to what was collected, ``cand_t`` (d, n) the candidates (transposed, so
    that the compiled loop runs over them in vector lanes), ``new`` (m, d) the new features."""
    new = np.ascontiguousarray(new, dtype=np.float64)
    if not len(new):
        return
    if not AVAILABLE:
        collect_numpy(sq, cand_t, new)
        return
    _collect_compiled(sq, cand_t, new)


# ---------------------------------------------------------------------- lazy aims
#: A group of collected features is skipped for a candidate only when the bound from its ball
#: exceeds the candidate's squared distance by this relative margin (far beyond the bound's
#: own rounding), so skipping never changes the answer.
PRUNE_MARGIN = 1e-9


#: Groups whose ball is tested together (the tests run in vector lanes; the candidate's own
#: distance, which the bound is against, is brought down between blocks).
_BLOCK = 128


def _pending(sq, applied, cand, z_t, starts, cen_t, rad, n_g, i, acc):
    """Bring candidate ``i``'s squared distance up to date with the feature groups
    ``applied[i]:n_g`` (group ``g`` is ``z_t[:, starts[g]:starts[g + 1]]``, transposed: the
    features in the vector lanes), skipping the groups whose bounding ball (centre ``cen_t[:,
    g]``, radius ``rad[g]``) lies too far to bring it closer: a group whose centre is farther
    than the candidate's distance plus the ball's radius holds no nearer feature (the triangle
    inequality), tested block by block in vector lanes."""
    d = cand.shape[1]
    best = sq[i]
    for lo in range(applied[i], n_g, _BLOCK):
        m = min(_BLOCK, n_g - lo)
        c = cand[i, 0]
        for g in range(m):  # the squared distance to each group's centre
            t = cen_t[0, lo + g] - c
            acc[g] = t * t
        for k in range(1, d):
            c = cand[i, k]
            for g in range(m):
                t = cen_t[k, lo + g] - c
                acc[g] = acc[g] + t * t
        reach = math.sqrt(best)
        for g in range(m):
            far = reach + rad[lo + g]
            if acc[g] > far * far * (1.0 + PRUNE_MARGIN):
                continue
            for s in range(starts[lo + g], starts[lo + g + 1]):
                t = z_t[0, s] - cand[i, 0]
                v = t * t
                for k in range(1, d):
                    t = z_t[k, s] - cand[i, k]
                    v = v + t * t
                if v < best:
                    best = v
    sq[i] = best
    applied[i] = n_g


def _most_novel(sq, applied, cand, z_t, starts, cen_t, rad, n_g, rows, out):
    acc = np.empty(_BLOCK)
    for r in range(rows.shape[0]):
        while True:
            j = rows[r, 0]
            for c in range(1, rows.shape[1]):
                if sq[rows[r, c]] > sq[j]:
                    j = rows[r, c]
            if applied[j] == n_g:  # up to date, and no other can be higher
                break
            _pending(sq, applied, cand, z_t, starts, cen_t, rad, n_g, j, acc)
        out[r] = j
    return out


def most_novel_numpy(sq, applied, cand, z_t, starts, n_g, rows) -> np.ndarray:
    """:func:`most_novel` in numpy: every candidate of the rows brought up to date first,
    without skipping (the reference)."""
    u = np.unique(rows)
    for i in u[applied[u] < n_g]:
        pend = z_t[:, starts[applied[i]]:starts[n_g]].T
        if len(pend):
            sq[i] = min(sq[i], float(_sum_sq(pend - cand[i][None, :]).min()))
        applied[i] = n_g
    return rows[np.arange(len(rows)), np.argmax(sq[rows], axis=1)]


def most_novel(sq, applied, cand, z_t, starts, cen_t, rad, n_g, rows) -> np.ndarray:
    """For each row of candidate indices ``rows`` (r, a): the candidate with the highest
    squared distance to the collected features, which come in ``n_g`` groups (one leg's samples
    each: group ``g`` is ``z_t[:, starts[g]:starts[g + 1]]``, transposed; ``cen_t`` (d, >= n_g)
    and ``rad`` its bounding balls), evaluated lazily: ``sq`` holds each candidate's squared
    distance to the first ``applied[i]`` groups only (an upper bound, as distances only fall),
    and only the row's highest is brought up to date, until the highest is up to date; a group
    whose ball cannot bring a candidate closer is skipped for it. Both arrays are updated in
    place. The same picks as bringing every candidate up to date with every feature (ties
    between equal distances aside)."""
    rows = np.ascontiguousarray(rows, dtype=np.int64)
    if not AVAILABLE:
        return most_novel_numpy(sq, applied, cand, z_t, starts, n_g, rows)
    return _novel_compiled(sq, applied, cand, z_t, starts, cen_t, rad, int(n_g), rows,
                           np.empty(len(rows), dtype=np.int64))


# ---------------------------------------------------------------------- paths
def _path_min_sq(queries, nodes, anc, depth, legs, out):
    q_n, k_n = nodes.shape
    n_nodes = legs.shape[0]
    width, d = legs.shape[1], legs.shape[2]
    memo = np.empty(n_nodes)
    stamp = np.full(n_nodes, -1, dtype=np.int64)
    for q in range(q_n):
        for j in range(k_n):
            node = nodes[q, j]
            best = np.inf
            for a_i in range(depth[node] + 1):
                a = anc[node, a_i]
                if stamp[a] != q:
                    leg_best = np.inf
                    for s in range(width):
                        t = legs[a, s, 0] - queries[q, 0]
                        acc = t * t
                        for k in range(1, d):
                            t = legs[a, s, k] - queries[q, k]
                            acc = acc + t * t
                        if acc < leg_best:
                            leg_best = acc
                    memo[a] = leg_best
                    stamp[a] = q
                if memo[a] < best:
                    best = memo[a]
            out[q, j] = best
    return out


def path_min_sq_numpy(queries, nodes, anc, depth, legs) -> np.ndarray:
    """:func:`path_min_sq` in numpy (the reference)."""
    out = np.empty(nodes.shape)
    for q in range(nodes.shape[0]):
        for j in range(nodes.shape[1]):
            node = int(nodes[q, j])
            feats = legs[anc[node, : int(depth[node]) + 1]].reshape(-1, legs.shape[2])
            out[q, j] = _sum_sq(feats - queries[q][None, :]).min()
    return out


def path_min_sq(queries, nodes, anc, depth, legs) -> np.ndarray:
    """(Q, k): for query ``queries[q]`` (Q, d) and node ``nodes[q, j]`` (Q, k), the squared
    distance to the nearest feature on the node's path, i.e. on the legs ``legs[a]`` (N, L, d)
    of its ancestors ``a = anc[node, :depth[node] + 1]`` (the root first, the node last)."""
    queries = np.ascontiguousarray(queries, dtype=np.float64)
    nodes = np.ascontiguousarray(nodes, dtype=np.int64)
    if not AVAILABLE:
        return path_min_sq_numpy(queries, nodes, anc, depth, legs)
    return _paths_compiled(queries, nodes, np.ascontiguousarray(anc, dtype=np.int64),
                           np.ascontiguousarray(depth, dtype=np.int64),
                           np.ascontiguousarray(legs, dtype=np.float64),
                           np.empty(nodes.shape))


if AVAILABLE:
    # One explicit signature each: compiled (or loaded from the cache) at import.
    _f8_1d, _f8_2d, _f8_3d = numba.float64[::1], numba.float64[:, ::1], numba.float64[:, :, ::1]
    _i8_1d, _i8_2d = numba.int64[::1], numba.int64[:, ::1]
    _collect_compiled = numba.njit(
        numba.void(_f8_1d, _f8_2d, _f8_2d), cache=True, nogil=True)(_collect)
    _pending = numba.njit(cache=True, nogil=True, inline="always")(_pending)
    _novel_compiled = numba.njit(
        _i8_1d(_f8_1d, _i8_1d, _f8_2d, _f8_2d, _i8_1d, _f8_2d, _f8_1d, numba.int64, _i8_2d,
               _i8_1d),
        cache=True, nogil=True)(_most_novel)
    _paths_compiled = numba.njit(
        _f8_2d(_f8_2d, _i8_2d, _i8_2d, _i8_1d, _f8_3d, _f8_2d),
        cache=True, nogil=True)(_path_min_sq)
else:  # pragma: no cover
    _collect_compiled = _novel_compiled = _paths_compiled = None
