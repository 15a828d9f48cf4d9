"""Geometric bathymetric features: depth, Horn slope, aspect (northness, eastness), TRI.

The paper's per-cell vector, computed on a 3 x 3 window around each cell of a positive-down depth
grid:

========== ======= ==============================================================================
band       unit    definition
========== ======= ==============================================================================
depth_m    m       depth of the cell (positive down)
slope_deg  degrees Horn (1981) slope, ``atan(sqrt(dx**2 + dy**2) / 8)`` with the Horn sums divided
                   by the cell size, as ``gdaldem slope -alg Horn``
aspect_north  -    ``cos(azimuth)`` of the downslope direction (azimuth 0 = north, 90 = east, as
                   ``gdaldem aspect`` on the elevation surface); 0 where the window is flat
aspect_east   -    ``sin(azimuth)``; 0 where flat
tri_m      m       Wilson's terrain ruggedness index: mean absolute depth difference between the
                   cell and its 8 neighbours (``gdaldem TRI -alg Wilson``)
========== ======= ==============================================================================

A cell whose 3 x 3 window touches an invalid (NaN) cell or the raster's border has no features:
all five bands are NaN there. This is the valid set of ``gdaldem`` without ``-compute_edges``.

Precision: the Horn sums and the neighbour differences are computed in float64 (exact for depths
read from float32 files, so a window is flat, slope exactly 0 and aspect 0, exactly when its Horn
sums are zero), then rounded to float32 for the square root, arctangent and TRI sum. Against
gdaldem (which sums the window in float32) slope agrees to about 3e-5 degrees and TRI to 5e-7 m
on the Duxbury sample; gdaldem's float32 rounding flags a handful of near-flat windows
(slope < 1e-4 degrees) as flat where the exact sums are not zero, and vice versa. The work is
split into strips of rows run in a small thread pool (numpy releases the GIL), so temporaries
stay in cache; the result does not depend on the strip or tile boundaries. Where numba is
loaded, or the raster is large enough to repay loading it (:mod:`.compiled`), each strip is one
compiled pass doing the same operations in the same order: the bands are the same bit for bit.
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..bathymetry import (DRYING_MAX_M, HIGHEST_M, Bathymetry, ValueStats, decide_values,
                          metadata_hint)
from ...core.errors import BathymetryError, FeatureError, InputError
from ...core.geo import crs_to_string, parse_crs
from ...core.io import atomic_path, check_output, sha256_file
from . import compiled
from .raster import FeatureRaster, check_compress, gtiff_options

NAMES = ["depth_m", "slope_deg", "aspect_north", "aspect_east", "tri_m"]
KIND = "geometric"

_STRIP_CELLS = 1 << 15  # cells per work unit: its temporaries (128-256 KiB each) stay in cache
_RAD2DEG = np.float32(180.0 / math.pi)
_TINY = np.float32(np.finfo(np.float32).tiny)


def _n_threads() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _strip_kernel(zp: np.ndarray, out: np.ndarray, kx: np.float32, ky: np.float32) -> None:
    """Features of the interior of a padded block.

    ``zp`` is (n + 2, m + 2) depths (NaN invalid) including a one-cell halo; ``out`` is a float32
    (5, n, m) view that receives the bands of the n x m interior. ``kx = 1 / (8 * xres)``,
    ``ky = 1 / (8 * yres)``. Sums and differences of depths are float64 (exact for depths read
    from float32 files); the results are rounded to float32 before the transcendental steps.
    """
    z = zp if zp.dtype == np.float64 else zp.astype(np.float64)
    n, m = out.shape[1:]
    f32 = np.float32
    # Horn sums, each column (row) sum computed once and shared by the two windows that use it:
    # S = z[r-1] + 2 z[r] + z[r+1] per column; ex = S(left) - S(right) (depth), as gdaldem's dx.
    s = np.add(z[:-2], z[2:])
    s += z[1:-1]
    s += z[1:-1]
    ex = np.empty((n, m), f32)
    np.subtract(s[:, :-2], s[:, 2:], out=ex, casting="same_kind")
    s = np.add(z[:, :-2], z[:, 2:])
    s += z[:, 1:-1]
    s += z[:, 1:-1]
    ey = np.empty((n, m), f32)
    np.subtract(s[2:], s[:-2], out=ey, casting="same_kind")    # bottom - top, as gdaldem's dy
    del s
    ex *= kx
    ey *= ky
    hyp = np.multiply(ex, ex)
    t = np.multiply(ey, ey)
    hyp += t
    # The Horn sums do not use the centre cell: fold its validity in here.
    centre = z[1:-1, 1:-1]
    np.multiply(centre, 0.0, out=t, casting="same_kind")
    hyp += t
    np.sqrt(hyp, out=hyp)                                      # tan(slope); NaN when invalid
    # Downslope unit vector of the elevation surface (elevation = -depth):
    # east = (depth right - depth left) / |g| = -ex / |g|; north = -(bottom - top) / |g| = -ey / |g|.
    # Exactly flat windows (ex == ey == 0) give 0 for both.
    np.maximum(hyp, _TINY, out=t)
    np.divide(f32(-1.0), t, out=t)                             # NaN stays NaN
    np.multiply(ey, t, out=out[2])
    np.multiply(ex, t, out=out[3])
    np.arctan(hyp, out=t)
    np.multiply(t, _RAD2DEG, out=out[1])
    np.multiply(hyp, f32(0.0), out=t)                          # 0, or NaN where any cell is NaN
    np.add(centre, t, out=out[0], casting="same_kind")
    del ex, ey, hyp, t

    # Wilson TRI from the four neighbour-pair difference grids, each computed once and shared by
    # the two cells of every pair.
    def absdiff(p, q):
        r = np.empty(p.shape, f32)
        np.subtract(p, q, out=r, casting="same_kind")
        return np.abs(r, out=r)

    a = absdiff(z[:, :-1], z[:, 1:])          # (n + 2, m + 1) west-east pairs
    b = absdiff(z[:-1, :], z[1:, :])          # (n + 1, m + 2) north-south pairs
    c = absdiff(z[:-1, :-1], z[1:, 1:])       # (n + 1, m + 1) NW-SE pairs
    d = absdiff(z[:-1, 1:], z[1:, :-1])       # (n + 1, m + 1) NE-SW pairs
    tri = out[4]
    np.add(a[1:-1, :-1], a[1:-1, 1:], out=tri)
    tri += b[:-1, 1:-1]
    tri += b[1:, 1:-1]
    tri += c[:-1, :-1]
    tri += c[1:, 1:]
    tri += d[:-1, 1:]
    tri += d[1:, :-1]
    tri *= f32(0.125)


def _compute_interior(z: np.ndarray, out: np.ndarray, xres: float, yres: float,
                      threads: int | None = None, at=(0, 0), count: bool = False,
                      fast: bool | None = None):
    """Fill ``out[:, at[0]:at[0] + R - 2, at[1]:at[1] + C - 2]`` with the features of the
    interior of ``z`` (R, C); ``out`` is a C-contiguous float32 (5, ., .) array. With ``count``,
    returns the number of those cells whose five bands are finite.

    The rows are cut into strips run on ``threads`` threads. Where numba is installed each strip
    is one compiled pass (:func:`.compiled.horn_tri`, then numpy's arctangent) when ``fast``
    (by default: when :func:`.compiled.use_for` says so for ``z``'s size), else
    :func:`_strip_kernel`; the bands are the same bit for bit.
    """
    rows, cols = z.shape[0] - 2, z.shape[1] - 2
    if rows <= 0 or cols <= 0:
        return 0
    kx = np.float32(1.0 / (8.0 * float(xres)))
    ky = np.float32(1.0 / (8.0 * float(yres)))
    step = max(8, _STRIP_CELLS // max(z.shape[1], 1))
    strips = [(r0, min(r0 + step, rows)) for r0 in range(0, rows, step)]
    threads = _n_threads() if threads is None else threads
    oi, oj = at
    fast = compiled.use_for(z.size) if fast is None else fast
    if compiled.runs(fast, z.dtype):
        z = np.ascontiguousarray(z)

        def work(strip):
            r0, r1 = strip
            with np.errstate(over="ignore", invalid="ignore"):
                hyp, valid = compiled.horn_tri(z, r0, r1 - r0, out, oi + r0, oj, kx, ky, _TINY)
                np.arctan(hyp, out=hyp)
                np.multiply(hyp, _RAD2DEG, out=out[1, oi + r0:oi + r1, oj:oj + cols])
            return valid
    else:
        def work(strip):
            r0, r1 = strip
            view = out[:, oi + r0:oi + r1, oj:oj + cols]
            # Absurd depths (an undeclared nodata such as -3.4e38) overflow float32 to inf,
            # which FeatureRaster.valid treats as invalid; no warning for them.
            with np.errstate(over="ignore", invalid="ignore"):
                _strip_kernel(z[r0:r1 + 2], view, kx, ky)
            if not count:
                return 0
            # All five bands are finite exactly where depth and TRI are: a finite depth band
            # means a finite tan(slope), hence finite slope and aspect.
            ok = np.isfinite(view[0])
            ok &= np.isfinite(view[4])
            return int(np.count_nonzero(ok))

    if threads <= 1 or len(strips) == 1:
        return sum(work(s) for s in strips)
    with ThreadPoolExecutor(max_workers=min(threads, len(strips))) as pool:
        return sum(pool.map(work, strips))


def geometric_arrays(depth, xres: float, yres: float, threads: int | None = None) -> np.ndarray:
    """The five geometric bands of a depth grid, float32 ``(5, rows, cols)``.

    ``depth`` is positive down (m) with NaN marking invalid cells; ``xres``/``yres`` are the cell
    width and height (m, positive). Band order is :data:`NAMES`. Cells on the border or next to a
    NaN are NaN in every band.
    """
    z = np.asarray(depth)
    if z.ndim != 2:
        raise FeatureError("depth must be a 2-D grid")
    if not (xres > 0 and yres > 0):
        raise FeatureError(f"cell size must be positive, not {xres} x {yres}")
    if z.dtype not in (np.float32, np.float64):
        z = z.astype(np.float64)
    out = np.empty((5,) + z.shape, dtype=np.float32)
    out[:, 0, :] = np.nan
    out[:, -1, :] = np.nan
    out[:, :, 0] = np.nan
    out[:, :, -1] = np.nan
    _compute_interior(z, out, xres, yres, threads, at=(1, 1))
    return out


def geometric_features(bathy) -> FeatureRaster:
    """The geometric :class:`FeatureRaster` of a :class:`~auvmission.terrain.bathymetry.Bathymetry`."""
    xres, yres = bathy.res
    data = geometric_arrays(bathy.depth, xres, yres)
    tags = {"source_sha256": bathy.sha256} if bathy.sha256 else {}
    return FeatureRaster(data, list(NAMES), bathy.transform, bathy.crs, kind=KIND, tags=tags)


# ---------------------------------------------------------------------- streaming
def _needs_whole_load(src) -> bool:
    """Rasters the streaming path does not handle (Bathymetry.open normalises or refuses them)."""
    t = src.transform
    if src.crs is None or t.b != 0 or t.d != 0 or t.e >= 0 or t.a <= 0:
        return True
    if abs(abs(t.a) - abs(t.e)) > 1e-3 * abs(t.a):
        return True
    if src.width < 3 or src.height < 3:
        return True
    try:
        crs = parse_crs(src.crs.to_wkt())
    except Exception:
        return True
    return not crs.is_projected


def _windows(rows: int, cols: int, tile: int):
    for r0 in range(0, rows, tile):
        for c0 in range(0, cols, tile):
            yield r0, c0, min(tile, rows - r0), min(tile, cols - c0)


def _read_depth_into(src, out, r0, c0, nodata, decided, fast: bool = False) -> bool:
    """Read the window of ``out``'s shape at (r0, c0) into ``out`` as depths (float64, NaN invalid).

    Exactly as Bathymetry.open reads a raster: non-finite cells and the nodata value are invalid,
    elevations are negated, and depths <= 0 (land) are invalid. True when any cell is valid.
    """
    from rasterio.windows import Window

    h, w = out.shape
    raw = src.read(1, window=Window(c0, r0, w, h))
    if compiled.runs(fast, raw.dtype):
        return compiled.to_depth(raw, out, decided == "elevation", nodata)
    out[...] = raw                                           # to float64, exact
    if decided == "elevation":
        np.negative(out, out=out)
    with np.errstate(invalid="ignore"):
        ok = out > 0                                         # NaN and land (depth <= 0) are not
    ok &= out < np.inf
    if nodata is not None and np.isfinite(nodata):
        # out == -nodata exactly where the file holds nodata (negation is exact)
        ok &= out != (-float(nodata) if decided == "elevation" else float(nodata))
    bad = np.logical_not(ok, out=ok)
    out[bad] = np.nan
    return not bad.all()


def _prefetched(pool, fn, items):
    """``fn(item)`` for each of ``items`` in order, each one computed on ``pool`` while the caller
    handles the one before (one job at a time: ``fn`` may use a dataset a thread at a time)."""
    nxt = pool.submit(fn, items[0]) if items else None
    for i in range(len(items)):
        cur = nxt.result()
        if i + 1 < len(items):
            nxt = pool.submit(fn, items[i + 1])
        yield cur


def _scan_window(src, win, nodata, fast: bool = False):
    """The :class:`ValueStats` of one window's valid values, and whether the window holds NaN
    while the raster declares no nodata value (one compiled pass when ``fast``)."""
    from rasterio.windows import Window

    r0, c0, h, w = win
    a = src.read(1, window=Window(c0, r0, w, h))
    if compiled.runs(fast, a.dtype):
        n, neg, deep, lo, hi, has_nan = compiled.scan_counts(a, nodata, DRYING_MAX_M)
        return ValueStats(n, neg, deep, lo, hi), has_nan and nodata is None
    ok = np.isfinite(a)
    has_nan = False
    if nodata is not None and np.isfinite(nodata):
        ok &= a != nodata
    elif nodata is None:
        has_nan = bool(np.isnan(a).any())
    return ValueStats().add_finite(a[ok]), has_nan


def _decide_values_streaming(src, nodata, values, tile, path, pool=None, fast: bool = False):
    """Scan the raster once to decide elevation/depth exactly as Bathymetry.open does.

    With a thread ``pool``, the next window is read on it while this one's values are counted.
    """
    wins = list(_windows(src.height, src.width, tile))

    def job(win):
        return _scan_window(src, win, nodata, fast)

    stats = ValueStats()
    nan_unflagged = False
    for part, has_nan in (map(job, wins) if pool is None else _prefetched(pool, job, wins)):
        nan_unflagged = nan_unflagged or has_nan
        stats.merge(part)
    if stats.n_valid == 0:
        raise BathymetryError(f"{path}: every cell is nodata; nothing to plan on")
    notes = ["NaN cells with no nodata value set were treated as nodata"] if nan_unflagged else []
    if stats.min_value < -HIGHEST_M or stats.max_value > HIGHEST_M:
        return None, notes  # maybe implausible values: the caller reads the raster whole
    hint = metadata_hint(src, 1) if values == "auto" else None
    decided, _reason = decide_values(stats, values, hint, path=path)
    return decided, notes


class _TileBuffers:
    """The arrays of the tiles, two sets used in turn (one per job parity, per tile shape).

    :func:`_prefetched` submits job k only after the caller has finished with the result of job
    k - 1, hence with job k - 2's arrays (GDAL copies what it is given to write), so job k may
    reuse them: reused memory spares the kernel zeroing fresh pages for every tile.
    """

    def __init__(self):
        self._sets = {}
        self._jobs = 0

    def get(self, h: int, w: int):
        """(padded depths (h + 2, w + 2) float64, features (5, h, w) float32) for the next job."""
        key = (h, w, self._jobs % 2)
        self._jobs += 1
        if key not in self._sets:
            self._sets[key] = (np.empty((h + 2, w + 2)),
                               np.empty((len(NAMES), h, w), dtype=np.float32))
        return self._sets[key]


def _tile_job(src, win, rows, cols, nodata, decided, res, buffers: _TileBuffers | None = None,
              fast: bool = False):
    """Read one tile with its one-cell halo and compute its features.

    Returns (features float32 (5, h, w), valid cells, whether any cell of the read window is a
    valid depth). With ``buffers`` the arrays are theirs (see :class:`_TileBuffers`); ``fast``:
    the compiled passes (:mod:`.compiled`).
    """
    r0, c0, h, w = win
    rr0, cc0 = max(r0 - 1, 0), max(c0 - 1, 0)
    rr1, cc1 = min(r0 + h + 1, rows), min(c0 + w + 1, cols)
    zp, out = (buffers or _TileBuffers()).get(h, w)
    # The halo outside the raster is NaN: it lies in the outer ring, which is set to NaN first
    # and then overwritten by the read wherever the raster goes on.
    zp[0] = zp[-1] = np.nan
    zp[:, 0] = zp[:, -1] = np.nan
    inner = zp[rr0 - (r0 - 1):rr1 - (r0 - 1), cc0 - (c0 - 1):cc1 - (c0 - 1)]
    any_depth = _read_depth_into(src, inner, rr0, cc0, nodata, decided, fast)
    # One thread: GDAL's compression threads keep every CPU busy meanwhile, and splitting the
    # tile over threads would cost CPU time (about a third more in numpy) for no gain in wall time.
    n_valid = _compute_interior(zp, out, res, res, threads=1, count=True, fast=fast)
    return out, n_valid, any_depth


def write_geometric_tiled(src_path, out_path, values: str = "auto", crs=None, tile: int = 1024,
                          overwrite: bool = False, progress: bool = True,
                          compress: str | None = "deflate", band: int | None = None) -> dict:
    """Compute the geometric features of a raster file tile by tile and stream them to a GeoTIFF.

    Each ``tile`` x ``tile`` block is read with a one-cell halo through rasterio windows, its
    features are computed and written to a float32 GeoTIFF with one band per feature (band
    descriptions = :data:`NAMES`), so memory stays at a few tiles whatever the raster's size.
    The next tile is read and computed on a worker thread while GDAL compresses and writes the
    previous one (numpy and GDAL release the GIL), and the source's SHA-256 is hashed alongside;
    the tile is computed on one thread (the CPUs are compressing meanwhile) into arrays reused
    from tile to tile, with the compiled passes where :func:`.compiled.use_for` says they pay.
    The layout and compression are those of :func:`~auvmission.terrain.features.raster.gtiff_options`:
    tiled, band-interleaved, ``compress="deflate"`` (default) at level 1 with no predictor and
    GDAL compressing on all CPUs, ``"zstd"``, ``"lzw"``, or ``None`` for uncompressed. The output
    is written atomically and equals
    ``geometric_features(Bathymetry.open(src_path, values, crs)).save(out_path)`` cell for cell
    (bit for bit, whatever the compression).

    ``band``: the band to read (None: the only one), as for ``Bathymetry.open``; a raster of
    several bands, one given a band, or one whose values may lie beyond the deepest ocean or the
    highest land (dropped as nodata there) is loaded whole.

    Rasters that must be transformed as a whole (a geographic CRS, which is reprojected to UTM;
    south-up or east-to-west grids, which are flipped) are loaded with ``Bathymetry.open`` and
    computed in memory instead; streaming is for projected north-up rasters. Errors (missing file,
    no CRS, ...) are those of ``Bathymetry.open``.

    Returns a summary dict: path, bands, shape (rows, cols), valid_cells, streamed (bool), values
    (how the file's values were read), crs and notes (as ``Bathymetry.notes``).
    """
    import rasterio
    from affine import Affine
    from rasterio.errors import RasterioIOError
    from rasterio.windows import Window
    from tqdm import tqdm

    if tile < 16:
        raise FeatureError(f"tile size {tile} is too small; use at least 16 cells")
    compress = check_compress(compress)
    src_path = Path(src_path)
    check_output(out_path, overwrite)
    whole = True
    src = None
    if src_path.is_file():
        try:
            src = rasterio.open(src_path)
        except RasterioIOError:
            src = None
    if src is not None:
        with src:
            # several bands (or a chosen one): Bathymetry.open picks or refuses the band
            whole = src.count != 1 or band is not None or _needs_whole_load(src)

    def whole_load():
        bathy = Bathymetry.open(src_path, values=values, crs=crs, band=band)
        fr = geometric_features(bathy)
        fr.save(out_path, overwrite=overwrite, compress=compress)
        return {"path": str(out_path), "bands": list(NAMES), "shape": fr.shape,
                "valid_cells": int(fr.valid.sum()), "streamed": False, "values": bathy.values,
                "crs": bathy.crs_string, "notes": list(bathy.notes)}

    if whole:
        return whole_load()

    if values not in ("auto", "elevation", "depth"):
        raise InputError(f"--values must be auto, elevation or depth, not {values!r}")
    # A worker reads the next window of the scan, then reads and computes the tile after the one
    # being written; the other hashes the source meanwhile. Each job on ``src`` starts only after
    # the previous one has finished, so ``src`` is never used by two threads at once (and the
    # pool is shut down, waiting for its jobs, before ``src`` is closed).
    with rasterio.open(src_path) as src, ThreadPoolExecutor(max_workers=2) as pool:
        rows, cols = src.height, src.width
        t = src.transform
        res = float(abs(t.a))
        transform = Affine(t.a, 0.0, t.c, 0.0, -res, t.f)  # as Bathymetry.open: square cells
        out_crs = parse_crs(src.crs.to_wkt())
        unit = out_crs.axis_info[0].unit_name if out_crs.axis_info else "metre"
        if unit not in ("metre", "meter", "m"):
            raise BathymetryError(
                f"{src_path}: the CRS's unit is {unit!r}; reproject to a metric CRS (e.g. UTM) first"
            )
        nodata = src.nodatavals[0]
        fast = compiled.use_for(rows * cols)
        decided, notes = _decide_values_streaming(src, nodata, values, tile, src_path, pool,
                                                  fast)
        if decided is None:
            # values beyond the deepest ocean or the highest land (an undeclared nodata
            # value): read whole, where they are dropped and said once
            return whole_load()
        sha_job = pool.submit(sha256_file, src_path)  # needed at the end only
        n_valid = 0
        any_depth = False
        with atomic_path(out_path, overwrite) as tmp:
            with rasterio.open(
                tmp, "w", driver="GTiff", width=cols, height=rows, count=len(NAMES),
                dtype="float32", crs=out_crs.to_wkt(), transform=transform,
                nodata=float("nan"), **gtiff_options(rows, cols, compress),
            ) as dst:
                wins = list(_windows(rows, cols, tile))

                buffers = _TileBuffers()

                def job(win):
                    return _tile_job(src, win, rows, cols, nodata, decided, res, buffers, fast)

                done = _prefetched(pool, job, wins)
                for (r0, c0, h, w), (out, n, found) in zip(
                        tqdm(wins, desc="features", unit="tile", disable=not progress,
                             leave=False), done):
                    n_valid += n
                    any_depth = any_depth or found
                    dst.write(out, window=Window(c0, r0, w, h))
                if not any_depth:
                    raise BathymetryError(
                        f"{src_path}: no cell is below sea level after reading the values as "
                        f"{decided}s; check --values"
                    )
                for i, name in enumerate(NAMES, start=1):
                    dst.set_band_description(i, name)
                dst.update_tags(kind=KIND, source_sha256=sha_job.result())
    return {"path": str(out_path), "bands": list(NAMES), "shape": (rows, cols),
            "valid_cells": n_valid, "streamed": True, "values": decided,
            "crs": crs_to_string(out_crs), "notes": notes}
