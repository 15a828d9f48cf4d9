"""Bathymetry: read any single-band GDAL raster into a north-up metric grid of depths.

Conventions (used everywhere downstream):

* ``depth`` is positive down, in metres, float64; ``NaN`` marks every invalid cell: nodata, NaN or
  ±inf in the file, land (depth <= 0, i.e. at or above sea level) and cells outside the area of
  interest.
* The grid is north-up with square cells in a projected CRS (metres). A raster in a geographic
  CRS is reprojected (bilinear) to the UTM zone of its centre, with square cells of about the same
  ground size as the original cells at the centre.
* Cell ``(row, col)`` has its centre at ``transform * (col + 0.5, row + 0.5)``; lookups at
  arbitrary points interpolate bilinearly between cell centres.
"""

from __future__ import annotations

import json
import math
import os
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from affine import Affine

from ..core.errors import BathymetryError, BathymetryWarning, InputError
from ..core.bounds import check_raster_window
from ..core.geo import (
    crs_to_string,
    from_lonlat,
    parse_crs,
    to_lonlat,
    transform_xy,
    utm_crs_for_lonlat,
)
from ..core.io import atomic_path, sha256_file
from ..motion.legs import n_steps

MIN_SIZE = 3  # a 3 x 3 window is the smallest thing any feature needs
#: The deepest and the highest a raster's value may be (m): the deepest ocean is about 10 935 m
#: (Challenger Deep), the highest land 8 849 m. Beyond them a value is an undeclared nodata
#: sentinel (-1e30, -3.4e38, 99999), read as nodata with a warning.
DEEPEST_M = 11_000.0
HIGHEST_M = 9_000.0


