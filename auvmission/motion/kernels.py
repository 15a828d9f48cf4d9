"""Compiled leg checks: the usual case of :meth:`auvmission.motion.constraints.Constraints.leg_codes`
in one pass over the legs (numba), the numpy code everywhere else.

A planner checks thousands of small batches of legs; in numpy each batch costs some hundred array
operations whatever its size. :func:`usual_leg_codes` does, per leg and without temporaries,
what the numpy path does: the length and turn checks (with the end's state when they fail), the
samples' cells against the per-cell masks of the leg's drift band (:mod:`auvmission.motion.prefilter`),
and where the masks do not vouch for the slopes, the bilinear depth at every sample and the rise
and descent over the slope baseline; where they do not vouch for the states, every sample's
state code (area, bathymetry, depth limits, drift corridor) as ``Constraints._state_codes``
gives it. The arithmetic is the numpy path's, operation for operation, so the codes are the
same. A leg whose answer needs the exact zone geometry (a field, and a leg the masks do not
vouch for), or whose drift band has no flags yet, is flagged and left to the numpy path.

:func:`farthest_first` is the farthest-first reward of samples against the features collected
before them and the earlier samples of their own group (InfoMCTS's rollouts and expansions).

Without numba :data:`AVAILABLE` is False and the numpy code does everything, with the same
answers.
"""

from __future__ import annotations

import math

import numpy as np

try:  # numba is optional: the numpy path gives the same answers, more slowly
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

#: Whether the compiled kernel can run here.
AVAILABLE = numba is not None

#: Codes the kernel gives (the constraints' own numbering, see ``constraints.REASONS``).
OK = 0
(OUTSIDE, NO_BATHYMETRY, TOO_SHALLOW, TOO_DEEP, LEG_TOO_LONG, TURN, RISE, DESCENT, IN_ZONE,
 DRIFT) = range(1, 11)
#: Returned for a leg left to the numpy path.
UNDECIDED = -1

_EPS = 1e-9
_TWO_PI = 2.0 * math.pi
_BAND_OFFSET = 1.5 * math.sqrt(2.0)


def _sample_xy(k, last, x0, y0, dx, dy, x1, y1):
    """Sample ``k`` of ``last + 1`` along a leg: ``p0 + k / last x d``, the end exactly."""
    if k == last:
        return x1, y1
    t = k / last
    return x0 + t * dx, y0 + t * dy


def _corners(ry, rx, rows, cols):
    """The bilinear cell of fractional (row, col) coordinates, clamped to the raster as
    ``Bathymetry.lookup`` does: the flat index of its top-left centre and the four weights."""
    cr = min(max(ry, 0.0), rows - 1.0)
    cc = min(max(rx, 0.0), cols - 1.0)
    r0 = min(math.floor(cr), rows - 2.0)
    q0 = min(math.floor(cc), cols - 2.0)
    fr = cr - r0
    fc = cc - q0
    gr = 1 - fr
    gc = 1 - fc
    return int(r0 * cols + q0), gr * gc, gr * fc, fr * gc, fr * fc


