"""Legs: headings, angle arithmetic, and the one way points are sampled along straight legs.

Everything that walks along legs (the constraints, the metrics, the planners, the templates)
samples them here, so a change of sampling rule is made once.

Headings are **compass bearings in radians: 0 = north, pi/2 = east, clockwise**
(``atan2(dx, dy)``), wrapped to [-pi, pi).

Sampling rule: a leg of length ``L`` sampled every ``spacing`` gets ``n = ceil(L / spacing)``
equal steps (at least one), so samples are never further apart than ``spacing``; its points are
at ``p0 + (k / n) (p1 - p0)`` for ``k = 1 .. n`` (``k = 0`` too with ``include_start``).

Pieces rule: a leg flown in pieces of at most ``piece_m`` is split into ``ceil(L / piece_m)``
equal pieces, forgiving a relative :data:`PIECE_SLACK` so that rounding never adds a piece of
almost no length.
"""

from __future__ import annotations

import math

import numpy as np

TWO_PI = 2.0 * math.pi
#: Relative slack when counting the pieces of a leg (see the module notes).
PIECE_SLACK = 1e-9


# ---------------------------------------------------------------------- angles
def wrap(a):
    """Angles (radians) wrapped to [-pi, pi); a float for a float, else an array."""
    if isinstance(a, float):
        return (a + math.pi) % TWO_PI - math.pi
    return (np.asarray(a, dtype=float) + math.pi) % TWO_PI - math.pi


def heading_of(p0, p1):
    """Compass bearing (radians, 0 = north, clockwise, in (-pi, pi]) from p0 to p1; vectorised."""
    d = np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    return np.arctan2(d[..., 0], d[..., 1])


def angle_diff(a, b):
    """Absolute smallest difference between two headings (radians), in [0, pi]."""
    d = np.mod(np.asarray(a, dtype=float) - np.asarray(b, dtype=float) + math.pi, TWO_PI)
    return np.abs(d - math.pi)


def clamp_turn(bearing: float, heading: float, max_turn: float) -> float:
    """``bearing`` brought within ``max_turn`` of ``heading`` (the sharpest allowed turn towards
    it); ``bearing`` itself when ``heading`` is NaN (no heading, no turn limit). Not wrapped."""
    if math.isnan(heading):
        return bearing
    turn = (bearing - heading + math.pi) % TWO_PI - math.pi
    if turn > max_turn:
        return heading + max_turn
    if turn < -max_turn:
        return heading - max_turn
    return bearing


def unit(bearing):
    """Unit vectors (..., 2) of compass bearings: (sin b, cos b)."""
    b = np.asarray(bearing, dtype=float)
    return np.stack([np.sin(b), np.cos(b)], axis=-1)


# ---------------------------------------------------------------------- sampling
def n_steps(length_m, spacing_m):
    """Equal steps of at most ``spacing_m`` along legs of ``length_m`` (at least one each)."""
    length_m = np.asarray(length_m, dtype=float)
    return np.maximum(np.ceil(length_m / float(spacing_m)), 1).astype(np.int64)


def sample_legs(p0s, p1s, spacing_m, include_start: bool = False):
    """Points every ``spacing_m`` along many legs ``p0s[i] -> p1s[i]`` (each leg's end included,
    its start only with ``include_start``), grouped by leg in order.

    Returns ``(points (m, 2), counts (n,))``: ``counts[i]`` points belong to leg ``i``.
    """
    p0s = np.asarray(p0s, dtype=float).reshape(-1, 2)
    p1s = np.asarray(p1s, dtype=float).reshape(-1, 2)
    d = p1s - p0s
    steps = n_steps(np.hypot(d[:, 0], d[:, 1]), spacing_m)
    first = 0 if include_start else 1
    counts = steps + 1 - first
    leg = np.repeat(np.arange(len(steps)), counts)
    k = np.arange(leg.size) - np.repeat(np.cumsum(counts) - counts, counts) + first
    pts = p0s[leg] + (k / steps[leg])[:, None] * d[leg]
    return pts, counts


def sample_leg(p0, p1, spacing_m, include_start: bool = False) -> np.ndarray:
    """:func:`sample_legs` of one leg: its points (m, 2)."""
    return sample_legs(p0, p1, spacing_m, include_start)[0]


def split_pieces(a, b, piece_m):
    """Split legs ``a[i] -> b[i]`` into equal collinear pieces of at most ``piece_m`` (one piece
    when ``piece_m`` is None or infinite).

    Returns ``(p0 (m, 2), p1 (m, 2), leg id (m,), piece number within its leg (m,))``.
    """
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    d = b - a
    k = n_pieces(np.hypot(d[:, 0], d[:, 1]), piece_m)
    leg = np.repeat(np.arange(len(a)), k)
    j = np.arange(int(k.sum())) - np.repeat(np.cumsum(k) - k, k)
    t0 = (j / k[leg])[:, None]
    t1 = ((j + 1) / k[leg])[:, None]
    return a[leg] + t0 * d[leg], a[leg] + t1 * d[leg], leg, j


def n_pieces(length_m, max_piece_m):
    """Equal pieces a leg of ``length_m`` is flown in (at least one): ``ceil(L / max_piece_m)``."""
    length_m = np.asarray(length_m, dtype=float)
    if max_piece_m is None or not math.isfinite(max_piece_m):
        return np.ones(length_m.shape, dtype=np.int64)
    return np.maximum(np.ceil(length_m / float(max_piece_m) - PIECE_SLACK), 1).astype(np.int64)


def path_length(waypoints) -> float:
    """Length (m) of a polyline (0 for fewer than two points)."""
    wp = np.asarray(waypoints, dtype=float)
    if wp.ndim != 2 or len(wp) < 2:
        return 0.0
    return float(np.hypot(*np.diff(wp, axis=0).T).sum())


def incoming_headings(waypoints) -> np.ndarray:
    """Heading on arrival at the start of each leg of a path (NaN before the first leg), the
    last defined heading carried over zero-length legs. (n - 1,) for n waypoints."""
    wp = np.asarray(waypoints, dtype=float)
    d = np.diff(wp, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    out = np.where(lengths > 0, np.arctan2(d[:, 0], d[:, 1]), np.nan)
    idx = np.where(np.isfinite(out), np.arange(len(out)), -1)
    idx = np.maximum.accumulate(idx) if len(idx) else idx
    carried = np.where(idx >= 0, out[np.maximum(idx, 0)], np.nan)
    return np.concatenate([[np.nan], carried[:-1]]) if len(carried) else carried