@dataclass
class Bathymetry:
    depth: np.ndarray
    transform: Affine
    crs: object
    source: str | None = None
    sha256: str | None = None
    values: str = "depth"
    values_reason: str = ""
    notes: list = field(default_factory=list)
    #: the CRS named for a file that has none (``--crs``), else None
    given_crs: str | None = None
    #: the band read from a raster of several (``--band``), else None (its only band)
    band: int | None = None

    def __post_init__(self):
        self.crs = parse_crs(self.crs)
        self.depth = np.asarray(self.depth, dtype=np.float64)
        if self.depth.ndim != 2:
            raise BathymetryError("bathymetry must be a 2-D grid")
        t = self.transform
        if t.b != 0 or t.d != 0:
            raise BathymetryError("rotated grids are not supported; warp it north-up first (gdalwarp)")
        if t.e >= 0:
            raise BathymetryError("grid is not north-up after loading; this is a bug in the reader")
        if abs(abs(t.a) - abs(t.e)) > 1e-6 * max(abs(t.a), abs(t.e)):
            raise BathymetryError(
                f"cells are not square ({abs(t.a):g} x {abs(t.e):g} m); resample to square cells "
                "first (gdalwarp -tr RES RES)"
            )
        if self.crs.is_geographic:
            raise BathymetryError("internal grids must be projected; use Bathymetry.open to reproject")
        bad = ~np.isfinite(self.depth) | (self.depth <= 0)
        if bad.any():
            self.depth = np.where(bad, np.nan, self.depth)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_array(cls, depth, transform, crs, values="depth", source=None, sha256=None):
        """Build from an array; ``values="elevation"`` negates it (elevations are negative down)."""
        arr = np.asarray(depth, dtype=np.float64)
        if values == "elevation":
            arr = -arr
        elif values != "depth":
            raise InputError(f"values must be 'depth' or 'elevation', not {values!r}")
        return cls(arr, Affine(*tuple(transform)[:6]), crs, source=source, sha256=sha256,
                   values=values, values_reason="given")

    @classmethod
    def open(cls, path, values: str = "auto", crs=None, area=None, band: int | None = None,
             max_cells: int | None = None) -> "Bathymetry":
        """Read ``path`` (any GDAL raster) as bathymetry. See the module docstring.

        ``band``: the band holding the depths or elevations (from 1); None: the only one (a
        raster of several bands is refused: which one is the bathymetry is not guessed).
        Values deeper than :data:`DEEPEST_M` or higher than :data:`HIGHEST_M` are read as
        nodata, with one :class:`~auvmission.core.errors.BathymetryWarning` saying how many
        and which (refused when no cell is left).
        ``max_cells``: refuse (before reading it) a raster, or an area-of-interest window, of
        more cells (:func:`auvmission.core.bounds.check_raster_window`); None: any size."""
        import rasterio
        from rasterio.errors import RasterioIOError
        from rasterio.windows import Window, from_bounds

        if values not in ("auto", "elevation", "depth"):
            raise InputError(f"--values must be auto, elevation or depth, not {values!r}")
        p = Path(path)
        if not p.exists():
            raise BathymetryError(f"{p}: no such file; check the path")
        if p.is_dir():
            raise BathymetryError(f"{p}: is a folder, not a raster file")
        try:
            with warnings.catch_warnings():
                # a raster without a geotransform is refused below, with the fix
                warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
                src = rasterio.open(p)
        except RasterioIOError as exc:
            raise BathymetryError(
                f"{p}: not a raster GDAL can read ({str(exc).splitlines()[0][:120]}); give a GeoTIFF"
            ) from None
        with src:
            band = check_band(p, src, band)
            n_bands = int(src.count)
            if src.transform.is_identity and not src.gcps[0]:
                raise BathymetryError(
                    f"{p}: the raster has no geotransform, so its cell size and position are "
                    "unknown; georeference it first (e.g. gdal_translate -a_ullr ULX ULY LRX LRY "
                    "-a_srs EPSG:...)"
                )
            src_crs = src.crs
            given_crs = None
            if src_crs is None:
                if crs is None:
                    raise BathymetryError(
                        f"{p}: the raster has no CRS; name one with --crs (e.g. --crs EPSG:32619)"
                    )
                src_crs = parse_crs(crs)
                given_crs = crs_to_string(src_crs)
            else:
                src_crs = parse_crs(src_crs.to_wkt())
            t = src.transform
            if t.b != 0 or t.d != 0:
                raise BathymetryError(
                    f"{p}: the grid is rotated; warp it north-up first (gdalwarp -t_srs ...)"
                )
            if src.width < MIN_SIZE or src.height < MIN_SIZE:
                raise BathymetryError(
                    f"{p}: {src.width} x {src.height} cells is smaller than 3 x 3; no feature can be "
                    "computed"
                )
            aoi = _parse_area(area, src_crs, p)
            window = None
            if aoi is not None:
                bx0, by0, bx1, by1 = aoi["bounds"]
                rb = src.bounds
                if bx1 <= rb.left or bx0 >= rb.right or by1 <= rb.bottom or by0 >= rb.top:
                    fix = ("are lat and lon swapped? with them exchanged it lies on the raster"
                           if _swapped_overlaps(aoi.get("lonlat"), src_crs, tuple(rb))
                           else "check its coordinates and CRS")
                    raise InputError(
                        f"{p}: the area of interest ({_fmt_bounds(aoi['bounds'])}) does not overlap "
                        f"the raster ({_fmt_bounds(tuple(rb))}); {fix}"
                    )
                w = from_bounds(bx0, by0, bx1, by1, transform=t)
                w = w.round_offsets(op="floor").round_lengths(op="ceil")
                col0, row0 = max(int(w.col_off), 0), max(int(w.row_off), 0)
                col1 = min(int(w.col_off + w.width) + 1, src.width)
                row1 = min(int(w.row_off + w.height) + 1, src.height)
                # from_bounds on a south-up grid gives negative heights; normalise.
                if t.e > 0:
                    r0, r1 = sorted((int(w.row_off), int(w.row_off + w.height)))
                    row0, row1 = max(r0, 0), min(r1 + 1, src.height)
                window = Window(col0, row0, col1 - col0, row1 - row0)
            if max_cells is not None:
                # checked on the window's size, before a cell of it is read
                if window is None:
                    check_raster_window(p, src.width, src.height, max_cells=max_cells)
                else:
                    check_raster_window(p, int(window.width), int(window.height),
                                        "the --area window", max_cells=max_cells)
            arr = src.read(band, window=window, masked=False).astype(np.float64)
            nodata = src.nodatavals[band - 1]
            wt = src.window_transform(window) if window is not None else t
            hint = metadata_hint(src, band) if values == "auto" else None
        notes = []
        invalid = ~np.isfinite(arr)
        if nodata is not None and np.isfinite(nodata):
            invalid |= arr == nodata
        elif nodata is None and np.isnan(arr).any():
            notes.append("NaN cells with no nodata value set were treated as nodata")
        arr[invalid] = np.nan
        # beyond the deepest ocean whichever way the values are read: a sentinel, dropped
        # before the values are read as depths or elevations (it would sway that choice)
        with np.errstate(invalid="ignore"):
            absurd = np.abs(arr) > DEEPEST_M
        dropped = arr[absurd]
        arr[absurd] = np.nan
        # South-up grids are flipped to north-up.
        if wt.e > 0:
            arr = arr[::-1, :]
            wt = Affine(wt.a, 0.0, wt.c, 0.0, -wt.e, wt.f + wt.e * arr.shape[0])
            notes.append("south-up grid flipped to north-up")
        if wt.a < 0:
            arr = arr[:, ::-1]
            wt = Affine(-wt.a, 0.0, wt.c + wt.a * arr.shape[1], 0.0, wt.e, wt.f)
            notes.append("east-to-west grid flipped to west-to-east")
        if not np.isfinite(arr).any():
            where = " inside the area of interest" if aoi is not None else ""
            if dropped.size:
                raise BathymetryError(
                    f"{p}: every valid cell{where} holds an implausible value "
                    f"({_value_words(dropped)}, beyond the deepest ocean, {DEEPEST_M:g} m): an "
                    "undeclared nodata value? Nothing is left to plan on; check the band "
                    "(--band) or declare the nodata value (gdal_edit.py -a_nodata VALUE)")
            raise BathymetryError(f"{p}: every cell{where} is nodata; nothing to plan on")
        decided, reason = decide_values(ValueStats().add(arr), values, hint, path=p)
        depth = -arr if decided == "elevation" else arr.copy()
        with np.errstate(invalid="ignore"):
            high = depth < -HIGHEST_M  # land higher than any mountain
        if high.any():
            dropped = np.concatenate([dropped, arr[high]])
            depth[high] = np.nan
        if dropped.size:
            what = (f"{dropped.size} cell(s) hold {_value_words(dropped)}, beyond the deepest "
                    f"ocean ({DEEPEST_M:g} m) or the highest land ({HIGHEST_M:g} m)")
            u = np.unique(dropped)
            declare = f"gdal_edit.py -a_nodata {u[0]:g} {p}" if len(u) == 1 else \
                "gdal_edit.py -a_nodata VALUE"
            if not np.isfinite(depth).any() or not (depth > 0).any():
                raise BathymetryError(
                    f"{p}: {what}, and no cell below sea level is left; check the band "
                    f"(--band) and --values, or declare the nodata value ({declare})")
            notes.append(f"{what} were read as nodata")
            warnings.warn(f"{p}: {what} (an undeclared nodata value?): read as nodata; "
                          f"declare it in the file to silence this ({declare})",
                          BathymetryWarning, stacklevel=2)
        if src_crs.is_geographic:
            depth, wt, src_crs, note = _reproject_to_utm(depth, wt, src_crs)
            notes.append(note)
        elif not src_crs.is_projected:
            raise BathymetryError(f"{p}: CRS {src_crs.name!r} is neither projected nor geographic")
        unit = src_crs.axis_info[0].unit_name if src_crs.axis_info else "metre"
        if unit not in ("metre", "meter", "m"):
            raise BathymetryError(
                f"{p}: the CRS's unit is {unit!r}; reproject to a metric CRS (e.g. UTM) first"
            )
        if abs(abs(wt.a) - abs(wt.e)) > 1e-3 * abs(wt.a):
            raise BathymetryError(
                f"{p}: cells are not square ({abs(wt.a):g} x {abs(wt.e):g}); resample to square "
                "cells first (gdalwarp -tr RES RES)"
            )
        wt = Affine(wt.a, 0.0, wt.c, 0.0, -abs(wt.a), wt.f)
        if depth.shape[0] < MIN_SIZE or depth.shape[1] < MIN_SIZE:
            raise BathymetryError(
                f"{p}: the area of interest holds only {depth.shape[1]} x {depth.shape[0]} cells; "
                "it must span at least 3 x 3"
            )
        bathy = cls(depth, wt, src_crs, source=str(p), sha256=sha256_file(p), values=decided,
                    values_reason=reason, notes=notes, given_crs=given_crs,
                    band=None if n_bands == 1 else band)
        if aoi is not None and aoi.get("geometry_lonlat") is not None:
            bathy._mask_outside(aoi["geometry_lonlat"])
        if not bathy.valid.any():
            raise BathymetryError(
                f"{p}: no cell is below sea level after reading the values as {decided}s; "
                "check --values"
            )
        return bathy

    # ------------------------------------------------------------------ derived properties
    @property
    def shape(self):
        return self.depth.shape

    @property
    def rows(self) -> int:
        return self.depth.shape[0]

    @property
    def cols(self) -> int:
        return self.depth.shape[1]

    @property
    def cell_size(self) -> float:
        return float(abs(self.transform.a))

    @property
    def res(self):
        return (float(abs(self.transform.a)), float(abs(self.transform.e)))

    @property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.depth)

    @property
    def valid_fraction(self) -> float:
        return float(self.valid.mean())

    @property
    def bounds(self):
        t = self.transform
        x0, y1 = t.c, t.f
        x1, y0 = t.c + t.a * self.cols, t.f + t.e * self.rows
        return (float(x0), float(y0), float(x1), float(y1))

    @property
    def crs_string(self) -> str:
        return crs_to_string(self.crs)

    def depth_range(self):
        d = self.depth[self.valid]
        return float(d.min()), float(d.max())

    # ------------------------------------------------------------------ lookups
    def xy_to_rc(self, x, y):
        """Fractional (row, col) with cell centres at integers."""
        t = self.transform
        col = (np.asarray(x, dtype=float) - t.c) / t.a - 0.5
        row = (np.asarray(y, dtype=float) - t.f) / t.e - 0.5
        return row, col

    def rc_to_xy(self, row, col):
        t = self.transform
        x = t.c + (np.asarray(col, dtype=float) + 0.5) * t.a
        y = t.f + (np.asarray(row, dtype=float) + 0.5) * t.e
        return x, y

    def cell_index(self, x, y):
        """Integer (row, col) of the cell containing each point; -1 for both when outside."""
        row, col = self.xy_to_rc(x, y)
        r = np.floor(row + 0.5).astype(np.int64)
        c = np.floor(col + 0.5).astype(np.int64)
        out = (r < 0) | (r >= self.rows) | (c < 0) | (c >= self.cols)
        r = np.where(out, -1, r)
        c = np.where(out, -1, c)
        return r, c

    def _filled(self):
        """(depth with invalid cells as 0, flat; invalid mask, flat), cached per depth array."""
        cache = self.__dict__.get("_lookup_cache")
        if cache is None or cache[0] is not self.depth:
            bad = ~np.isfinite(self.depth)
            cache = (self.depth, np.where(bad, 0.0, self.depth).ravel(), bad.ravel())
            self.__dict__["_lookup_cache"] = cache
        return cache[1], cache[2]

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_lookup_cache", None)  # rebuilt on demand; not worth pickling
        return state

    def lookup(self, x, y):
        """Bilinear depth at points and the (row, col) of the cell containing each, in one pass:
        ``(depth, row, col)`` as :meth:`depth_at` and :meth:`cell_index` give them (1-d arrays;
        a row and column of -1 off the raster). Written for few numpy calls: the planners call
        it for every leg they check."""
        t = self.transform
        nr, nc = self.rows, self.cols
        # fractional (row, col) with cell centres at integers, both in one (2, n) array
        rc = np.stack([np.ravel(np.asarray(y, dtype=float)), np.ravel(np.asarray(x, dtype=float))])
        rc -= np.array([[t.f], [t.c]])
        rc /= np.array([[t.e], [t.a]])
        rc -= 0.5
        hi = np.array([[nr - 1.0], [nc - 1.0]])
        # the containing cell
        cell = np.floor(rc + 0.5)
        off = ~((cell >= 0) & (cell <= hi)).all(axis=0)
        cell[:, off] = -1
        cell = cell.astype(np.int64)
        # bilinear between the four centres around each point (fmax/fmin send NaN to 0)
        eps = 1e-9
        inside = ((rc >= -eps) & (rc <= hi + eps)).all(axis=0)
        c = np.fmin(np.fmax(rc, 0.0), hi)
        c0 = np.minimum(np.floor(c), hi - 1.0)
        f = c - c0
        g = 1 - f
        w = np.stack([g[0] * g[1], g[0] * f[1], f[0] * g[1], f[0] * f[1]])
        i00 = (c0[0] * nc + c0[1]).astype(np.int64)
        idx = i00 + np.array([[0], [1], [nc], [nc + 1]])
        filled, bad = self._filled()
        # A weight of exactly zero must not let an invalid neighbour poison an exact lookup.
        use = w > 1e-12
        wz = np.where(use, w, 0.0) * filled[idx]
        out = ((wz[0] + wz[1]) + wz[2]) + wz[3]
        invalid = ~inside | (use & bad[idx]).any(axis=0)
        out[invalid] = np.nan
        return out, cell[0], cell[1]

    def depth_within(self, ry, rx):
        """:meth:`lookup`'s bilinear depth, the same numbers, at fractional (row, col)
        coordinates (cell centres at whole numbers, as :meth:`lookup` computes them) of points
        known to lie inside the raster with valid cells around them (e.g. where
        :class:`auvmission.motion.prefilter.CellMasks` vouches for the states): no validity checks."""
        nr, nc = self.rows, self.cols
        ry = np.fmin(np.fmax(ry, 0.0), nr - 1.0)
        rx = np.fmin(np.fmax(rx, 0.0), nc - 1.0)
        r0 = np.minimum(np.floor(ry), nr - 2.0)
        c0 = np.minimum(np.floor(rx), nc - 2.0)
        fr, fc = ry - r0, rx - c0
        gr, gc = 1 - fr, 1 - fc
        i00 = (r0 * nc + c0).astype(np.int64)
        filled, _ = self._filled()
        out = np.zeros(ry.shape)
        for w, k in ((gr * gc, 0), (gr * fc, 1), (fr * gc, nc), (fr * fc, nc + 1)):
            # a weight of exactly zero leaves its neighbour out, as lookup does
            out += np.where(w > 1e-12, w, 0.0) * filled[i00 + k]
        return out

    def depth_at(self, x, y):
        """Bilinear depth between cell centres; NaN outside or next to an invalid cell."""
        scalar = np.ndim(x) == 0 and np.ndim(y) == 0
        out = self.lookup(x, y)[0]
        return float(out[0]) if scalar else out.reshape(np.broadcast(np.asarray(x),
                                                                     np.asarray(y)).shape)

    def valid_at(self, x, y):
        return np.isfinite(self.depth_at(x, y))

    def sample_segment(self, p0, p1, spacing: float | None = None):
        """Points every ``spacing`` metres (default: the cell size) from p0 to p1, both included.

        Returns ``(xy (n, 2), s_along (n,), depth (n,))``.
        """
        p0 = np.asarray(p0, dtype=float)
        p1 = np.asarray(p1, dtype=float)
        spacing = float(spacing or self.cell_size)
        if spacing <= 0:
            raise InputError("sampling spacing must be positive")
        length = float(np.hypot(*(p1 - p0)))
        n = int(n_steps(length, spacing)) + 1
        s = np.linspace(0.0, length, n)
        frac = s / length if length > 0 else np.zeros(n)
        xy = p0[None, :] + frac[:, None] * (p1 - p0)[None, :]
        return xy, s, self.depth_at(xy[:, 0], xy[:, 1])

    def random_valid_xy(self, n: int, rng) -> np.ndarray:
        """``n`` points, each uniformly inside a random valid cell."""
        rng = np.random.default_rng(rng)
        idx = np.flatnonzero(self.valid.ravel())
        pick = idx[rng.integers(0, idx.size, size=n)]
        r, c = np.divmod(pick, self.cols)
        x, y = self.rc_to_xy(r + rng.uniform(-0.5, 0.5, n), c + rng.uniform(-0.5, 0.5, n))
        return np.column_stack([x, y])

    def lonlat_to_xy(self, lon, lat):
        return from_lonlat(self.crs, lon, lat)

    def xy_to_lonlat(self, x, y):
        return to_lonlat(self.crs, x, y)

    # ------------------------------------------------------------------ output
    def save(self, path, overwrite: bool = False, as_elevation: bool = True) -> Path:
        """Write a float32 GeoTIFF (elevations, negative down, by default), nodata -9999."""
        import rasterio

        data = -self.depth if as_elevation else self.depth
        data = np.where(np.isfinite(data), data, -9999.0).astype(np.float32)
        with atomic_path(path, overwrite) as tmp:
            with rasterio.open(
                tmp, "w", driver="GTiff", width=self.cols, height=self.rows, count=1,
                dtype="float32", crs=self.crs.to_wkt(), transform=self.transform, nodata=-9999.0,
                tiled=True, blockxsize=256, blockysize=256, compress="deflate",
            ) as dst:
                dst.write(data, 1)
        return Path(path)

    def _mask_outside(self, geometry_lonlat: dict):
        """Invalidate cells whose centres lie outside a lon/lat (Multi)Polygon."""
        from rasterio.features import geometry_mask

        polys = _project_polygon(geometry_lonlat, self.crs)
        geom = {"type": "MultiPolygon",
                "coordinates": [[ring.tolist() for ring in poly] for poly in polys]}
        outside = geometry_mask([geom], out_shape=self.shape, transform=self.transform,
                                invert=False)
        if outside.all():
            raise InputError("the area-of-interest polygon covers no cell of the raster")
        self.depth = np.where(outside, np.nan, self.depth)
        self.notes.append(f"{int(outside.sum())} cells outside the area polygon masked")


