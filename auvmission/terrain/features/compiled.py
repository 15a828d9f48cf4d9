"""Compiled passes of the geometric features (numba), operation for operation the numpy code's.

* :func:`horn_tri` fills the depth, Horn ``tan(slope)``, aspect and TRI bands of a padded block
  in one pass per cell, with the same float64 sums, the same float32 roundings in the same order
  and the same NaN propagation as ``geometric._strip_kernel`` (the arctangent of the slope is
  left to numpy, whose float32 ``arctan`` the numpy path uses, so the bands are bit for bit the
  same whether numba is installed or not);
* :func:`to_depth` turns a window of raw values into depths (negated elevations, NaN for nodata,
  non-finite values and land) as ``geometric._read_depth_into`` does;
* :func:`scan_counts` counts one window's valid values for ``bathymetry.ValueStats``.

Rounding each step of a float64 computation to float32 gives the correctly rounded float32
result of that step (a double holds more than twice a float's precision), so a step written in
float64 and rounded matches numpy's float32 operation exactly.

Without numba :data:`AVAILABLE` is False and the callers use numpy; with it, :func:`use_for`
says whether a grid is worth loading numba for.
"""

from __future__ import annotations

import importlib.util
import math
import sys
import threading

import numpy as np

#: Whether the compiled passes can run here (numba is installed; it is imported on first use).
AVAILABLE = importlib.util.find_spec("numba") is not None

#: Grids of at least this many cells use the compiled passes even when numba is not loaded yet.
#: Loading numba and its first cached kernel costs about 0.5 s (0.17 s the import, 0.33 s LLVM's
#: start on the first call); the passes save about 10 ns of wall time per cell in a streamed
#: ``features`` run on two cores (GDAL compresses alongside). Measured end to end
#: (``auvmission features``, fresh processes): on 4096 x 4096 the numpy passes finish 0.3 s
#: sooner; on 8192 x 8192 the compiled ones are level or slightly ahead.
MIN_CELLS = 50_000_000


def use_for(cells: int) -> bool:
    """Whether to run the compiled passes on a grid of ``cells`` cells: numba is installed, and
    either it is loaded in this process already (the planners load it, so ``plan`` and
    ``evaluate`` pay nothing more) or the grid is large enough to repay loading it. The bands
    are the same either way."""
    return AVAILABLE and ("numba" in sys.modules or cells >= MIN_CELLS)


def _horn_tri(z, r0, out, oi, oj, hyp_out, kx, ky, tiny):
    """The bands of the cells whose windows are rows ``r0 ..`` of ``z``: the cell of window
    (i, j) (rows r0 + i .. r0 + i + 2, columns j .. j + 2) goes to ``out[:, oi + i, oj + j]``
    (bands 0, 2, 3, 4, float32) and its ``tan(slope)`` to ``hyp_out[i, j]`` (the caller takes
    the arctangent into band 1); ``hyp_out`` is (n, m) with m = z's columns - 2. Returns how many
    of these cells have all five bands finite."""
    n = hyp_out.shape[0]
    m = hyp_out.shape[1]
    f4 = np.float32
    valid = 0
    for i in range(n):
        # one-dimensional row views, so that the loop over j is compiled to vector instructions
        za = z[r0 + i]
        zb = z[r0 + i + 1]
        zc = z[r0 + i + 2]
        o0 = out[0, oi + i, oj:oj + m]
        o2 = out[2, oi + i, oj:oj + m]
        o3 = out[3, oi + i, oj:oj + m]
        o4 = out[4, oi + i, oj:oj + m]
        hy = hyp_out[i]
        for j in range(m):
            # the 3 x 3 window: zRC, row R = 0 (top) .. 2 (bottom), column C = 0 (left) .. 2
            z00 = np.float64(za[j])
            z01 = np.float64(za[j + 1])
            z02 = np.float64(za[j + 2])
            z10 = np.float64(zb[j])
            z11 = np.float64(zb[j + 1])
            z12 = np.float64(zb[j + 2])
            z20 = np.float64(zc[j])
            z21 = np.float64(zc[j + 1])
            z22 = np.float64(zc[j + 2])
            # column sums top + bottom + mid + mid (left and right columns), then row sums
            sl = ((z00 + z20) + z10) + z10
            sr = ((z02 + z22) + z12) + z12
            ex = f4(sl - sr)
            st = ((z00 + z02) + z01) + z01
            sb = ((z20 + z22) + z21) + z21
            ey = f4(sb - st)
            ex = f4(ex * kx)
            ey = f4(ey * ky)
            hyp = f4(f4(ex * ex) + f4(ey * ey))
            hyp = f4(hyp + f4(z11 * 0.0))             # NaN where the centre is
            hyp = f4(math.sqrt(hyp))
            t = hyp if not (hyp < tiny) else tiny    # np.maximum: NaN stays NaN
            t = f4(f4(-1.0) / t)
            north = f4(ey * t)
            east = f4(ex * t)
            hy[j] = hyp
            depth = f4(z11 + np.float64(f4(hyp * f4(0.0))))
            # Wilson TRI: the eight neighbour differences summed in the numpy code's order
            tri = f4(f4(abs(z10 - z11)) + f4(abs(z11 - z12)))
            tri = f4(tri + f4(abs(z01 - z11)))
            tri = f4(tri + f4(abs(z11 - z21)))
            tri = f4(tri + f4(abs(z00 - z11)))
            tri = f4(tri + f4(abs(z11 - z22)))
            tri = f4(tri + f4(abs(z02 - z11)))
            tri = f4(tri + f4(abs(z11 - z20)))
            tri = f4(tri * f4(0.125))
            o0[j] = depth
            o2[j] = north
            o3[j] = east
            o4[j] = tri
            if (abs(depth) < math.inf and abs(north) < math.inf and abs(east) < math.inf
                    and abs(tri) < math.inf):
                valid += 1
    return valid


