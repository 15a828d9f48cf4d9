"""Path metrics of the paper's "Evaluation of a path" section, plus habitat coverage.

All feature arguments are WHITENED features (``FeatureSpace.transform``), so Euclidean distances
between them are the paper's Mahalanobis distances D_m.

* ``M_PD = 1/N^2 sum_i sum_j D_m(z_i, z_j)`` over all pairs of path features, i = j included
  (diversity of the path; higher is better).
* ``M_SD = sum_{z in Z_space} R_m(z; Z_path)`` over the pool (lower is better; biased towards large
  areas, reported but not used by the paper to rank surveys).
* ``M_K = sum_{z_k in Z_K} R_m(z_k; Z_path)`` over the k-means centres (lower is better).
* ``M_C = clusters visited / total clusters`` (mixture clusters of the feature space).
* ``M_H = habitat classes visited / habitat classes present`` (with a habitat label raster).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import FeatureError, InputError
from ..motion.legs import path_length as _path_length
from ..motion.legs import sample_legs
from .reward import as_features, farthest_first

#: Pairwise-distance block for M_PD (rows x N distances held at once).
PD_BLOCK = 1 << 22


def path_points(waypoints, spacing: float) -> np.ndarray:
    """Points every ``spacing`` metres along every leg, ends included, no duplicate at joints.

    A leg of length L gets ``ceil(L / spacing)`` equal steps (:func:`auvmission.motion.legs.sample_legs`);
    zero-length legs add nothing. Returns (m, 2).
    """
    wp = np.asarray(waypoints, dtype=np.float64)
    if wp.ndim != 2 or wp.shape[1] != 2:
        raise InputError(f"waypoints must be an (n, 2) array of x, y, not shape {wp.shape}")
    if not np.isfinite(wp).all():
        raise InputError("waypoints contain NaN or infinite coordinates")
    spacing = float(spacing)
    if not (spacing > 0 and math.isfinite(spacing)):
        raise InputError(f"sampling spacing must be a positive number of metres, not {spacing}")
    if wp.shape[0] == 0:
        return np.empty((0, 2))
    d = np.diff(wp, axis=0)
    keep = np.hypot(d[:, 0], d[:, 1]) > 0
    if not keep.any():
        return wp[:1].copy()
    # Each leg contributes its points after the start; the first point is wp[0].
    pts, counts = sample_legs(wp[:-1][keep], wp[1:][keep], spacing)
    pts[np.cumsum(counts) - 1] = wp[1:][keep]  # land exactly on every waypoint
    return np.vstack([wp[:1], pts])


def m_pd(z_w) -> float:
    """Mean pairwise Mahalanobis distance of the path features (1/N^2 double sum, i = j included).

    Blocked, so memory stays bounded for long paths; 0.0 for an empty path.
    """
    from scipy.spatial.distance import cdist

    z = as_features(z_w, "path features")
    n = z.shape[0]
    if n == 0:
        return 0.0
    rows = max(1, PD_BLOCK // n)
    total = 0.0
    for s in range(0, n, rows):
        total += float(cdist(z[s:s + rows], z).sum())
    return total / (n * n)


def m_sd(z_w, pool_w) -> float:
    """Sum over the pool ``Z_space`` of each pool feature's min distance to the path features."""
    return float(farthest_first(as_features(pool_w, "pool"), as_features(z_w, "path features")).sum())


def m_k(z_w, centres_w) -> float:
    """Sum over the k-means centres ``Z_K`` of each centre's min distance to the path features."""
    return float(farthest_first(as_features(centres_w, "centres"),
                                as_features(z_w, "path features")).sum())


def _fraction_visited(labels, n_total, what):
    n_total = int(n_total)
    if n_total < 1:
        raise InputError(f"the number of {what} must be at least 1, not {n_total}")
    lab = np.asarray(labels).ravel()
    lab = lab[(lab >= 0) & (lab < n_total)]
    return float(np.unique(lab).size) / n_total


def m_c(labels, n_clusters: int) -> float:
    """Fraction of the feature-space clusters among the path features' labels (negatives ignored)."""
    return _fraction_visited(labels, n_clusters, "clusters")


def m_h(habitat_labels, n_classes: int) -> float:
    """Fraction of habitat classes among the labels visited by the path (negatives = unlabelled)."""
    return _fraction_visited(habitat_labels, n_classes, "habitat classes")


def path_length(waypoints) -> float:
    return _path_length(waypoints)


def evaluate_path(waypoints, features, space, habitat=None, spacing=None, collected=None,
                  centre_weights=None) -> dict:
    """All metrics of a path over a FeatureRaster, with a fitted FeatureSpace.

    The path is sampled along every leg every ``spacing`` metres (default: the feature raster's
    cell size); samples whose cell has no features (NaN) are skipped. ``habitat`` is an int label
    raster on the same grid (class ids >= 0, negative = unlabelled): M_H counts the classes
    present in it that any in-grid path sample falls on; ``m_h`` is None without it.

    ``collected``: (m, d) raw features collected before (earlier dives): M_PD, M_SD, M_K and M_C
    are then those of the union of both sets of features. ``centre_weights`` (K,): the
    ``objective`` is the weighted sum of the centre terms of M_K (M_K itself without them).

    Returns ``dict(m_pd, m_sd, m_k, m_c, m_h, length_m, n_samples)`` (and ``objective`` with
    ``collected`` or ``centre_weights``); ``n_samples`` counts the path's own samples with
    features.
    """
    if spacing is None:
        spacing = abs(float(features.transform.a))
    pts = path_points(waypoints, spacing)
    z = features.sample(pts[:, 0], pts[:, 1])
    ok = np.isfinite(z).all(axis=1)
    if not ok.any():
        raise FeatureError(
            "no sample along the path falls on a cell with features; check that the waypoints "
            "are in the feature raster's CRS and inside its valid area"
        )
    z = z[ok]
    if collected is not None and len(collected):
        z = np.vstack([np.asarray(collected, dtype=float).reshape(-1, z.shape[1]), z])
    z_w = space.transform(z)
    cd = farthest_first(as_features(space.centres_w_, "centres"), z_w)
    out = {
        "m_pd": m_pd(z_w),
        "m_sd": m_sd(z_w, space.pool_w_),
        "m_k": float(cd.sum()),
        "m_c": m_c(space.labels(z), space.n_clusters_),
        "m_h": None,
        "length_m": path_length(waypoints),
        "n_samples": int(ok.sum()),
    }
    if collected is not None or centre_weights is not None:
        out["objective"] = float(cd.sum() if centre_weights is None
                                 else cd @ np.asarray(centre_weights, dtype=float))
    if habitat is not None:
        hab = np.asarray(habitat)
        if hab.shape != tuple(features.shape):
            raise FeatureError(
                f"habitat raster is {hab.shape[0]} x {hab.shape[1]} cells but the features are "
                f"{features.shape[0]} x {features.shape[1]}; they must share one grid"
            )
        if not np.issubdtype(hab.dtype, np.integer):
            raise FeatureError("habitat raster must hold integer class ids (negative = unlabelled)")
        classes = np.unique(hab[hab >= 0])
        if classes.size == 0:
            raise FeatureError("habitat raster has no labelled cell (all class ids are negative)")
        r, c = features.cell_index(pts[:, 0], pts[:, 1])
        inside = r >= 0
        seen = np.unique(hab[r[inside], c[inside]])
        seen = seen[seen >= 0]
        out["m_h"] = float(np.isin(classes, seen).sum()) / classes.size
    return out