# ---------------------------------------------------------------------- helpers
def check_band(path, src, band):
    """The band of the open raster ``src`` to read as bathymetry: ``band`` when it exists,
    else the only one; a BathymetryError naming the bands (and their descriptions) when a
    raster of several is given no --band, or the one given does not exist."""
    n = int(src.count)

    def listed():
        desc = [d for d in (src.descriptions or ()) if d]
        if not desc:
            return f"{n} bands"
        return f"{n} bands (" + ", ".join(f"{i}: {d or '?'}" for i, d in
                                          enumerate(src.descriptions, start=1)) + ")"

    if band is None:
        if n > 1:
            raise BathymetryError(
                f"{path}: has {listed()}; which one holds the depths or elevations is not "
                f"guessed: give --band N (1 to {n})")
        return 1
    if isinstance(band, bool) or not isinstance(band, (int, np.integer)) or not 1 <= band <= n:
        raise BathymetryError(f"{path}: has {listed() if n > 1 else '1 band'}; --band {band} "
                              f"does not exist: give --band 1{f' to {n}' if n > 1 else ''}")
    return int(band)


def _value_words(v) -> str:
    """``-1e+30`` or ``values -1e+30 .. 1e+30`` for the implausible values ``v``."""
    u = np.unique(v)
    if len(u) == 1:
        return f"{u[0]:g}"
    if len(u) <= 3:
        return "values " + ", ".join(f"{x:g}" for x in u)
    return f"values {u.min():g} .. {u.max():g}"


