"""State and motion validity: what the vehicle may be asked to do over this bathymetry.

The planners' side of the rulebook (:mod:`auvmission.limits`): every reason below is the rule id
the pre-dive validator reports for the same limit, measured with the same definitions. The split
follows OMPL: *state validity*
asks whether one point is safe, *motion validity* whether a leg between two points is safe.

State validity of a point (x, y):

* inside the area (the optional ``area_mask``, a bool grid on the bathymetry's cells; a point off
  the raster is always outside) -> else ``"outside_operating_area"``;
* on valid bathymetry: the bilinear depth is finite -> else ``"seafloor_unknown"`` (land, nodata);
* seafloor depth >= ``survey_altitude_m + min_operating_depth_m`` -> else ``"shallower_than_operating"``;
* vehicle depth (seafloor depth - ``survey_altitude_m``) <= ``max_depth_m`` -> else ``"depth_beyond_rating"``;
* with a field geometry (:mod:`auvmission.motion.field`: operating area, no-go zones): a clearance of at
  least ``zone_margin_m`` (default the waypoint tolerance, which bounds how far a turn arc strays
  from its corner) plus the drift radius -> else ``"inside_no_go_zone"``;
* with navigation drift (the vehicle's ``nav_drift_pct`` and ``initial_position_error_m``): the
  seafloor within the drift radius ``r(s)`` (``s`` the distance flown from launch) is known, deep
  enough and not too deep (:class:`auvmission.motion.corridor.Corridor`) -> else ``"unsafe_within_drift"``.

Distances flown: every check takes ``along_m``, the distance flown before the point or leg (the
drift radius of a leg is the one at its end); a check that does not give it uses
``along_default_m`` (the problem sets the budget: never less cautious).

Recovery (:meth:`Constraints.set_recovery`): a search check that gives ``along_m`` also refuses a
leg after which the rest of the budget would not cover the way back to the recovery point
(``"recovery_position"``; the estimate of the way back comes from checked legs,
:class:`auvmission.motion.routing.Router`). Probes (``leg_codes``) and reports (``path_valid``)
do not apply it: a complete path ending at recovery needs no reserve.

Motion validity of a leg p0 -> p1 flown after arriving at p0 with heading ``heading_in``, checked
in this order (the first failure is the reason counted):

1. the end p1 is state-valid (cheapest, rejects most candidates);
2. the leg is no longer than ``max_leg_length_m`` -> else ``"leg_too_long"``;
3. the heading change at p0 is possible -> else ``"turn"``. Headings are **compass bearings in
   radians: 0 = north, pi/2 = east, clockwise** (``atan2(dx, dy)``). Rule (the same turn model
   the pre-dive validator replays): a vehicle with minimum turn radius ``r`` (cruise speed / max
   turn rate) flies a heading change ``a`` at a waypoint on an arc of radius ``r`` inscribed in
   the corner. The arc starts ``r tan(a/2)`` before the waypoint, which must fit in half the leg
   (``L``), and passes ``r (1/cos(a/2) - 1)`` from the waypoint, which must be within the
   vehicle's waypoint tolerance ``t``. So ``a <= 2 min(atan(L / 2r), acos(r / (r + t)))``.
   No heading (the first leg) means no turn check;
4. samples along the leg every ``sample_spacing_m`` (default and maximum: half a cell), both ends
   included, are all state-valid (the first failing sample's reason is counted); the leg keeps
   its clearance from the zones and the area's boundary along its whole length (a rasterised
   clearance as a pre-filter; shapely's exact distance wherever it could fail);
5. along-track rise and descent. The vehicle follows the terrain at the survey altitude, so its
   depth profile is the seafloor depth minus the survey altitude and its slope is the seafloor's
   slope along the leg. Bilinear interpolation makes the slope between adjacent sub-cell samples
   jump at cell edges, so the slope is taken as a finite difference over the rulebook's baseline
   of :data:`~auvmission.limits.INCLINE_BASELINE_CELLS` cells, the validator's own
   (:func:`~auvmission.limits.baseline_steps` samples; the whole leg when it is shorter).
   A leg entered on a heading it turns from is flown on the turn arc at its start, as the
   validator replays it: a finished path's check (:meth:`Constraints.path_valid`, and
   ``leg_codes(..., arcs=True)``) checks the arc and the first baseline of the leg after it
   too (:meth:`Constraints._with_turn_arcs`). The search leaves the arcs out (they would halve
   its speed and rarely matter); every plan's finished path is checked with them and, where an
   arc fails, cut before it and finished again (:func:`auvmission.planners.base.plan`).
   A rise (depth decreasing) steeper than ``incline_margin * max_rise_pct / 100`` -> ``"rise_too_steep"``;
   a descent steeper than ``incline_margin * max_descent_pct / 100`` -> ``"descent_too_steep"``. Plans keep
   ``1 - incline_margin`` (default 10 %, :data:`INCLINE_MARGIN`) of the vehicle's limits in hand:
   the vehicle cuts each corner on its turn arc, which shortens the along-track distance over
   the same change of depth, and the pre-dive replay samples the track more finely.

Rejections are counted by reason in :attr:`Constraints.rejections` (a ``collections.Counter``) so a
planner can say why it found nothing: the checks that search (``motion_valid``,
``motion_valid_many``, ``legs_valid``) count what they reject; ``leg_codes`` and ``path_valid``
(probes and reports) do not, and a planner that probes counts what it decides is a rejection
with :meth:`Constraints.count`. :meth:`Constraints.tally` gives the rejections counted during a
block (one plan). Constraints derived with :meth:`Constraints.with_incline_margin` count into the
same Counter.
"""

from __future__ import annotations

import contextlib
import math
from collections import Counter

import numpy as np

from . import kernels
from .corridor import Corridor
from ..core.errors import InputError
from ..limits import (ENERGY_MARGIN, INCLINE_MARGIN, REASONS, baseline_steps, incline_baseline_m,
                      launch_allowed_m)