def _sample_state(x, y, geo, lim2, filled, bad, stack, off):
    """The state code and bilinear depth of one sample (``Constraints._state_codes`` with the
    drift radius of the leg's band, whose flags start at ``off``; zones left to the caller)."""
    c0, a, f0, e, rows, cols = geo[0], geo[1], geo[2], geo[3], geo[4], geo[5]
    min_sf, max_sf, banded = lim2
    nc = int(cols)
    ry = (y - f0) / e - 0.5
    rx = (x - c0) / a - 0.5
    hr = rows - 1.0
    hc = cols - 1.0
    row = math.floor(ry + 0.5)
    col = math.floor(rx + 0.5)
    on = row >= 0 and row <= hr and col >= 0 and col <= hc
    # Bathymetry.lookup: bilinear between the four centres around the point
    inside = ry >= -1e-9 and ry <= hr + 1e-9 and rx >= -1e-9 and rx <= hc + 1e-9
    i00, w00, w01, w10, w11 = _corners(ry, rx, rows, cols)
    invalid = not inside
    depth = 0.0
    w = w00
    if w > 1e-12:
        depth = depth + w * filled[i00]
        invalid = invalid or bad[i00]
    else:
        depth = depth + 0.0 * filled[i00]
    w = w01
    if w > 1e-12:
        depth = depth + w * filled[i00 + 1]
        invalid = invalid or bad[i00 + 1]
    else:
        depth = depth + 0.0 * filled[i00 + 1]
    w = w10
    if w > 1e-12:
        depth = depth + w * filled[i00 + nc]
        invalid = invalid or bad[i00 + nc]
    else:
        depth = depth + 0.0 * filled[i00 + nc]
    w = w11
    if w > 1e-12:
        depth = depth + w * filled[i00 + nc + 1]
        invalid = invalid or bad[i00 + nc + 1]
    else:
        depth = depth + 0.0 * filled[i00 + nc + 1]
    if invalid:
        depth = np.nan
    if not on:  # off the raster: the seafloor is unknown there (the validator's rule)
        return NO_BATHYMETRY, depth
    v = stack[off + int(row * cols + col)]
    if v & 8 == 0:
        return OUTSIDE, depth
    if invalid:
        return NO_BATHYMETRY, depth
    if depth < min_sf - _EPS:
        return TOO_SHALLOW, depth
    if depth > max_sf + _EPS:
        return TOO_DEEP, depth
    if banded > 0.0 and v & 4 == 0:
        return DRIFT, depth
    return OK, depth


def _slopes(z, n, length, window, max_rise, max_desc):
    """Rise/descent code of a leg from the depths ``z[:n]`` of its samples
    (``Constraints._slope_codes``)."""
    last = n - 1
    if length <= 0:
        return OK
    step = length / last
    kk = np.rint(window / step)
    if not np.isfinite(kk):
        kk = 1.0
    ks = int(max(kk, 1.0))
    if ks > last:
        ks = last
    for j in range(n - ks):
        sj = (j / last) * length
        sk = ((j + ks) / last) * length if j + ks < last else 1.0 * length
        slope = (z[j + ks] - z[j]) / (sk - sj)
        if -slope > max_rise + _EPS:
            return RISE
        if slope > max_desc + _EPS:
            return DESCENT
    return OK