def _fmt_bounds(b):
    return ", ".join(f"{v:.6g}" for v in b)


#: Drying heights (the negative values of a depth grid: seafloor that dries at low tide) stay
#: within the tidal range, which is nowhere more than about 16 m. Negative values beyond this
#: cannot be drying heights, so a grid holding many of them is not a depth grid.
DRYING_MAX_M = 20.0
#: A sign held by at most this share of the valid values is "essentially absent".
SIGN_MINOR_SHARE = 0.05
#: Of the negative values, at least this share must lie below -DRYING_MAX_M for them to be taken
#: as seafloor below sea level (elevations) rather than drying heights.
DEEP_NEGATIVE_SHARE = 0.10

_DEPTH_WORDS = re.compile(r"\b(depths?|soundings?)\b", re.IGNORECASE)
_ELEV_WORDS = re.compile(r"\b(elevations?|heights?|altitudes?|topo(graphy)?|dem)\b", re.IGNORECASE)
_POSITIVE = re.compile(r"\bpositive[\s_=:]*(up|down)\b", re.IGNORECASE)


@dataclass
class ValueStats:
    """Counts of the valid values that decide how a raster's numbers are read (accumulated
    over the whole raster, or tile by tile for a streamed one)."""

    n_valid: int = 0
    n_negative: int = 0  # values < 0
    n_deep_negative: int = 0  # values < -DRYING_MAX_M
    min_value: float = math.inf
    max_value: float = -math.inf

    def add(self, values) -> "ValueStats":
        """Count the finite ones of ``values``."""
        v = np.asarray(values, dtype=np.float64)
        return self.add_finite(v[np.isfinite(v)])

    def add_finite(self, values: np.ndarray) -> "ValueStats":
        """:meth:`add` for an array of finite values (any float or integer dtype; compared in
        its own dtype, which is exact for the thresholds here), without a float64 copy."""
        v = np.asarray(values).ravel()
        if v.size:
            self.n_valid += int(v.size)
            self.n_negative += int(np.count_nonzero(v < 0))
            self.n_deep_negative += int(np.count_nonzero(v < -DRYING_MAX_M))
            self.min_value = min(self.min_value, float(v.min()))
            self.max_value = max(self.max_value, float(v.max()))
        return self

    def merge(self, other: "ValueStats") -> "ValueStats":
        """Add the counts of ``other`` (another part of the same raster) to these."""
        self.n_valid += other.n_valid
        self.n_negative += other.n_negative
        self.n_deep_negative += other.n_deep_negative
        self.min_value = min(self.min_value, other.min_value)
        self.max_value = max(self.max_value, other.max_value)
        return self

    @property
    def negative_share(self) -> float:
        return self.n_negative / self.n_valid if self.n_valid else 0.0