from ..limits import sample_spacing_m as rulebook_spacing_m
from .field import Drift
from .legs import angle_diff, heading_of, incoming_headings, n_steps
from .prefilter import CellMasks
from ..vehicle.energy import path_energy
from ..vehicle.profile import VehicleProfile, load_vehicle

__all__ = ["Constraints", "INCLINE_MARGIN", "REASONS", "angle_diff", "heading_of"]

_OK = 0
# reason codes 1..n: ``REASONS[code - 1]`` is the rule id of :data:`auvmission.limits.LIMITS`
(_OUT, _NOB, _SHALLOW, _DEEP, _LONG, _TURN, _RISE, _DESC, _ZONE, _DRIFT,
 _NO_WAY_BACK) = range(1, len(REASONS) + 1)
_REASON_OF = np.array([None, *REASONS], dtype=object)

_EPS = 1e-9
_MAX_CHUNK_SAMPLES = 400_000  # samples held at once when checking many legs
_FRACTIONS = {}


def _fractions(n: int) -> np.ndarray:
    """``arange(n) / (n - 1)``, cached (read-only): the sample positions along a leg."""
    t = _FRACTIONS.get(n)
    if t is None:
        t = np.arange(n) / (n - 1)
        t.flags.writeable = False
        if len(_FRACTIONS) < 4096:
            _FRACTIONS[n] = t
    return t


def turn_corners(p0s, p1s, h_in, radius_m):
    """Each leg's corner at its start, entered on compass heading ``h_in``: ``(length, heading
    out, signed heading change (+ clockwise), tangent)``, the tangent ``r tan(a/2)`` being how
    far before and after the corner the arc of radius ``radius_m`` runs."""
    d = p1s - p0s
    length = np.hypot(d[:, 0], d[:, 1])
    h_out = np.arctan2(d[:, 0], d[:, 1])
    delta = np.mod(h_out - h_in + np.pi, 2.0 * np.pi) - np.pi
    tangent = float(radius_m) * np.tan(np.minimum(np.abs(delta) / 2.0, np.pi / 2 - 1e-6))
    return length, h_out, delta, tangent


def turn_arc_samples(p0s, p1s, h_in, radius_m, extra_m, spacing_m):
    """Samples of the way a vehicle flies into each leg ``p0s[i] -> p1s[i]`` entered on compass
    heading ``h_in[i]``: the arc of radius ``radius_m`` inscribed in the corner at ``p0s[i]``
    (from ``r tan(a/2)`` before it on the incoming heading to as far along the leg; the
    validator's replay flies the same arc), then ``extra_m`` of the leg after it (less where the
    leg is shorter). Each row is sampled on its own in equal steps of at most ``spacing_m``,
    padded with its end. Returns ``(x, y, length, n_samples, t)``: (n, m) positions, each row's
    length along the way and sample count, and its fractions ``t`` (n, m) of the length."""
    length, h_out, delta, tangent = turn_corners(p0s, p1s, h_in, radius_m)
    r = float(radius_m)
    arc = r * np.abs(delta)
    total = arc + np.minimum(float(extra_m), np.maximum(length - tangent, 0.0))
    n_samp = np.minimum(n_steps(total, spacing_m), 4096) + 1
    m = int(n_samp.max())
    i = np.arange(m)[None, :]
    last = (n_samp - 1)[:, None]
    t = np.minimum(i, last) / last
    along = t * total[:, None]
    on_arc = along < arc[:, None]
    sign = np.sign(delta)[:, None]
    # compass headings: unit (sin h, cos h), its right-hand normal (cos h, -sin h); the arc
    # starts `tangent` before the corner on the incoming heading, its centre r to the side the
    # vehicle turns to
    ax = p0s[:, 0] - tangent * np.sin(h_in)
    ay = p0s[:, 1] - tangent * np.cos(h_in)
    cx = ax[:, None] + sign * r * np.cos(h_in)[:, None]
    cy = ay[:, None] - sign * r * np.sin(h_in)[:, None]
    phi = h_in[:, None] + sign * np.minimum(along, arc[:, None]) / r
    bx = p0s[:, 0] + tangent * np.sin(h_out)
    by = p0s[:, 1] + tangent * np.cos(h_out)
    beyond = np.maximum(along - arc[:, None], 0.0)
    x = np.where(on_arc, cx - sign * r * np.cos(phi), bx[:, None] + beyond * np.sin(h_out)[:, None])
    y = np.where(on_arc, cy + sign * r * np.sin(phi), by[:, None] + beyond * np.cos(h_out)[:, None])
    return x, y, total, n_samp, t


