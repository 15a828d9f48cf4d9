"""The seafloor within a radius of points: the drift corridor's shallowest and deepest seafloor,
and whether the seafloor is known everywhere in it.

A vehicle whose position is uncertain by ``r`` may really be anywhere within ``r`` of its track,
so the seafloor it must clear is the shallowest within ``r`` and the seafloor must be surveyed
(no nodata, not off the raster) everywhere within ``r``. Two ways to ask:

* :class:`Corridor` (the planners, and the depths the mission commands): rolling minimum and
  maximum filters of the depth grid and an erosion of its valid cells, each computed once per
  radius *band* (a whole number of cells, square windows) and looked up at the cell containing a
  point. The window of band ``b`` around the containing cell covers every cell the exact bound
  below needs, so it is never less cautious.
* :func:`exact_extremes` (the validator): for each point, the cell centres within
  ``r + sqrt(2) x cell`` of it. The bilinear surface anywhere in the disk of radius ``r`` lies
  between the values of the four centres around that place, all within that distance, so the
  minimum and maximum over those centres bound the seafloor in the disk, and the disk's
  seafloor is known when they all are.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

_SQRT2 = math.sqrt(2.0)
#: Bands whose filtered rasters are kept (17 bytes a cell each): the drift radius grows along a
#: mission, so its legs ask for one band after another, and a long budget would otherwise keep
#: a copy of the raster per band.
CACHED_BANDS = 8


def band_of(r_m, cell_m):
    """Half-width (cells) of the square window that covers the exact bound of radius ``r_m``
    around any point of the containing cell: ``r / cell + sqrt(2)`` plus the point's offset from
    the cell's centre (at most ``sqrt(2) / 2``)."""
    r = np.maximum(np.asarray(r_m, dtype=float), 0.0)
    return np.ceil(r / float(cell_m) + 1.5 * _SQRT2 - 1e-9).astype(np.int64)


class Corridor:
    """Band-filtered seafloor of one bathymetry (see the module notes)."""

    def __init__(self, bathymetry):
        self.bathymetry = bathymetry
        self.cell = float(bathymetry.cell_size)
        self._bands = {}

    def _filters(self, b: int):
        """(shallowest, deepest, known) rasters for band ``b``, cached."""
        # a window wider than the raster's shorter side fits around no cell: nothing is known
        # within it, as within any wider one, so all those bands share one set of rasters
        b = min(int(b), (min(self.bathymetry.rows, self.bathymetry.cols) + 1) // 2)
        f = self._bands.get(b)
        if f is None:
            depth = self.bathymetry.depth
            valid = np.isfinite(depth)
            size = 2 * b + 1
            shallow = ndimage.minimum_filter(np.where(valid, depth, np.inf), size=size,
                                             mode="constant", cval=np.inf)
            deep = ndimage.maximum_filter(np.where(valid, depth, -np.inf), size=size,
                                          mode="constant", cval=-np.inf)
            known = ndimage.minimum_filter(valid.astype(np.uint8), size=size, mode="constant",
                                           cval=0).astype(bool)
            f = (shallow.ravel(), deep.ravel(), known.ravel())
            if len(self._bands) >= CACHED_BANDS:  # the oldest goes: a mission's radius grows
                self._bands.pop(next(iter(self._bands)))
            self._bands[b] = f
        return f

    def extremes(self, xy, r_m):
        """``(shallowest, deepest, known)`` of the seafloor within ``r_m`` of each point (n, 2),
        ``r_m`` one radius or one per point; off the raster: unknown (NaN, NaN, False)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        _, row, col = self.bathymetry.lookup(xy[:, 0], xy[:, 1])
        return self.extremes_at(np.where(row >= 0, row * self.bathymetry.cols + col, -1), r_m)

    def extremes_at(self, flat, r_m):
        """:meth:`extremes` for points given by the flat index of their cell (-1: off)."""
        flat = np.asarray(flat, dtype=np.int64)
        n = len(flat)
        bands = np.broadcast_to(band_of(r_m, self.cell), (n,))
        shallow = np.full(n, np.nan)
        deep = np.full(n, np.nan)
        known = np.zeros(n, dtype=bool)
        on = flat >= 0
        for b in np.unique(bands[on]):
            sel = on & (bands == b)
            s, d, k = self._filters(int(b))
            i = flat[sel]
            known[sel] = k[i]
            shallow[sel] = np.where(k[i], s[i], np.nan)
            deep[sel] = np.where(k[i], d[i], np.nan)
        return shallow, deep, known


def exact_extremes(bathymetry, xy, r_m):
    """``(shallowest, deepest, known)`` of the seafloor within ``r_m`` of each point, from the
    cell centres within ``r + sqrt(2) x cell`` (see the module notes); ``r_m`` one per point."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    r = np.broadcast_to(np.asarray(r_m, dtype=float), (len(xy),))
    cell = float(bathymetry.cell_size)
    reach = r + _SQRT2 * cell
    x0, y0, x1, y1 = bathymetry.bounds
    # the window of cells around the points, padded by the largest reach
    pad = float(reach.max()) if len(reach) else 0.0
    lo = np.maximum(np.floor(((xy.min(axis=0) - pad) - [x0, y0]) / cell).astype(int), 0)
    hi = np.minimum(np.ceil(((xy.max(axis=0) + pad) - [x0, y0]) / cell).astype(int),
                    [bathymetry.cols, bathymetry.rows])
    shallow = np.full(len(xy), np.nan)
    deep = np.full(len(xy), np.nan)
    known = np.zeros(len(xy), dtype=bool)
    if (hi <= lo).any():
        return shallow, deep, known
    # rows count from the north: column index from x, row index from y
    cols = np.arange(lo[0], hi[0])
    rows = np.arange(bathymetry.rows - hi[1], bathymetry.rows - lo[1])
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    cx, cy = bathymetry.rc_to_xy(rr.ravel(), cc.ravel())
    vals = bathymetry.depth[rr.ravel(), cc.ravel()]
    tree = cKDTree(np.column_stack([cx, cy]))
    # the disk may reach beyond the raster: then it holds unknown seafloor
    inside = ((xy[:, 0] - reach >= x0) & (xy[:, 0] + reach <= x1)
              & (xy[:, 1] - reach >= y0) & (xy[:, 1] + reach <= y1))
    for i, idx in enumerate(tree.query_ball_point(xy, reach)):
        v = vals[idx]
        if not inside[i] or not len(v) or not np.isfinite(v).all():
            continue
        known[i] = True
        shallow[i], deep[i] = float(v.min()), float(v.max())
    return shallow, deep, known