def metadata_hint(src, band: int = 1):
    """What a raster's own metadata says its values are: ``(hint, evidence)``.

    ``hint`` is ``"depth"``, ``"elevation"``, ``"conflict"`` (the metadata says both) or None
    (it says nothing). Evidence, in order: the BAG driver (BAG grids are always elevations,
    positive up); a ``positive=up|down`` attribute (CF conventions); words in the band's
    description, the band's and the dataset's metadata (depth / sounding against elevation /
    height / altitude / topography / DEM).
    """
    if getattr(src, "driver", None) == "BAG":
        return "elevation", "the file is a BAG grid (BAG elevations are positive up)"
    texts = []
    try:
        desc = src.descriptions[band - 1]
    except (IndexError, TypeError):
        desc = None
    if desc:
        texts.append(("band description", str(desc)))
    for where, tags in (("band metadata", src.tags(band)), ("metadata", src.tags())):
        for k, v in (tags or {}).items():
            if str(k).upper().startswith(("TIFFTAG_DATETIME", "AREA_OR_POINT")):
                continue
            texts.append((where, f"{k}={v}"))
    try:
        unit = src.units[band - 1]
    except (IndexError, TypeError):
        unit = None
    if unit:
        texts.append(("band unit", str(unit)))
    found = {}
    for where, text in texts:
        m = _POSITIVE.search(text)
        if m:
            kind = "depth" if m.group(1).lower() == "down" else "elevation"
            found.setdefault(kind, f"{where} says {text.strip()[:60]!r}")
    if len(found) == 1:
        (kind, why), = found.items()
        return kind, why
    if not found:
        for where, text in texts:
            if _DEPTH_WORDS.search(text):
                found.setdefault("depth", f"{where} {text.strip()[:60]!r} names depths")
            if _ELEV_WORDS.search(text):
                found.setdefault("elevation", f"{where} {text.strip()[:60]!r} names elevations")
    if len(found) == 1:
        (kind, why), = found.items()
        return kind, why
    if len(found) > 1:
        return "conflict", "; ".join(found.values())
    return None, ""