def _usual_leg_codes(p0, p1, h_in, along, out, geo, lim, drift, filled, bad, stack, slot):
    """Fill ``out`` (int8, one per leg) with each leg's code, UNDECIDED where the exact zone
    geometry must decide (a field, and a leg whose states the masks do not vouch for) or the
    leg's drift band has no flags yet.

    ``geo`` = (c0, a, f0, e, rows, cols, spacing, slope_window, cell); ``lim`` = (max_leg,
    min_turn_radius, max_turn_tolerance, max_rise, max_descent, min_seafloor, max_seafloor,
    has_field); ``drift`` = (initial, rate, banded: 1.0 with a drift corridor, else 0.0);
    ``filled`` the depth grid with invalid cells as 0 and ``bad`` its invalid cells (flat);
    ``stack`` the masks' flags of the bands built (flat uint8, see ``CellMasks.flags``);
    ``slot`` the offset of each band's flags in ``stack`` (-1: not built)."""
    c0, a, f0, e, rows, cols, spacing, window, cell = geo
    max_leg, r_turn, turn_tol, max_rise, max_desc, min_sf, max_sf, has_field = lim
    init, rate, banded = drift
    lim2 = (min_sf, max_sf, banded)
    nc = int(cols)
    n_legs = p0.shape[0]
    z = np.empty(64)
    codes = np.empty(64, dtype=np.int8)
    for i in range(n_legs):
        out[i] = UNDECIDED
        if rows < 2 or cols < 2:
            continue
        x0 = p0[i, 0]
        y0 = p0[i, 1]
        dx = p1[i, 0] - x0
        dy = p1[i, 1] - y0
        length = np.hypot(dx, dy)
        rad = init + rate * (along[i] + length)
        if banded > 0.0:
            band = int(math.ceil(max(rad, 0.0) / cell + _BAND_OFFSET - 1e-9))  # band_of
        else:
            band = 1
        if band >= slot.shape[0] or slot[band] < 0:
            continue
        off = slot[band]
        early = OK
        if length > max_leg + _EPS:
            early = LEG_TOO_LONG
        else:
            h = h_in[i]
            if np.isfinite(h) and length > 0:
                d = (np.arctan2(dx, dy) - h + math.pi) % _TWO_PI
                turn = abs(d - math.pi)
                limit = min(2.0 * np.arctan(length / (2.0 * r_turn)), turn_tol)
                if turn > limit + _EPS:
                    early = TURN
        if early != OK:  # the end's state comes first
            end, _ = _sample_state(p1[i, 0], p1[i, 1], geo, lim2, filled, bad, stack, off)
            if has_field > 0.0 and (end == OK or end == DRIFT):
                continue  # the end's zone clearance (which outranks drift) decides
            out[i] = end if end != OK else early
            continue
        steps = math.ceil(length / spacing)
        if steps < 1:
            steps = 1
        n = steps + 1
        last = n - 1
        if z.shape[0] < n:
            z = np.empty(2 * n)
            codes = np.empty(2 * n, dtype=np.int8)
        # the masks first: most legs need nothing more
        states = True
        slopes = True
        for k in range(n):
            x, y = _sample_xy(k, last, x0, y0, dx, dy, p1[i, 0], p1[i, 1])
            row = math.floor((y - f0) / e - 0.5 + 0.5)
            col = math.floor((x - c0) / a - 0.5 + 0.5)
            row = min(max(row, 0.0), rows - 1.0)
            col = min(max(col, 0.0), cols - 1.0)
            v = stack[off + int(row * cols + col)]
            if v & 1 == 0:
                states = False
                break
            if v & 2 == 0:
                slopes = False
        if states and (slopes or length <= 0):
            out[i] = OK
            continue
        if states:
            # Bathymetry.depth_within at every sample, then the slopes
            for k in range(n):
                x, y = _sample_xy(k, last, x0, y0, dx, dy, p1[i, 0], p1[i, 1])
                i00, w00, w01, w10, w11 = _corners((y - f0) / e - 0.5, (x - c0) / a - 0.5,
                                                    rows, cols)
                acc = 0.0
                acc += (w00 if w00 > 1e-12 else 0.0) * filled[i00]
                acc += (w01 if w01 > 1e-12 else 0.0) * filled[i00 + 1]
                acc += (w10 if w10 > 1e-12 else 0.0) * filled[i00 + nc]
                acc += (w11 if w11 > 1e-12 else 0.0) * filled[i00 + nc + 1]
                z[k] = acc
            out[i] = _slopes(z, n, length, window, max_rise, max_desc)
            continue
        # the full check: every sample's state, the end's first
        for k in range(n):
            x, y = _sample_xy(k, last, x0, y0, dx, dy, p1[i, 0], p1[i, 1])
            code, dep = _sample_state(x, y, geo, lim2, filled, bad, stack, off)
            codes[k] = code
            z[k] = dep
        if codes[last] != OK:
            out[i] = codes[last]
            continue
        first = OK
        for k in range(n):
            if codes[k] != OK:
                first = codes[k]
                break
        if first != OK:
            out[i] = first
            continue
        if has_field > 0.0:
            continue  # the zones' exact geometry decides
        out[i] = _slopes(z, n, length, window, max_rise, max_desc)
    return out


def _sq_dist(a, i, b, j, d):
    """Squared distance of rows ``a[i]`` and ``b[j]``: squared differences summed in order."""
    acc = 0.0
    for k in range(d):
        diff = a[i, k] - b[j, k]
        acc += diff * diff
    return acc


def _farthest_first(z, good, prefix, bounds, out):
    """Per sample of each group ``bounds[g]:bounds[g + 1]`` of the rows of ``z``: the distance
    to the nearest of ``prefix`` and of the group's earlier good samples (the farthest-first
    reward); 0 for samples that are not ``good``, inf where nothing is before them. Squared
    distances are sums of squared differences, feature by feature in order."""
    d = z.shape[1]
    n_pre = prefix.shape[0]
    for g in range(bounds.shape[0] - 1):
        lo = bounds[g]
        for i in range(lo, bounds[g + 1]):
            if not good[i]:
                out[i] = 0.0
                continue
            best = np.inf
            for p in range(n_pre):
                best = min(best, _sq_dist(z, i, prefix, p, d))
            for j in range(lo, i):
                if good[j]:
                    best = min(best, _sq_dist(z, i, z, j, d))
            out[i] = math.sqrt(best)
    return out