class Constraints:
    """Validity checks of points and legs for one vehicle over one bathymetry.

    Parameters
    ----------
    bathymetry : Bathymetry
    vehicle : VehicleProfile or a profile name / path
    area_mask : bool array (rows, cols) on the bathymetry grid, optional; False cells are outside.
    sample_spacing_m : spacing of the samples along a leg, at most half a cell (the default).
    tide_m : (LOW, HIGH) water levels (m above the raster's datum) the seafloor depth limits
        hold over (the shallowest at LOW, the deepest at HIGH); None: at the datum.
    """

    def __init__(self, bathymetry, vehicle, area_mask=None, sample_spacing_m=None,
                 incline_margin: float | None = None, field=None, drift=None,
                 zone_margin_m: float | None = None, along_default_m: float | None = None,
                 tide_m=None):
        self.bathymetry = bathymetry
        self.vehicle = vehicle if isinstance(vehicle, VehicleProfile) else load_vehicle(vehicle)
        cell = float(bathymetry.cell_size)
        half = cell / 2.0
        if sample_spacing_m is None:
            spacing = half
        else:
            spacing = float(sample_spacing_m)
            if not (spacing > 0 and math.isfinite(spacing)):
                raise InputError(f"sample_spacing_m must be a positive number, not {sample_spacing_m!r}")
            if spacing > half * (1 + 1e-9):
                raise InputError(
                    f"sample_spacing_m = {spacing:g} m is coarser than half a cell ({half:g} m); "
                    "give a smaller spacing or leave it unset"
                )
        self.sample_spacing_m = spacing
        #: the samples of the turn arcs: the validator's replay spacing (1 m or half a cell)
        self.arc_spacing_m = min(spacing, rulebook_spacing_m(cell))
        #: the rise and descent baseline, the validator's own (limits.incline_baseline_m)
        self.slope_window_m = incline_baseline_m(cell)
        if area_mask is not None:
            area_mask = np.asarray(area_mask)
            if area_mask.shape != tuple(bathymetry.shape):
                raise InputError(
                    f"area mask has shape {area_mask.shape} but the bathymetry grid is "
                    f"{tuple(bathymetry.shape)}; build the mask on the same grid"
                )
            area_mask = area_mask.astype(bool)
        self.area_mask = area_mask
        v = self.vehicle
        #: (LOW, HIGH) water levels (m above the raster's datum) the depth limits hold over: a
        #: raster depth d is d + L below the surface, the shallowest checked at LOW, the deepest
        #: at HIGH; None: the raster's depths are below the surface
        self.tide_m = None if tide_m is None else (float(tide_m[0]), float(tide_m[1]))
        low, high = self.tide_m or (0.0, 0.0)
        self.min_seafloor_depth_m = v.survey_altitude_m + v.min_operating_depth_m - low
        self.max_seafloor_depth_m = v.max_depth_m + v.survey_altitude_m - high
        self.min_turn_radius_m = v.min_turn_radius_m
        #: the sharpest corner whose turn arc passes within the waypoint tolerance
        self.max_turn_tolerance_rad = 2.0 * math.acos(
            self.min_turn_radius_m / (self.min_turn_radius_m + v.waypoint_tolerance_m))
        m = INCLINE_MARGIN if incline_margin is None else float(incline_margin)
        if not 0 < m <= 1:
            raise InputError(f"incline_margin {m} must be in (0, 1]")
        self.incline_margin = m
        self.max_rise = m * v.max_rise_pct / 100.0
        self.max_descent = m * v.max_descent_pct / 100.0
        self.max_leg_length_m = v.max_leg_length_m
        self.rejections: Counter = Counter()
        #: when set (see :meth:`recording`), every leg that passes is appended to it
        self._passed = None
        #: the operating area and no-go zones (None: none)
        self.field = None if field is None or field.empty else field
        #: the navigation drift whose corridor the seafloor checks cover
        self.drift = Drift.of(v) if drift is None else drift
        self.corridor = None if self.drift.none else Corridor(bathymetry)
        self.zone_margin_m = float(v.waypoint_tolerance_m if zone_margin_m is None
                                   else zone_margin_m)
        self.along_default_m = float(along_default_m or 0.0)
        self._zone_raster = None
        #: per-cell masks that accept most legs before the full check (:mod:`.prefilter`)
        self.masks = CellMasks(self)
        #: (to_go(xy) -> metres, budget_m) of the recovery reserve, or None
        self.recovery = None

    # ------------------------------------------------------------------ internals
    def max_turn_rad(self, length_m):
        """Largest heading change (radians) allowed at the start of a leg of ``length_m``: the
        rulebook's :func:`~auvmission.limits.turn_limit_rad`, vectorised, with the outgoing leg
        (a search knows only the outgoing leg; the validator also holds the turn to the leg before it, its warning ``turn``)."""
        r = self.min_turn_radius_m
        fit = 2.0 * np.arctan(np.asarray(length_m, dtype=float) / (2.0 * r))
        return np.minimum(fit, self.max_turn_tolerance_rad)

    def rejection_summary(self) -> str:
        """``"rise_too_steep 12, turn 3"``: the counts so far, most frequent first ("none" when empty)."""
        if not self.rejections:
            return "none"
        return ", ".join(f"{k} {n}" for k, n in self.rejections.most_common())

    def reset_rejections(self):
        self.rejections.clear()

    def count(self, rejected):
        """Count rejections: reason codes (0 = valid, not counted) or reason names (None = valid,
        not counted), one per rejected leg."""
        if isinstance(rejected, np.ndarray) and rejected.dtype.kind in "iu":
            bad = rejected[rejected != _OK]
            if bad.size:
                vals, counts = np.unique(bad, return_counts=True)
                for v, n in zip(vals, counts):
                    self.rejections[REASONS[int(v) - 1]] += int(n)
            return
        for r in rejected:
            if r is not None:
                self.rejections[r] += 1

    @contextlib.contextmanager
    def tally(self):
        """``with constraints.tally() as rej:``: ``rej`` (a Counter) holds the rejections counted
        inside the block, by this object and by the constraints derived from it."""
        before = Counter(self.rejections)
        rej = Counter()
        try:
            yield rej
        finally:
            rej.update(self.rejections - before)

    @contextlib.contextmanager
    def recording(self):
        """``with constraints.recording() as passed:``: every leg that passes a check inside the
        block is appended to ``passed`` as ``(p0 (n, 2), p1 (n, 2), heading_in (n,))`` arrays
        (the incoming heading NaN where the turn was not checked). For tests: which legs of a
        planner's path the constraints actually checked."""
        previous = self._passed
        self._passed = []
        try:
            yield self._passed
        finally:
            self._passed = previous

    def with_incline_margin(self, margin: float) -> "Constraints":
        """The same checks with another ``incline_margin`` (never looser than this one's), counting
        rejections into this object's Counter and recording into its record."""
        margin = min(float(margin), self.incline_margin)
        if margin == self.incline_margin:
            return self
        derived = self.__dict__.setdefault("_derived", {})
        other = derived.get(margin)
        if other is not None:  # one per margin: its masks are built once
            other.recovery = self.recovery
            return other
        other = Constraints(self.bathymetry, self.vehicle, area_mask=self.area_mask,
                            sample_spacing_m=self.sample_spacing_m, incline_margin=margin,
                            field=self.field, drift=self.drift, zone_margin_m=self.zone_margin_m,
                            along_default_m=self.along_default_m, tide_m=self.tide_m)
        other.corridor = self.corridor  # share the band filters
        other.masks.share_from(self.masks)
        other._zone_raster = self._zone_raster
        other.recovery = self.recovery
        other.rejections = self.rejections
        other._parent = self
        derived[margin] = other
        return other

    def _record(self, p0s, p1s, h_in, ok):
        root = getattr(self, "_parent", self)
        if root._passed is not None and np.any(ok):
            root._passed.append((np.array(p0s[ok], dtype=float), np.array(p1s[ok], dtype=float),
                                 np.array(h_in[ok], dtype=float)))

    def set_recovery(self, to_go, budget_m: float) -> None:
        """Refuse, in search checks with a distance flown, legs that leave too little of
        ``budget_m`` for ``to_go(end)`` metres of way back (see the module notes)."""
        self.recovery = (to_go, float(budget_m))

    def _no_way_back(self, ends, flown) -> np.ndarray:
        """Whether the way back from each end, after ``flown`` metres, overruns the budget."""
        to_go, budget = self.recovery
        return flown + to_go(ends) > budget + _EPS

    def radius(self, along_m):
        """Drift radius (m) after ``along_m`` metres flown (``along_default_m`` for None)."""
        return self.drift.radius(self.along_default_m if along_m is None else along_m)

    def _zone_clearance_raster(self):
        if self._zone_raster is None:
            self._zone_raster = self.field.clearance_raster(self.bathymetry).ravel()
        return self._zone_raster

    def _state_codes(self, x, y, radius=None, zones=True, cells=False):
        """Reason code per point (0 = valid) and the bilinear seafloor depth; any array shape
        (and, with ``cells``, the flat index of each point's cell, -1 off the raster).

        ``radius`` (scalar or one per point): the drift radius there; None skips the corridor
        and zone checks (the plain state checks only). ``zones=False`` leaves the zones to the
        caller (a leg is checked against them as a whole)."""
        x = np.asarray(x, dtype=float)
        depth, r, c = self.bathymetry.lookup(x, y)
        inside = r >= 0  # off the raster the depth is NaN: seafloor_unknown
        if self.area_mask is not None:
            inside &= self.area_mask[np.maximum(r, 0), np.maximum(c, 0)]
        # the first failing condition wins: outside, no bathymetry, too shallow, too deep, ...
        codes = np.zeros(depth.shape, dtype=np.int8)
        if radius is not None:
            ok = inside & np.isfinite(depth)
            rad = np.broadcast_to(np.asarray(radius, dtype=float).ravel(), depth.shape) \
                if np.ndim(radius) else np.full(depth.shape, float(radius))
            flat = r * self.bathymetry.cols + c
            if self.corridor is not None and ok.any():
                # the corridor test (known, shallowest and deepest within the drift radius
                # against the limits) is an erosion of the clear cells, one per radius band
                i = np.flatnonzero(ok)
                bands = self.masks.band(rad[i])
                bad = np.empty(len(i), dtype=bool)
                for b in np.unique(bands):
                    sel = bands == b
                    bad[sel] = ~self.masks.drift_ok(int(b), exact=True)[flat[i[sel]]]
                codes[i[bad]] = _DRIFT
            if zones and self.field is not None and ok.any():
                codes[self._zone_bad(x.ravel(), np.ravel(y), flat, rad, ok)] = _ZONE
        codes[depth > self.max_seafloor_depth_m + _EPS] = _DEEP
        codes[depth < self.min_seafloor_depth_m - _EPS] = _SHALLOW
        codes[np.isnan(depth)] = _NOB
        if self.area_mask is not None:
            codes[(r >= 0) & ~inside] = _OUT
        if cells:
            flat = np.where(r >= 0, r * self.bathymetry.cols + c, -1)
            return codes.reshape(x.shape), depth.reshape(x.shape), flat.reshape(x.shape)
        return codes.reshape(x.shape), depth.reshape(x.shape)

    def _zone_bad(self, x, y, flat, rad, ok):
        """Points (among ``ok``) closer to a zone or the area's boundary than the margin plus
        their drift radius: the raster pre-filter, then the exact clearance where needed."""
        need = self.zone_margin_m + rad
        rc = self._zone_clearance_raster()[np.where(ok, flat, 0)]
        maybe = ok & (rc - 1.5 * self.bathymetry.cell_size < need)
        bad = np.zeros(len(x), dtype=bool)
        if maybe.any():
            i = np.flatnonzero(maybe)
            bad[i] = self.field.clearance(np.column_stack([x[i], y[i]])) < need[i]
        return bad

    def _legs_in_zones(self, p0s, p1s, flat_samples, rad):
        """Legs (rows of samples ``flat_samples``) that come closer to a zone or the area's
        boundary than the margin plus their drift radius ``rad``, exactly, pre-filtered."""
        need = self.zone_margin_m + rad
        rc = self._zone_clearance_raster()[np.maximum(flat_samples, 0)]
        rc = np.where(flat_samples >= 0, rc, -np.inf).min(axis=1)
        maybe = rc - 1.5 * self.bathymetry.cell_size - 0.5 * self.sample_spacing_m < need
        bad = np.zeros(len(p0s), dtype=bool)
        if maybe.any():
            i = np.flatnonzero(maybe)
            bad[i] = self.field.leg_clearance(p0s[i], p1s[i]) < need[i]
        return bad

    def _k_samples(self, step_m):
        """Samples spanning the incline baseline for a sample step ``step_m``
        (:func:`auvmission.limits.baseline_steps`, the validator's own)."""
        return np.asarray(baseline_steps(self.slope_window_m, step_m), dtype=np.int64)

    # ------------------------------------------------------------------ states
    def state_valid(self, xy, along_m=None, nominal: bool = False) -> np.ndarray:
        """Bool (n,): whether each point is a safe place for the vehicle to be after ``along_m``
        metres flown (see the module notes); ``nominal``: the plain checks only (area mask,
        bathymetry, depth limits at the point itself; no zones, no drift corridor)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        codes, _ = self._state_codes(xy[:, 0], xy[:, 1],
                                     None if nominal else self.radius(along_m))
        return codes == _OK

    def state_reasons(self, xy, along_m=None, nominal: bool = False) -> list:
        """The reason each point is invalid (``None`` where it is valid)."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        codes, _ = self._state_codes(xy[:, 0], xy[:, 1],
                                     None if nominal else self.radius(along_m))
        return list(_REASON_OF[codes])

    # ------------------------------------------------------------------ one leg
    def leg_reason(self, p0, p1, heading_in=None, count=True, along_m=None):
        """Why the leg p0 -> p1 is invalid (a reason string), or ``None`` when it is valid.

        ``along_m``: the distance flown before the leg (for the drift radius). This is the plain
        one-leg implementation; :meth:`legs_valid` is the vectorised one and gives the same
        answers.
        """
        p0 = np.asarray(p0, dtype=float).reshape(2)
        p1 = np.asarray(p1, dtype=float).reshape(2)
        reason = self._leg_code(p0, p1, heading_in, along_m)
        if reason == _OK and along_m is not None and self.recovery is not None:
            if self._no_way_back(p1[None, :], along_m + float(np.hypot(*(p1 - p0))))[0]:
                reason = _NO_WAY_BACK
        if reason == _OK:
            if getattr(self, "_parent", self)._passed is not None:
                h = np.nan if heading_in is None else float(heading_in)
                self._record(p0[None, :], p1[None, :], np.array([h]), np.array([True]))
            return None
        if count:
            self.rejections[REASONS[reason - 1]] += 1
        return REASONS[reason - 1]

    def _leg_code(self, p0, p1, heading_in, along_m=None):
        if kernels.AVAILABLE:
            h = np.nan if heading_in is None else float(heading_in)
            a = self.along_default_m if along_m is None else float(along_m)
            code = int(kernels.usual_leg_codes(p0[None, :], p1[None, :], np.array([h]),
                                               np.array([a]), *self._kernel_args())[0])
            if code != kernels.UNDECIDED:
                return code
        dx, dy = p1[0] - p0[0], p1[1] - p0[1]
        length = float(np.hypot(dx, dy))
        rad = float(self.radius((self.along_default_m if along_m is None else along_m) + length))
        early = _OK
        if length > self.max_leg_length_m + _EPS:
            early = _LONG
        elif heading_in is not None and np.isfinite(heading_in) and length > 0:
            turn = float(angle_diff(np.arctan2(dx, dy), heading_in))
            if turn > float(self.max_turn_rad(length)) + _EPS:
                early = _TURN
        if early != _OK:  # the end still comes first
            code, _ = self._state_codes(p1[:1], p1[1:], rad)
            return int(code[0]) if code[0] != _OK else early
        n = max(math.ceil(length / self.sample_spacing_m), 1) + 1
        t = _fractions(n)
        x = p0[0] + t * dx
        y = p0[1] + t * dy
        x[-1], y[-1] = p1[0], p1[1]  # exactly the end
        masks = self.masks
        ry, rx = masks.frac(x, y)
        states_sure, slopes_sure = masks.legs_sure(ry, rx, masks.band(rad))
        if states_sure:
            if slopes_sure or length <= 0:
                return _OK
            depth = self.bathymetry.depth_within(ry, rx)
        else:
            codes, depth, flat = self._state_codes(x, y, rad, zones=False, cells=True)
            if codes[-1] != _OK:
                return int(codes[-1])
            bad = np.flatnonzero(codes != _OK)
            if bad.size:
                return int(codes[bad[0]])
            if self.field is not None and self._legs_in_zones(
                    p0[None, :], p1[None, :], flat[None, :], np.array([rad]))[0]:
                return _ZONE
            if length <= 0:
                return _OK
        s = t * length
        step = length / (n - 1)
        k = min(int(baseline_steps(self.slope_window_m, step)), n - 1)
        slope = (depth[k:] - depth[:-k]) / (s[k:] - s[:-k])
        viol = np.where(-slope > self.max_rise + _EPS, _RISE,
                        np.where(slope > self.max_descent + _EPS, _DESC, _OK))
        bad = np.flatnonzero(viol != _OK)
        return int(viol[bad[0]]) if bad.size else _OK

    def motion_valid(self, p0, p1, heading_in=None, along_m=None) -> bool:
        """Whether the leg p0 -> p1, entered with compass heading ``heading_in`` (radians, or
        ``None`` for no turn check) after ``along_m`` metres flown, is safe. A rejection is
        counted by reason."""
        return self.leg_reason(p0, p1, heading_in, along_m=along_m) is None

    # ------------------------------------------------------------------ many legs
    def motion_valid_many(self, p0, p1s, heading_in=None, return_reasons=False, count=True,
                          along_m=None):
        """Vectorised :meth:`motion_valid` for many candidate ends from one start.

        ``heading_in`` is one heading for all, ``None``, or one per candidate (NaN = no check).
        Returns a bool array (n,) (and the reasons, ``None`` where valid, when
        ``return_reasons``). Rejections are counted by reason unless ``count=False``.
        """
        p1s = np.atleast_2d(np.asarray(p1s, dtype=float))
        p0s = np.broadcast_to(np.asarray(p0, dtype=float).reshape(1, 2), p1s.shape)
        return self.legs_valid(p0s, p1s, heading_in, return_reasons=return_reasons, count=count,
                               along_m=along_m)

    def legs_valid(self, p0s, p1s, heading_in=None, return_reasons=False, count=True,
                   along_m=None):
        """Vectorised :meth:`motion_valid` for independent legs, each with its own start.

        ``p0s`` and ``p1s`` are (n, 2); ``heading_in`` is one heading, ``None``, or one per leg
        (NaN = no turn check); ``along_m`` one distance flown before every leg, or one per leg.
        Rejections are counted by reason unless ``count=False``.
        """
        codes = self.leg_codes(p0s, p1s, heading_in, along_m=along_m,
                               reserve=along_m is not None)
        if count:
            self.count(codes)
        ok = codes == _OK
        if return_reasons:
            return ok, list(_REASON_OF[codes])
        return ok

    def leg_codes(self, p0s, p1s, heading_in=None, along_m=None, reserve=False,
                  arcs=False, record=True) -> np.ndarray:
        """Reason code per leg ``p0s[i] -> p1s[i]`` (0 = valid, else ``REASONS[code - 1]``),
        vectorised; nothing is counted (a probe: the caller counts what it rejects).
        ``reserve``: also refuse legs that leave no way back (with a recovery point)."""
        p1s = np.atleast_2d(np.asarray(p1s, dtype=float))
        p0s = np.broadcast_to(np.atleast_2d(np.asarray(p0s, dtype=float)), p1s.shape)
        n = len(p1s)
        if heading_in is None:
            h_in = np.full(n, np.nan)
        else:
            h_in = np.broadcast_to(np.asarray(heading_in, dtype=float), (n,))
        if n == 0:
            return np.zeros(0, dtype=np.int8)
        along = np.broadcast_to(np.asarray(self.along_default_m if along_m is None else along_m,
                                           dtype=float), (n,))
        codes = self._check_legs(p0s, p1s, h_in, along)
        if arcs:
            codes = self._with_turn_arcs(codes, p0s, p1s, h_in)
        if reserve and self.recovery is not None:
            live = np.flatnonzero(codes == _OK)
            if live.size:
                flown = along[live] + np.hypot(*(p1s[live] - p0s[live]).T)
                codes[live[self._no_way_back(p1s[live], flown)]] = _NO_WAY_BACK
        if record and getattr(self, "_parent", self)._passed is not None:
            self._record(p0s, p1s, h_in, codes == _OK)
        return codes

    @staticmethod
    def reason_of(codes) -> list:
        """Reason names of codes (``None`` where valid)."""
        return list(_REASON_OF[np.asarray(codes)])

    def path_valid(self, waypoints, along0_m: float = 0.0, launch=None, recover=None,
                   recover_radius_m=None):
        """The planners' path check: every leg of a finished path, the heading carried over from
        the previous leg and the distance flown counted from ``along0_m`` at its first waypoint
        (the launch: 0), under the rule ids of :mod:`auvmission.limits`, the validator's own.

        Besides each leg's own checks (the search's), a finished path is held to what only the
        whole path shows: its length against the usable endurance
        (``energy_reserve``: :func:`auvmission.vehicle.energy.path_energy` with the rulebook's
        ``ENERGY_MARGIN``), and with ``launch`` / ``recover`` (projected x, y) its start
        within :func:`~auvmission.limits.launch_allowed_m` of the launch (``launch_position``) and
        its end within :meth:`~auvmission.motion.field.Drift.recovery_allowed_m` of the recovery
        point (``recovery_position``; ``recover_radius_m`` default the waypoint tolerance). A leg
        refused for its clearance is named for what it comes near: a no-go zone
        (``inside_no_go_zone``) or the operating area's boundary (``outside_operating_area``).

        Returns ``(ok, [(leg_index, rule), ...])`` listing every failure (leg ``i`` runs from
        waypoint ``i`` to ``i + 1``; a first waypoint that is itself invalid, or a start away
        from the launch, is reported as leg 0). Rejections are not counted (this is a report,
        not a search).
        """
        wp = np.asarray(waypoints, dtype=float)
        if wp.ndim != 2 or wp.shape[1] != 2:
            raise InputError(f"waypoints must be an (n, 2) array of x, y; got shape {wp.shape}")
        if len(wp) == 0:
            return False, [(0, "no_waypoints")]
        failures = []
        if launch is not None and \
                np.hypot(*(wp[0] - np.asarray(launch, dtype=float))) > launch_allowed_m(self.vehicle) + 0.01:
            failures.append((0, "launch_position"))
        if len(wp) == 1:
            codes, _ = self._state_codes(wp[:, 0], wp[:, 1], self.radius(along0_m))
            if codes[0] != _OK:
                failures.append((0, REASONS[codes[0] - 1]))
            return (not failures), failures
        d = np.diff(wp, axis=0)
        lengths = np.hypot(d[:, 0], d[:, 1])
        along = along0_m + np.concatenate([[0.0], np.cumsum(lengths)[:-1]])
        h_in = incoming_headings(wp)
        codes = self.leg_codes(wp[:-1], wp[1:], h_in, along_m=along, arcs=True)
        for i in np.flatnonzero(codes != _OK):
            rule = REASONS[int(codes[i]) - 1]
            if codes[i] == _ZONE:
                rule = self._what_is_near(wp[i], wp[i + 1], float(self.radius(along[i] + lengths[i])))
            failures.append((int(i), rule))
        total = along0_m + float(lengths.sum())
        # the dive's energy as the validator counts it, on the straight legs (the dive and the
        # surfacing from the seafloor at the ends, at the survey altitude)
        ends = self.bathymetry.depth_at(wp[[0, -1], 0], wp[[0, -1], 1]) - self.vehicle.survey_altitude_m
        turns = angle_diff(np.arctan2(d[:, 0], d[:, 1]), h_in)[1:]
        power = path_energy(self.vehicle, np.r_[along0_m, lengths], turns,
                            tuple(np.nan_to_num(ends, nan=0.0)))
        if power["margin_pct"] < 100.0 * (1.0 - ENERGY_MARGIN) - 1e-9:
            failures.append((len(lengths) - 1, "energy_reserve"))
        if recover is not None:
            tol = float(self.vehicle.waypoint_tolerance_m)
            radius = tol if recover_radius_m is None else float(recover_radius_m)
            allowed = self.drift.recovery_allowed_m(radius, total, tol)
            if np.hypot(*(wp[-1] - np.asarray(recover, dtype=float))) > allowed + 0.01:
                failures.append((len(lengths) - 1, "recovery_position"))
        failures.sort(key=lambda f: f[0])
        return (not failures), failures

    def _what_is_near(self, p0, p1, rad) -> str:
        """The rule a leg refused for its clearance (closer than the margin plus the drift
        radius ``rad`` to a zone's buffer or the area's boundary) breaks, as the validator names
        it: ``inside_no_go_zone`` / ``outside_operating_area`` where the margin itself (the
        waypoint tolerance) is not kept from a zone / the boundary, else
        ``unsafe_within_drift`` (the drift radius reaches it)."""
        f = self.field
        n = max(2, int(np.hypot(*(p1 - p0)) / self.sample_spacing_m) + 2)
        pts = np.linspace(p0, p1, n)
        if float(f.zone_clearance(pts).min()) < self.zone_margin_m:
            return "inside_no_go_zone"
        if float(f.area_clearance(pts).min()) < self.zone_margin_m:
            return "outside_operating_area"
        return "unsafe_within_drift"

    def _kernel_args(self):
        """What :func:`auvmission.motion.kernels.usual_leg_codes` needs of these constraints."""
        b, m = self.bathymetry, self.masks
        c0, a, f0, e = m._tf
        geo = (c0, a, f0, e, float(b.rows), float(b.cols), float(self.sample_spacing_m),
               float(self.slope_window_m), float(b.cell_size))
        lim = (float(self.max_leg_length_m), float(self.min_turn_radius_m),
               float(self.max_turn_tolerance_rad), float(self.max_rise), float(self.max_descent),
               float(self.min_seafloor_depth_m), float(self.max_seafloor_depth_m),
               1.0 if self.field is not None else 0.0)
        drift = (float(self.drift.initial_m), float(self.drift.rate),
                 1.0 if self.corridor is not None else 0.0)
        if not len(m._slot):  # the bands from launch to the budget's end, built once
            lo = int(m.band(self.radius(0.0)))
            hi = int(m.band(self.radius(self.along_default_m + self.max_leg_length_m)))
            m._slots(np.arange(lo, hi + 1))
        filled, bad = b._filled()
        return geo, lim, drift, filled, bad, m._stack, m._slot

    def _check_legs(self, p0s, p1s, h_in, along):
        """Reason code (0 = valid) per leg p0s[i] -> p1s[i] entered on heading h_in[i] (NaN: no
        turn check) after ``along[i]`` metres flown: the compiled kernel for the legs it can
        decide (:mod:`auvmission.motion.kernels`, the same answers), :meth:`_check_legs_numpy` for the
        rest."""
        if not kernels.AVAILABLE:
            codes = self._check_legs_numpy(p0s, p1s, h_in, along)
        else:
            codes = kernels.usual_leg_codes(p0s, p1s, h_in, along, *self._kernel_args())
            rest = np.flatnonzero(codes == kernels.UNDECIDED)
            if rest.size:
                codes[rest] = self._check_legs_numpy(p0s[rest], p1s[rest], h_in[rest],
                                                     along[rest])
        return codes

    def _with_turn_arcs(self, codes, p0s, p1s, h_in):
        """``codes`` with the rise and descent of each leg's turn arc: a leg entered on a heading
        it turns from is flown on an arc of the minimum turn radius inscribed in the corner
        (the validator's replay), over seafloor the straight legs do not cover and on a shorter
        way than the two legs' corners. The arc and the first baseline of the leg after it are
        checked as the validator measures them (the same baseline); legs the masks vouch for
        are not looked up."""
        live = np.flatnonzero((codes == _OK) & np.isfinite(h_in))
        r = float(self.min_turn_radius_m)
        if live.size == 0 or r <= 0:
            return codes
        length, _, delta, tangent = turn_corners(p0s[live], p1s[live], h_in[live], r)
        turning = (length > 0) & (np.abs(delta) > 1e-6) & (tangent < length)
        if turning.any():
            # corners in gentle terrain: every cell the arc and the baseline after it can
            # reach is slope-safe, nothing to look up
            near = self.masks.slopes_sure_near(p0s[live, 0], p0s[live, 1],
                                               tangent + self.slope_window_m)
            turning &= ~near
        if not turning.any():
            return codes
        live = live[turning]
        x, y, total, n_samp, t = turn_arc_samples(p0s[live], p1s[live], h_in[live], r,
                                                  self.slope_window_m, self.arc_spacing_m)
        m = x.shape[1]
        i = np.arange(m)[None, :]
        last = (n_samp - 1)[:, None]
        masks = self.masks
        ry, rx = masks.frac(x, y)
        _, slopes_sure = masks.legs_sure(ry, rx, np.ones(len(live), dtype=np.int64))
        look = np.flatnonzero(~slopes_sure)
        if look.size == 0:
            return codes
        depth = self.bathymetry.depth_at(x[look], y[look])
        with np.errstate(invalid="ignore"):
            vcode = self._slope_codes(depth, t[look], total[look], n_samp[look], i, last[look], m)
        codes = codes.copy() if not codes.flags.writeable else codes
        codes[live[look]] = np.where(vcode != _OK, vcode, codes[live[look]])
        return codes

    def _check_legs_numpy(self, p0s, p1s, h_in, along):
        """Reason code (0 = valid) per leg p0s[i] -> p1s[i] entered on heading h_in[i] (NaN: no
        turn check) after ``along[i]`` metres flown; all numpy, chunked over legs. The reasons
        are those of the order in the module notes (the end first); the end is looked up with
        the samples, in one pass, except for legs that fail the length or turn check (their
        samples are not needed)."""
        codes = np.zeros(len(p1s), dtype=np.int8)
        d = p1s - p0s
        lengths = np.hypot(d[:, 0], d[:, 1])
        rad = self.drift.radius(along + lengths)  # at each leg's end: the largest on it
        too_long = lengths > self.max_leg_length_m + _EPS
        with np.errstate(invalid="ignore"):
            turn = angle_diff(np.arctan2(d[:, 0], d[:, 1]), h_in)
            too_sharp = np.isfinite(h_in) & (lengths > 0) & (turn > self.max_turn_rad(lengths) + _EPS)
        stopped = too_long | too_sharp
        n_all = n_steps(lengths, self.sample_spacing_m) + 1
        if not stopped.any():
            m = int(n_all.max())
            if m * len(p1s) <= _MAX_CHUNK_SAMPLES and (n_all == m).all():
                # the usual call: every leg goes on to its samples, one block, no sorting
                return self._along(p0s, p1s, lengths, n_all, rad)
        early = np.flatnonzero(stopped)
        if early.size:
            ends, _ = self._state_codes(p1s[early, 0], p1s[early, 1], rad[early])
            codes[early] = np.where(ends != _OK, ends, np.where(too_long[early], _LONG, _TURN))
        todo = np.flatnonzero(~stopped)
        if todo.size == 0:
            return codes
        n_samp = n_all[todo]
        order = todo[np.argsort(n_samp, kind="stable")]  # similar lengths share a padded block
        n_sorted = np.sort(n_samp, kind="stable")
        start = 0
        while start < len(order):
            # grow the block while the padded size stays within the chunk budget (the padded
            # size, n_sorted[j] x (j + 1 - start), grows with j)
            padded = n_sorted[start:] * np.arange(1, len(order) - start + 1)
            stop = start + max(1, int(np.searchsorted(padded, _MAX_CHUNK_SAMPLES, side="right")))
            legs = order[start:stop]
            codes[legs] = self._along(p0s[legs], p1s[legs], lengths[legs], n_sorted[start:stop],
                                      rad[legs])
            start = stop
        return codes

    def _along(self, p0s, p1s, lengths, n_samp, rad):
        """Codes for legs that passed the length and turn checks: the end, then the samples,
        then the zones, then the slopes. Samples run from the start to exactly the end (padded
        samples repeat the end); ``rad`` is each leg's drift radius."""
        m = int(n_samp.max())
        last = (n_samp - 1)[:, None]
        i = np.arange(m)[None, :]
        d = p1s - p0s
        if (n_samp == m).all():  # legs of one sample count (the usual block): no padding
            t1 = _fractions(m)
            x = p0s[:, :1] + t1 * d[:, :1]
            y = p0s[:, 1:] + t1 * d[:, 1:]
            x[:, -1] = p1s[:, 0]
            y[:, -1] = p1s[:, 1]
            t = t1  # one row of fractions for every leg
        else:
            t = np.minimum(i, last) / last
            at_end = i >= last
            x = np.where(at_end, p1s[:, :1], p0s[:, :1] + t * d[:, :1])
            y = np.where(at_end, p1s[:, 1:], p0s[:, 1:] + t * d[:, 1:])
        # most legs lie where no check can fail: only the others are looked up, and legs whose
        # states are sure only for their slopes
        masks = self.masks
        ry, rx = masks.frac(x, y)
        states_sure, slopes_sure = masks.legs_sure(ry, rx, masks.band(rad))
        out = np.zeros(len(p0s), dtype=np.int8)
        slopes = np.flatnonzero(states_sure & ~slopes_sure)
        if slopes.size:
            depth = self.bathymetry.depth_within(ry[slopes], rx[slopes])
            out[slopes] = self._slope_codes(depth, t if t.ndim == 1 else t[slopes],
                                            lengths[slopes], n_samp[slopes], i, last[slopes], m)
        rest = np.flatnonzero(~states_sure)
        if rest.size:
            out[rest] = self._along_full(p0s[rest], p1s[rest], lengths[rest], n_samp[rest],
                                         rad[rest], x[rest], y[rest],
                                         t if t.ndim == 1 else t[rest], i, last[rest], m)
        return out

    def _along_full(self, p0s, p1s, lengths, n_samp, rad, x, y, t, i, last, m):
        """:meth:`_along` for legs whose states the masks could not accept, from their
        samples."""
        scodes, depth, flat = self._state_codes(x, y, np.repeat(rad[:, None], m, axis=1),
                                                zones=False, cells=True)
        rows = np.arange(len(p0s))
        end = scodes[rows, last[:, 0]]
        bad = scodes != _OK
        has_bad = bad.any(axis=1)
        first = np.argmax(bad, axis=1)
        out = np.where(end != _OK, end,
                       np.where(has_bad, scodes[rows, first], _OK)).astype(np.int8)
        if self.field is not None:
            live = np.flatnonzero(~has_bad)
            zone = self._legs_in_zones(p0s[live], p1s[live], flat[live], rad[live])
            out[live[zone]] = _ZONE
            has_bad[live[zone]] = True
        vcode = self._slope_codes(depth, t, lengths, n_samp, i, last, m)
        return np.where(has_bad | (end != _OK), out, vcode).astype(np.int8)

    def _slope_codes(self, depth, t, lengths, n_samp, i, last, m):
        """Rise/descent code per leg (rows of ``depth`` at the fractions ``t``) for legs whose
        samples are all valid states (others: the caller's codes win)."""
        # slopes over a baseline of about one cell
        s = t * lengths[:, None]
        k = np.minimum(self._k_samples(lengths / (n_samp - 1)), n_samp - 1)
        if (n_samp == m).all() and (k == k[0]).all() and (lengths > 0).all():
            # one length and baseline for the block (legs of one step): plain slices
            kk = int(k[0])
            dz = depth[:, kk:] - depth[:, :-kk]
            ds = s[:, kk:] - s[:, :-kk]
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = dz / ds
        else:
            j = i + k[:, None]
            pair = (j <= last) & (lengths[:, None] > 0)
            jc = np.minimum(j, m - 1)
            dz = np.take_along_axis(depth, jc, axis=1) - depth
            ds = np.take_along_axis(s, jc, axis=1) - s
            with np.errstate(divide="ignore", invalid="ignore"):
                slope = np.where(pair, dz / np.where(pair, ds, 1.0), 0.0)
        # the first violation along each leg decides its code (pairs beyond a leg's end have
        # a slope of 0 and never violate)
        with np.errstate(invalid="ignore"):
            rise = -slope > self.max_rise + _EPS
            bad = rise | (slope > self.max_descent + _EPS)
        out = np.zeros(len(depth), dtype=np.int8)
        hit = np.flatnonzero(bad.any(axis=1))
        if hit.size:
            first = np.argmax(bad[hit], axis=1)
            out[hit] = np.where(rise[hit, first], _RISE, _DESC)
        return out