def _ask_for_values(path, why):
    return BathymetryError(
        f"{path}: cannot tell whether the values are depths or elevations ({why}); say which "
        "with --values depth (positive down) or --values elevation (negative below sea level)"
    )


def decide_values(stats: ValueStats, values: str, hint=None, path="raster"):
    """How to read a raster's numbers: ``(decided, reason)``, or a BathymetryError asking for
    ``--values`` when the evidence is weak or contradictory. Never a guess: a plan over land
    because the sign was guessed is the failure this guards against.

    ``values`` other than ``auto`` is obeyed. Otherwise the file's metadata (``hint``: the
    ``(hint, evidence)`` pair of :func:`metadata_hint`, or None) decides, unless the numbers plainly contradict it; without metadata
    the numbers decide:

    * (almost) all values negative (at least 95 %): elevations, seafloor below sea level;
    * (almost) no negative values (at most 5 %, none of them deeper than
      :data:`DRYING_MAX_M`, so they can be drying heights): depths, positive down;
    * both signs in substantial shares, and the negative values reaching well below any drying
      height (at least 10 % of them below -20 m): elevations of a topo-bathy grid (land
      positive), as GEBCO, ETOPO, CUDEM and BAG are;
    * anything else (a few negative values too deep to be drying heights; both signs but the
      negative values all shallow, as in a depth grid with wide drying banks or an elevation
      grid of a shallow coast): ambiguous, so ``--values`` must say.
    """
    if values != "auto":
        return values, f"read as {values}s as requested"
    hint, evidence = hint if hint else (None, "")
    neg = stats.negative_share
    pct_neg, pct_pos = 100.0 * neg, 100.0 * (1.0 - neg)
    deep_of_neg = stats.n_deep_negative / stats.n_negative if stats.n_negative else 0.0
    if hint == "conflict":
        raise _ask_for_values(path, f"its metadata says both: {evidence}")
    if hint == "depth":
        if neg >= 1.0 - SIGN_MINOR_SHARE:
            raise _ask_for_values(path, f"its metadata says depths ({evidence}) but "
                                        f"{pct_neg:.1f} % of the values are negative")
        return "depth", f"{evidence}: depths, positive down ({pct_pos:.1f} % of values positive)"
    if hint == "elevation":
        if stats.n_negative == 0:
            raise _ask_for_values(path, f"its metadata says elevations ({evidence}) but no value "
                                        "is below sea level")
        return "elevation", (f"{evidence}: elevations, negative below sea level "
                             f"({pct_neg:.1f} % of values negative)")
    if neg >= 1.0 - SIGN_MINOR_SHARE:
        return "elevation", (f"{pct_neg:.1f} % of valid values are negative, so they are "
                             "elevations (negative below sea level)")
    if neg <= SIGN_MINOR_SHARE and stats.n_deep_negative == 0:
        extra = ""
        if stats.n_negative:
            extra = (f"; the {pct_neg:.1f} % negative values reach only {stats.min_value:.1f} m, "
                     "like drying heights")
        return "depth", (f"{pct_pos:.1f} % of valid values are positive, so they are depths "
                         f"(positive down){extra}")
    if neg > SIGN_MINOR_SHARE and deep_of_neg >= DEEP_NEGATIVE_SHARE:
        return "elevation", (
            f"{pct_pos:.1f} % of valid values are above and {pct_neg:.1f} % below 0, and the "
            f"negative ones reach {stats.min_value:.1f} m, far below any drying height: a "
            "topo-bathy grid of elevations (land positive, seafloor negative)")
    if neg <= SIGN_MINOR_SHARE:
        why = (f"{pct_pos:.1f} % of the values are positive, which says depths, but "
               f"{stats.n_deep_negative} value(s) reach {stats.min_value:.1f} m, deeper than "
               "any drying height, as in an elevation grid that is mostly land")
    else:
        why = (f"{pct_pos:.1f} % of the values are positive and {pct_neg:.1f} % negative, the "
               f"negative ones no deeper than {stats.min_value:.1f} m: depths with drying "
               "heights, or elevations of a shallow coast")
    raise _ask_for_values(path, why)


