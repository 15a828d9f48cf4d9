"""Per-cell masks that accept most legs without looking up the seafloor under them.

A leg check (:mod:`auvmission.motion.constraints`) samples the leg every half cell, looks up the
bilinear depth at every sample, checks each sample's state (area, bathymetry, depth limits, the
drift corridor), the zones and the slope between samples. Over most of a site none of that can
fail, and which cells those are does not depend on the leg. :class:`CellMasks` marks, for one
:class:`~auvmission.motion.constraints.Constraints` and one drift band, the cells where *every* check
on a sample certainly passes; a leg whose samples all lie in marked cells is valid, and only the
others go through the full check (which alone gives the reason of a failure). Each mark is a
sufficient condition, so the answers are the full check's:

* **States.** A cell is *clear* when it is valid and its depth lies within the vehicle's limits.
  The bilinear depth anywhere in a cell lies between the four centres around the point, all in
  the cell's 3 x 3 neighbourhood, so a cell whose neighbourhood is clear has valid, in-range
  depth everywhere; the drift corridor of band ``b`` is exactly the clear test over the
  ``(2b + 1)``-square window (:class:`auvmission.motion.corridor.Corridor`), which contains the 3 x 3
  one. So: clear cells eroded by that window (3 x 3 without drift), within the area mask.
* **Slopes.** Inside the square between four centres the bilinear surface's partial derivatives
  lie between those along the square's two edges in each axis, so its gradient is at most
  ``G = hypot(max |dz/dx|, max |dz/dy|)`` over the edges. A finite difference between two
  samples is the mean directional derivative over the segment between them, so it is at most
  the largest ``G`` of the squares that segment crosses (on a turn arc, the mean over the arc
  between them, bounded the same way). Samples lie at most half a cell apart, so from a sample
  in cell ``C`` (centres at whole numbers, ``C`` spanning ``C +- 0.5``) the way to the next
  sample stays within ``C +- 1`` on each axis and crosses only squares ``C - 2 ... C + 1``
  (square ``s`` lies between centres ``s`` and ``s + 1``): a cell is slope-safe when the largest
  ``G`` of those 4 x 4 squares is within both incline limits, and a leg all of whose samples lie
  in slope-safe cells passes over any baseline (the way between the ends of a baseline is the
  chain of the ways between its samples).
* **Zones.** The full check looks at the exact geometry only when the rasterised clearance at
  some sample, less ``1.5 x cell + spacing / 2``, is under the margin plus the leg's drift
  radius; a cell whose rasterised clearance passes that test for the largest radius of the band
  never triggers it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from .corridor import band_of

_SQRT2 = math.sqrt(2.0)
def band_radius_max(band: int, cell_m: float) -> float:
    """The largest drift radius whose band (:func:`auvmission.motion.corridor.band_of`) is ``band``."""
    return max((band - 1.5 * _SQRT2) * cell_m, 0.0) + 1e-6


class CellMasks:
    """The masks of one constraints object (see the module notes), built on first use."""

    def __init__(self, cons):
        b = cons.bathymetry
        t = b.transform
        self._setup(cons, b.rows, b.cols, (float(t.c), float(t.a), float(t.f), float(t.e)))

    def _setup(self, cons, rows, cols, tf):
        self.cons = cons
        self.rows, self.cols = rows, cols
        self._tf = tf
        #: what depends only on the bathymetry and the depth limits (shared with the masks of
        #: constraints derived for other incline limits, see :meth:`share_from`)
        self._clear = {}
        self._drift = {}
        self._gradient = []
        self._slope_ok = None
        self._slot = np.full(0, -1, dtype=np.int64)
        self._stack = np.zeros(0, dtype=np.uint8)

    def __getstate__(self):
        # the masks are rebuilt on demand (a pickled problem travels light)
        return {"cons": self.cons, "rows": self.rows, "cols": self.cols, "tf": self._tf}

    def __setstate__(self, state):
        # ``cons`` may not be restored yet (the two refer to each other): no use of it here
        self._setup(state["cons"], state["rows"], state["cols"], state["tf"])

    # ------------------------------------------------------------------ the masks
    def clear(self, exact: bool = False) -> np.ndarray:
        """(rows, cols) bool: valid cells whose depth is within the vehicle's limits; with
        ``exact`` at the constraints' own tolerance, else a little inside it (so that rounding
        in the bilinear weights cannot matter to what the masks vouch for)."""
        c = self.cons
        key = bool(exact)
        got = self._clear.get(key)
        if got is None:
            depth = c.bathymetry.depth
            tol = 1e-9 if exact else 1e-9 - 1e-7
            with np.errstate(invalid="ignore"):
                got = np.isfinite(depth) & (depth >= c.min_seafloor_depth_m - tol) & \
                    (depth <= c.max_seafloor_depth_m + tol)
            self._clear[key] = got
        return got

    def drift_ok(self, band: int, exact: bool = False) -> np.ndarray:
        """Flat bool: the cell's ``(2 band + 1)``-square window is clear: with ``exact`` the
        corridor test itself (:class:`auvmission.motion.corridor.Corridor`'s known, shallowest and
        deepest against the limits), else a little stricter at the limits."""
        # bands beyond band_cap() are all False, as the cap's (one array for all of them)
        band = min(int(band), self.band_cap())
        key = (band, bool(exact))
        m = self._drift.get(key)
        if m is None:
            m = ndimage.minimum_filter(self.clear(exact).view(np.uint8), size=2 * band + 1,
                                       mode="constant", cval=0).astype(bool).ravel()
            # only the exact test is asked for again (the state checks); the other one goes
            # into the band's flags once, so it is not kept (a byte a cell a band)
            if exact:
                self._drift[key] = m
        return m

    def _window(self, per_square, worst):
        """Per cell, the ``worst`` (np.maximum or np.minimum) of ``per_square`` (squares
        between centres, (rows - 1, cols - 1), NaN where a corner is invalid) over the squares
        ``C - 2 ... C + 1`` on each axis; squares off the raster or invalid count as the
        worst possible (+-inf)."""
        bad = np.inf if worst is np.maximum else -np.inf
        pad = np.full((self.rows + 3, self.cols + 3), bad)
        pad[2:-2, 2:-2] = np.where(np.isfinite(per_square), per_square, bad)
        r4 = worst(worst(pad[:-3], pad[1:-2]), worst(pad[2:-1], pad[3:]))
        return worst(worst(r4[:, :-3], r4[:, 1:-2]), worst(r4[:, 2:-1], r4[:, 3:]))

    def slope_ok(self) -> np.ndarray:
        """(rows, cols) bool: no finite difference from a sample in the cell can break the
        incline limits (see the module notes)."""
        if self._slope_ok is None:
            limit = min(self.cons.max_rise, self.cons.max_descent) * (1.0 - 1e-9)
            self._slope_ok = self.gradient_bound() <= limit
        return self._slope_ok

    def gradient_bound(self) -> np.ndarray:
        """(rows, cols): the largest ``G`` over the squares a slope check from the cell may
        cross (inf near invalid cells and the edge)."""
        if not self._gradient:
            depth = self.cons.bathymetry.depth
            _, a, _, e = self._tf
            with np.errstate(invalid="ignore"):
                # the largest partial derivatives over each square lie on its edges (NaN where
                # a corner is invalid: np.maximum keeps it)
                gx = np.maximum(np.abs(depth[:-1, 1:] - depth[:-1, :-1]),
                                np.abs(depth[1:, 1:] - depth[1:, :-1])) / abs(a)
                gy = np.maximum(np.abs(depth[1:, :-1] - depth[:-1, :-1]),
                                np.abs(depth[1:, 1:] - depth[:-1, 1:])) / abs(e)
                g = np.hypot(gx, gy)
            self._gradient.append(self._window(g, np.maximum))
        return self._gradient[0]

    def share_from(self, other: "CellMasks") -> None:
        """Use ``other``'s masks that do not depend on the incline limits (same bathymetry and
        depth limits)."""
        self._clear, self._drift, self._gradient = other._clear, other._drift, other._gradient

    def state_ok(self, band: int) -> np.ndarray:
        """Flat bool: every state check of a sample in the cell (area, bathymetry, depth limits,
        drift corridor, zones) passes for a leg of drift ``band`` (``band`` 1 without drift).
        Not kept: :meth:`flags` holds it, in its stack."""
        band = min(int(band), self.band_cap())
        c = self.cons
        m = self.drift_ok(band).copy()
        if c.area_mask is not None:
            m &= c.area_mask.ravel()
        if c.field is not None:
            cell = float(c.bathymetry.cell_size)
            r_max = band_radius_max(band, cell) if c.corridor is not None else 0.0
            need = c.zone_margin_m + r_max
            clr = c._zone_clearance_raster()
            m &= clr - 1.5 * cell - 0.5 * c.sample_spacing_m >= need + 1e-9
        return m

    # ------------------------------------------------------------------ lookups
    def band(self, rad):
        """Drift band of each radius (1 everywhere without drift)."""
        if self.cons.corridor is None:
            return np.ones(np.shape(rad), dtype=np.int64)
        return band_of(rad, self.cons.bathymetry.cell_size)

    def flags(self, band: int) -> np.ndarray:
        """Flat uint8 per cell: bit 0 the :meth:`state_ok` of ``band``, bit 1 :meth:`slope_ok`,
        bit 2 the exact corridor test of ``band`` (:meth:`drift_ok` with ``exact``; set
        everywhere without drift), bit 3 the area mask (set everywhere without one). Cells on
        the raster's edge are never marked in bit 0 (the erosion). Built once per band, into
        the stack (:meth:`_slots`), and not kept apart from it."""
        c = self.cons
        f = self.state_ok(band).view(np.uint8) | (self.slope_ok().ravel().view(np.uint8) << 1)
        if c.corridor is not None:
            f |= self.drift_ok(band, exact=True).view(np.uint8) << 2
        else:
            f |= 4
        if c.area_mask is not None:
            f |= c.area_mask.ravel().view(np.uint8) << 3
        else:
            f |= 8
        return f

    def frac(self, x, y):
        """Fractional (row, col) of points, cell centres at whole numbers, computed as
        :meth:`auvmission.terrain.bathymetry.Bathymetry.lookup` does (the same numbers)."""
        c0, a, f0, e = self._tf
        return (y - f0) / e - 0.5, (x - c0) / a - 0.5

    def band_cap(self) -> int:
        """The narrowest band whose window (``2 b + 1`` cells) is wider than the raster's shorter
        side: no cell's window fits in the raster, so its drift masks are empty, and so are
        those of every wider band; all of them share its flags. The stack of flags therefore
        never holds more than this many bands, however long the budget."""
        return (min(self.rows, self.cols) + 1) // 2

    def _slots(self, bands) -> np.ndarray:
        """Offset of each band's :meth:`flags` in the stack of flags of the bands seen so far
        (one lookup for legs of mixed bands); bands beyond :meth:`band_cap` share its flags."""
        top = int(bands.max())
        if top >= len(self._slot) or (self._slot[bands] < 0).any():
            if top >= len(self._slot):
                grown = np.full(max(top + 1, 2 * len(self._slot)), -1, dtype=np.int64)
                grown[:len(self._slot)] = self._slot
                self._slot = grown
            cap = self.band_cap()
            new = [int(b) for b in np.unique(np.minimum(bands, cap)) if self._slot[b] < 0]
            n = self.rows * self.cols
            base = len(self._stack) // n
            self._stack = np.concatenate([self._stack] + [self.flags(b) for b in new])
            for k, b in enumerate(new):
                self._slot[b] = (base + k) * n
            wide = np.unique(bands[bands > cap])
            if wide.size:
                self._slot[wide] = self._slot[cap]
        return self._slot[bands]

    #: the widest neighbourhood (cells) :meth:`slopes_sure_near` looks at; beyond: not sure
    NEAR_MAX_CELLS = 16

    def slopes_sure_near(self, x, y, radius_m) -> np.ndarray:
        """Bool per point: every cell within ``radius_m`` of the point (one per point; a square
        of whole cells around its own) is slope-safe (:meth:`slope_ok`), so no way that stays
        that near it (a turn arc at a corner) can break the incline limits. Off the raster, or
        wider than :data:`NEAR_MAX_CELLS`: not sure."""
        ry, rx = self.frac(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        row = np.floor(ry + 0.5).astype(np.int64)
        col = np.floor(rx + 0.5).astype(np.int64)
        cell = float(self.cons.bathymetry.cell_size)
        k = np.ceil(np.asarray(radius_m, dtype=float) / cell).astype(np.int64) + 1
        on = (row >= 0) & (row < self.rows) & (col >= 0) & (col < self.cols) & \
            (k <= self.NEAR_MAX_CELLS)
        out = np.zeros(row.shape, dtype=bool)
        for kk in np.unique(k[on]):
            sel = on & (k == kk)
            out[sel] = self._slope_ok_within(int(kk))[row[sel], col[sel]]
        return out

    def _slope_ok_within(self, k: int) -> np.ndarray:
        """(rows, cols): every cell of the (2k + 1)-square around the cell is slope-safe."""
        cache = self.__dict__.setdefault("_slope_near", {})
        if k not in cache:
            ok = self.slope_ok()
            cache[k] = ndimage.binary_erosion(ok, structure=np.ones((2 * k + 1, 2 * k + 1), bool),
                                              border_value=0)
        return cache[k]

    def legs_sure(self, ry, rx, bands):
        """``(states, slopes)``, bools per leg (rows of the fractional sample coordinates
        ``ry``, ``rx`` from :meth:`frac`, or one leg's 1-d arrays; ``bands`` one per leg):
        every sample lies in a cell where every state check passes, and where no slope check
        can fail. A sample off the raster is taken at the nearest edge cell, which is never
        marked."""
        row = np.floor(ry + 0.5)
        col = np.floor(rx + 0.5)
        np.clip(row, 0, self.rows - 1, out=row)
        np.clip(col, 0, self.cols - 1, out=col)
        row *= self.cols
        row += col
        flat = row.astype(np.int64)
        off = self._slots(np.atleast_1d(np.asarray(bands, dtype=np.int64)))
        flat += off[:, None] if flat.ndim == 2 else off[0]
        both = np.bitwise_and.reduce(self._stack[flat], axis=-1)
        return (both & 1).astype(bool), (both & 2).astype(bool)