def _to_depth(raw, dst, negate, nodata, has_nodata):
    """``dst`` (float64) = depths of ``raw``: negated when ``negate``; NaN where the value is
    not finite, equals ``nodata`` or is not below sea level. True when any cell is a depth."""
    sign = -1.0 if negate else 1.0
    if not has_nodata:
        nodata = math.nan  # equal to nothing
    for i in range(raw.shape[0]):
        src = raw[i]
        out = dst[i]
        for j in range(src.shape[0]):  # no branch: compiled to vector instructions
            v = np.float64(src[j])
            d = v * sign
            ok = (d > 0.0) & (d < math.inf) & (v != nodata)
            out[j] = d if ok else math.nan
    for i in range(dst.shape[0]):
        for j in range(dst.shape[1]):
            if dst[i, j] == dst[i, j]:
                return True
    return False


def _scan_counts(raw, nodata, has_nodata, drying):
    """(valid, negative, below -drying, min, max, any NaN) of a window of raw values; valid =
    finite and not ``nodata``."""
    n = 0
    neg = 0
    deep = 0
    lo = math.inf
    hi = -math.inf
    has_nan = False
    for i in range(raw.shape[0]):
        for j in range(raw.shape[1]):
            v = np.float64(raw[i, j])
            if v != v:
                has_nan = True
                continue
            if not (abs(v) < math.inf) or (has_nodata and v == nodata):
                continue
            n += 1
            if v < 0.0:
                neg += 1
                if v < -drying:
                    deep += 1
            if v < lo:
                lo = v
            if v > hi:
                hi = v
    return n, neg, deep, lo, hi, has_nan


_LOCK = threading.Lock()
_JIT: dict = {}


def _jit(fn):
    """``fn`` compiled by numba (on first use; machine code cached on disk by numba)."""
    got = _JIT.get(fn)
    if got is None:
        with _LOCK:
            got = _JIT.get(fn)
            if got is None:
                import numba

                got = _JIT[fn] = numba.njit(cache=True, nogil=True, error_model="numpy")(fn)
    return got


#: dtypes of input grids the compiled passes take (others go through numpy)
DTYPES = (np.dtype(np.float32), np.dtype(np.float64))


def runs(fast: bool, dtype) -> bool:
    """Whether a pass asked to be ``fast`` runs compiled on an array of ``dtype``."""
    return bool(fast) and AVAILABLE and np.dtype(dtype) in DTYPES


def horn_tri(z: np.ndarray, r0: int, n: int, out: np.ndarray, oi: int, oj: int,
             kx, ky, tiny) -> tuple[np.ndarray, int]:
    """The cells of the ``n`` windows rows ``r0 ..`` of ``z`` (C-contiguous float32 or float64
    depths): bands 0, 2, 3, 4 into ``out`` (C-contiguous float32 (5, R, C)) from row ``oi`` and
    column ``oj``. Returns ``tan(slope)``, a new C-contiguous (n, m) float32 array (as the numpy
    path's, so that numpy's ``arctan`` takes the same loop over it), and the number of the
    cells whose five bands are finite."""
    hyp = np.empty((n, z.shape[1] - 2), dtype=np.float32)
    valid = _jit(_horn_tri)(z, int(r0), out, int(oi), int(oj), hyp, np.float32(kx),
                            np.float32(ky), np.float32(tiny))
    return hyp, int(valid)


def to_depth(raw: np.ndarray, dst: np.ndarray, negate: bool, nodata) -> bool:
    has = nodata is not None and bool(np.isfinite(nodata))
    return bool(_jit(_to_depth)(raw, dst, bool(negate), float(nodata) if has else 0.0, has))


def scan_counts(raw: np.ndarray, nodata, drying: float):
    """(valid, negative, below -drying, min, max, any NaN); ``nodata`` is compared in the
    window's own dtype, as numpy compares the array with it."""
    has = nodata is not None and bool(np.isfinite(nodata))
    with np.errstate(over="ignore"):
        nod = float(np.array(nodata if has else 0.0).astype(raw.dtype))
    n, neg, deep, lo, hi, has_nan = _jit(_scan_counts)(raw, nod, has, float(drying))
    return int(n), int(neg), int(deep), float(lo), float(hi), bool(has_nan)