def _parse_area(area, src_crs, path):
    """Normalise an area of interest to bounds (and a polygon) in the raster's CRS."""
    if area is None:
        return None
    if isinstance(area, str):
        text = area.strip()
        if text.lower().startswith("lonlat:"):
            vals = _floats(text[7:], path)
            return _lonlat_bbox(vals, src_crs)
        if os.path.exists(text) or text.lower().endswith((".geojson", ".json")):
            return _geojson_area(text, src_crs)
        return {"bounds": _check_bbox(_floats(text, path)), "geometry_lonlat": None}
    if isinstance(area, dict):
        if "bbox_lonlat" in area:
            return _lonlat_bbox(area["bbox_lonlat"], src_crs)
        return _geojson_area(area, src_crs)
    if isinstance(area, (list, tuple)) and len(area) == 4:
        return {"bounds": _check_bbox([float(v) for v in area]), "geometry_lonlat": None}
    raise InputError("area must be 'xmin,ymin,xmax,ymax', 'lonlat:W,S,E,N' or a GeoJSON polygon")


def _floats(text, path):
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",")]
    except ValueError:
        raise InputError(f"area {text!r}: expected four numbers 'xmin,ymin,xmax,ymax'") from None
    if len(vals) != 4:
        raise InputError(f"area {text!r}: expected four numbers 'xmin,ymin,xmax,ymax'")
    return vals


def _check_bbox(vals):
    x0, y0, x1, y1 = vals
    if not (x1 > x0 and y1 > y0):
        raise InputError(f"area {vals}: need xmin < xmax and ymin < ymax")
    return (x0, y0, x1, y1)


def _lonlat_bbox(vals, src_crs):
    w, s, e, n = _check_bbox([float(v) for v in vals])
    if not (-180 <= w <= 180 and -180 <= e <= 180 and -90 <= s <= 90 and -90 <= n <= 90):
        raise InputError(f"area lonlat:{w},{s},{e},{n}: not valid longitudes/latitudes")
    ring = [(w, s), (e, s), (e, n), (w, n), (w, s)]
    return _polygon_area({"type": "Polygon", "coordinates": [ring]}, src_crs, keep_polygon=False)


def _geojson_area(source, src_crs):
    if isinstance(source, dict):
        obj = source
    else:
        p = Path(source)
        if not p.exists():
            raise InputError(f"{p}: area file not found")
        try:
            obj = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"{p}: not valid GeoJSON ({exc})") from None
    geoms = []

    def collect(o):
        kind = o.get("type") if isinstance(o, dict) else None
        if kind == "FeatureCollection":
            for f in o.get("features", []):
                collect(f)
        elif kind == "Feature":
            collect(o.get("geometry") or {})
        elif kind in ("Polygon", "MultiPolygon"):
            geoms.append(o)
        elif kind is not None:
            raise InputError(f"area GeoJSON holds a {kind}; only Polygon or MultiPolygon areas work")

    collect(obj)
    if not geoms:
        raise InputError("area GeoJSON holds no Polygon or MultiPolygon")
    polys = []
    for g in geoms:
        polys.extend(g["coordinates"] if g["type"] == "MultiPolygon" else [g["coordinates"]])
    return _polygon_area({"type": "MultiPolygon", "coordinates": polys}, src_crs, keep_polygon=True)