def farthest_first_numpy(z, good, prefix, bounds) -> np.ndarray:
    """:func:`farthest_first` in numpy, with the same arithmetic (the reference)."""
    out = np.zeros(len(z))
    for g in range(len(bounds) - 1):
        lo, hi = int(bounds[g]), int(bounds[g + 1])
        sel = lo + np.flatnonzero(good[lo:hi])
        if not sel.size:
            continue
        a = z[sel]
        best = np.full(len(sel), np.inf)
        if len(prefix):
            diff = a[:, None, :] - prefix[None, :, :]
            best = _sum_sq(diff).min(axis=1)
        if len(sel) > 1:
            own = _sum_sq(a[:, None, :] - a[None, :, :])
            own[np.triu_indices(len(sel))] = np.inf  # only the earlier samples
            best = np.minimum(best, own.min(axis=1))
        out[sel] = np.sqrt(best)
    return out


def _sum_sq(diff):
    """Sum of squares over the last axis, term by term in order (as the compiled loop)."""
    acc = diff[..., 0] * diff[..., 0]
    for k in range(1, diff.shape[-1]):
        acc = acc + diff[..., k] * diff[..., k]
    return acc


def farthest_first(z, good, prefix, bounds) -> np.ndarray:
    """Farthest-first reward per row of ``z`` (n, d) (see :func:`_farthest_first`): ``good``
    (n,) bool, ``prefix`` (p, d) the features collected before, ``bounds`` the groups' first
    rows and the end. Compiled where numba is installed, else numpy; the same numbers."""
    z = np.ascontiguousarray(z, dtype=np.float64)
    prefix = np.ascontiguousarray(np.asarray(prefix, dtype=np.float64).reshape(-1, z.shape[1]))
    good = np.ascontiguousarray(good, dtype=np.bool_)
    bounds = np.ascontiguousarray(bounds, dtype=np.int64)
    if not AVAILABLE:
        return farthest_first_numpy(z, good, prefix, bounds)
    return _farthest_compiled(z, good, prefix, bounds, np.empty(len(z)))


if AVAILABLE:
    _sample_xy = numba.njit(cache=True, nogil=True, inline="always")(_sample_xy)
    _corners = numba.njit(cache=True, nogil=True, inline="always")(_corners)
    _sq_dist = numba.njit(cache=True, nogil=True, inline="always")(_sq_dist)
    # One explicit signature each: compiled (or loaded from the cache) at import, never again
    # for other argument types.
    _f8_2d, _f8_1d = numba.float64[:, ::1], numba.float64[::1]
    _farthest_compiled = numba.njit(
        _f8_1d(_f8_2d, numba.boolean[::1], _f8_2d, numba.int64[::1], _f8_1d),
        cache=True, nogil=True)(_farthest_first)
    _sample_state = numba.njit(cache=True, nogil=True)(_sample_state)
    _slopes = numba.njit(cache=True, nogil=True)(_slopes)
    _compiled = numba.njit(
        numba.int8[::1](_f8_2d, _f8_2d, _f8_1d, _f8_1d, numba.int8[::1],
                        numba.types.UniTuple(numba.float64, 9),
                        numba.types.UniTuple(numba.float64, 8),
                        numba.types.UniTuple(numba.float64, 3),
                        _f8_1d, numba.boolean[::1], numba.uint8[::1], numba.int64[::1]),
        cache=True, nogil=True)(_usual_leg_codes)
else:  # pragma: no cover
    _compiled = None


def usual_leg_codes(p0, p1, h_in, along, geo, lim, drift, filled, bad, stack,
                    slot) -> np.ndarray:
    """Codes of legs ``p0[i] -> p1[i]`` (see the module notes): int8, UNDECIDED where the numpy
    path must decide. Only where :data:`AVAILABLE`."""
    out = np.empty(len(p0), dtype=np.int8)
    return _compiled(_arg(p0), _arg(p1), _arg(h_in), _arg(along), out, geo, lim, drift,
                     filled, bad, stack, slot)


def _arg(a):
    """A C-contiguous, writeable float64 array (one compiled signature for every caller; views
    made by ``np.broadcast_to`` are read-only and would need another)."""
    return np.require(a, dtype=np.float64, requirements=("C", "W"))