def _project_polygon(geom, crs):
    """Project a lon/lat (Multi)Polygon into ``crs``, densifying edges so they stay faithful."""
    polys = geom["coordinates"] if geom["type"] == "MultiPolygon" else [geom["coordinates"]]
    out = []
    for poly in polys:
        rings = []
        for ring in poly:
            pts = np.asarray(ring, dtype=float)[:, :2]
            if pts.shape[0] < 4:
                raise InputError("area polygon ring has fewer than 4 positions")
            t = np.linspace(0, 1, 21)[1:, None]
            dense = np.vstack([pts[0:1]] + [a + t * (b - a) for a, b in zip(pts[:-1], pts[1:])])
            if crs.is_geographic:
                x, y = dense[:, 0], dense[:, 1]
            else:
                x, y = from_lonlat(crs, dense[:, 0], dense[:, 1])
            rings.append(np.column_stack([x, y]))
        out.append(rings)
    return out


def _polygon_area(geom, src_crs, keep_polygon):
    """Bounds of a lon/lat polygon in the raster's CRS (and the polygon, to mask with later)."""
    rings = [r for poly in _project_polygon(geom, src_crs) for r in poly]
    pts = np.vstack(rings)
    if not np.isfinite(pts).all():
        raise InputError("the area polygon cannot be projected into the raster's CRS")
    bounds = (float(pts[:, 0].min()), float(pts[:, 1].min()),
              float(pts[:, 0].max()), float(pts[:, 1].max()))
    polys = geom["coordinates"] if geom["type"] == "MultiPolygon" else [geom["coordinates"]]
    lonlat = np.vstack([np.asarray(ring, dtype=float)[:, :2] for poly in polys for ring in poly])
    return {"bounds": bounds, "geometry_lonlat": geom if keep_polygon else None,
            "lonlat": lonlat}


def _swapped_overlaps(lonlat, crs, bounds) -> bool:
    """Whether lon/lat vertices (n, 2), each with its latitude and longitude exchanged, would
    reach into ``bounds`` (left, bottom, right, top in ``crs``): the usual cause of an area
    nowhere near the raster."""
    if lonlat is None or not len(lonlat) or not (np.abs(lonlat[:, 0]) <= 90).all():
        return False
    with np.errstate(invalid="ignore"):
        x, y = from_lonlat(crs, lonlat[:, 1], lonlat[:, 0])
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        return False
    left, bottom, right, top = bounds
    return bool(x.min() < right and x.max() > left and y.min() < top and y.max() > bottom)


def _ground_cell_size(t: Affine, crs, shape):
    """Ground size (m) of a geographic cell at the raster's centre."""
    from pyproj import Geod

    geod = Geod(ellps="WGS84")
    rows, cols = shape
    lon = t.c + t.a * cols / 2
    lat = t.f + t.e * rows / 2
    _, _, dx = geod.inv(lon, lat, lon + t.a, lat)
    _, _, dy = geod.inv(lon, lat, lon, lat + t.e)
    return lon, lat, abs(dx), abs(dy)


def _reproject_to_utm(depth, t, src_crs):
    from rasterio.crs import CRS as RioCRS
    from rasterio.warp import Resampling, reproject

    rows, cols = depth.shape
    lon, lat, dx, dy = _ground_cell_size(t, src_crs, depth.shape)
    dst_crs = utm_crs_for_lonlat(lon, lat)
    res = float(np.sqrt(dx * dy))
    # Destination grid: the envelope of the source corners, snapped to the resolution.
    lons = np.array([t.c, t.c + t.a * cols, t.c, t.c + t.a * cols])
    lats = np.array([t.f, t.f, t.f + t.e * rows, t.f + t.e * rows])
    edge = np.linspace(0, 1, 50)
    lons = np.concatenate([lons, t.c + t.a * cols * edge, t.c + t.a * cols * edge,
                           np.full(50, t.c), np.full(50, t.c + t.a * cols)])
    lats = np.concatenate([lats, np.full(50, t.f), np.full(50, t.f + t.e * rows),
                           t.f + t.e * rows * edge, t.f + t.e * rows * edge])
    x, y = transform_xy(src_crs, dst_crs, lons, lats)
    x0 = math.floor(x.min() / res) * res
    y1 = math.ceil(y.max() / res) * res
    ncols = int(math.ceil((x.max() - x0) / res))
    nrows = int(math.ceil((y1 - y.min()) / res))
    dst_t = Affine(res, 0.0, x0, 0.0, -res, y1)
    out = np.full((nrows, ncols), np.nan, dtype=np.float64)
    src = np.where(np.isfinite(depth), depth, np.nan)
    reproject(
        source=src, destination=out, src_transform=t, src_crs=RioCRS.from_wkt(src_crs.to_wkt()),
        dst_transform=dst_t, dst_crs=RioCRS.from_wkt(dst_crs.to_wkt()), src_nodata=np.nan,
        dst_nodata=np.nan, resampling=Resampling.bilinear,
    )
    note = (f"reprojected from {src_crs.name} to {crs_to_string(dst_crs)} "
            f"({dst_crs.name}) with {res:.3f} m square cells")
    return out, dst_t, dst_crs, note
