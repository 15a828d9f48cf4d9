"""Mission: the waypoints a vehicle flies, with a vertical mode and value, speed and tolerance.

A :class:`Mission` sits between a :class:`~auvmission.planners.plan.SurveyPlan` (where to go, in plan
coordinates) and a dive file (what one vehicle's software loads). Every waypoint holds WGS 84
lat/lon *and* projected x/y (metres, in ``Mission.crs``).

Conventions
-----------
- The vertical mode, value, speed and kind of a waypoint describe the leg that **ends** at it:
  the vehicle flies towards waypoint ``k`` in ``waypoints[k].mode`` at ``waypoints[k].speed_m_s``.
- ``mode`` is ``"depth"`` (``depth_m`` metres below the surface, positive down), ``"altitude"``
  (``altitude_m`` metres above the seabed) or ``"surface"`` (``depth_m == 0``). The value of the
  other mode is ``None``.
- ``kind``: ``"start"`` (at the surface above the first underwater waypoint; the vehicle starts
  its dive there), ``"transit"`` (reached by a go-to, such as the descent to the first waypoint),
  ``"survey"`` (a straight survey leg from the previous waypoint) and ``"end"`` (surfacing at the
  last waypoint).
- ``imaging``: whether the imaging payload is on over the leg (None: the source does not say);
  ``actions``: ``(id, params)`` of the vehicle actions run on arrival (read from COLA2 files).
- ``along_track_m`` is the cumulative horizontal distance. ``eta_s`` is the cumulative time at
  each leg's speed, over the leg's 3-D length where both ends have a known depth (depth or surface
  mode) and its horizontal length otherwise (the depth of an altitude-mode waypoint is not known
  without bathymetry). Both are recomputed from the waypoints by :meth:`Mission.update_timing`, so
  every reader gives the same values as the writer.

How :meth:`Mission.from_plan` sets depths (depth mode)
-------------------------------------------------------
For each leg, with ``s`` the shallowest and ``g`` the deepest seafloor sampled under it (every
half cell), the leg's depth is::

    D(s) = min(max(min_operating_depth, min(max_depth, s - survey_altitude)),
               s - min_safe_altitude)

that is: survey altitude over the shallowest seafloor, never deeper than the rating, not
shallower than the minimum operating depth where the water allows, and always at least the
minimum safe altitude over the shallowest seafloor (safety wins over the operating depth; a leg
where even that is impossible is an error). A waypoint's depth is the smaller of the depth of the
leg that ends at it and the deepest safe depth (``s - min_safe_altitude``) of the leg that starts
at it, so the vehicle is already safe for the next leg when it arrives, and any straight depth
ramp between two waypoints stays safe. Then depths are reduced (never increased) so that
consecutive changes respect ``max_rise_pct`` (backwards pass: rise early enough) and
``max_descent_pct`` (forwards pass).

Splitting legs
--------------
- Depth mode: a constant depth over varied terrain leaves the vehicle high over the deep parts.
  A leg is split (greedily, walking along it) wherever the seafloor varies so much that the
  vehicle would be more than ``2 x survey_altitude`` above the seafloor (``TERRAIN_SPLIT_FACTOR``),
  unless clamping to the rating or the operating depth is what keeps it high. No piece is made
  shorter than ``max(2 cells, 2 x waypoint tolerance)``; a short remainder is merged back.
- Every mode: pieces longer than ``max_leg_length_m`` are split into equal parts.
- In altitude mode the vehicle follows the seabed, so only the length split applies; a leg over
  water deeper than ``max_depth + altitude`` is flown in depth mode (the depth rule above) so the
  vehicle never goes below its rating.
The split points are real waypoints (kind ``"survey"``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..core.geo import crs_to_string, from_lonlat, parse_crs, to_lonlat, utm_crs_for_lonlat
from ..motion.corridor import Corridor
from ..motion.field import Drift
from ..motion.legs import n_pieces

MODES = ("depth", "altitude", "surface")
KINDS = ("start", "transit", "survey", "end")
#: A depth-mode leg is split where the vehicle would be more than this many survey altitudes up.
TERRAIN_SPLIT_FACTOR = 2.0
#: Consecutive plan waypoints closer than this (metres) are one waypoint.
DUPLICATE_TOLERANCE_M = 1e-3


@dataclass
class MissionWaypoint:
    lat: float
    lon: float
    x: float
    y: float
    mode: str
    depth_m: float | None
    altitude_m: float | None
    speed_m_s: float
    tolerance_m: float
    kind: str = "survey"
    along_track_m: float = 0.0
    eta_s: float = 0.0
    imaging: bool | None = None
    actions: tuple = ()
    #: the camera trigger distance a MAVLink file commands over the leg that ends here, as
    #: written (the firmware's reading of it is :func:`auvmission.vehicle.payload.firmware_trigger_distance_m`)
    trigger_distance_m: float | None = None
    #: the vehicle's own number for it where the file has one: the MAVLink mission item (0 the
    #: home, as QGroundControl, the autopilot's messages and the .waypoints file count), the
    #: COLA2 mission step
    item: int | None = None

    def __post_init__(self):
        if self.mode not in MODES:
            raise InputError(f"waypoint mode {self.mode!r} is not one of {', '.join(MODES)}")
        if self.kind not in KINDS:
            raise InputError(f"waypoint kind {self.kind!r} is not one of {', '.join(KINDS)}")
        if self.mode == "depth" and (self.depth_m is None or not math.isfinite(self.depth_m)):
            raise InputError("a depth-mode waypoint needs a finite depth_m")
        if self.mode == "altitude" and (self.altitude_m is None or not math.isfinite(self.altitude_m)):
            raise InputError("an altitude-mode waypoint needs a finite altitude_m")
        if self.mode == "surface":
            self.depth_m = 0.0
            self.altitude_m = None
        elif self.mode == "depth":
            self.altitude_m = None
        else:
            self.depth_m = None

    @property
    def underwater(self) -> bool:
        return self.mode != "surface"


@dataclass
class Mission:
    waypoints: list[MissionWaypoint]
    crs: str
    vehicle: str | None = None
    name: str = "mission"
    source_format: str | None = None
    notes: list[str] = field(default_factory=list)

    def __post_init__(self):
        self.crs = crs_to_string(self.crs)
        self.waypoints = list(self.waypoints)

    # ------------------------------------------------------------------ derived
    def __len__(self) -> int:
        return len(self.waypoints)

    @property
    def length_m(self) -> float:
        return float(self.waypoints[-1].along_track_m) if self.waypoints else 0.0

    @property
    def duration_s(self) -> float:
        return float(self.waypoints[-1].eta_s) if self.waypoints else 0.0

    def xy(self) -> np.ndarray:
        return np.array([[w.x, w.y] for w in self.waypoints], dtype=float).reshape(-1, 2)

    def lonlat(self) -> np.ndarray:
        return np.array([[w.lon, w.lat] for w in self.waypoints], dtype=float).reshape(-1, 2)

    def depths(self) -> np.ndarray:
        """Commanded depth of each waypoint (NaN for altitude mode, 0 at the surface)."""
        return np.array([np.nan if w.depth_m is None else w.depth_m for w in self.waypoints])

    def altitudes(self) -> np.ndarray:
        """Commanded altitude of each waypoint (NaN where it is not in altitude mode)."""
        return np.array([np.nan if w.altitude_m is None else w.altitude_m for w in self.waypoints])

    def modes(self) -> list[str]:
        return [w.mode for w in self.waypoints]

    def update_timing(self) -> "Mission":
        """Recompute ``along_track_m`` and ``eta_s`` of every waypoint (see the module notes)."""
        if not self.waypoints:
            return self
        xy = self.xy()
        dh = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
        d = self.depths()
        dz = np.diff(d) if len(d) > 1 else np.zeros(0)
        leg3 = np.where(np.isfinite(dz), np.hypot(dh, np.nan_to_num(dz)), dh)
        speed = np.array([w.speed_m_s for w in self.waypoints[1:]], dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(leg3 > 0, leg3 / speed, 0.0)
        along = np.concatenate([[0.0], np.cumsum(dh)])
        eta = np.concatenate([[0.0], np.cumsum(dt)])
        for w, a, t in zip(self.waypoints, along, eta):
            w.along_track_m = float(a)
            w.eta_s = float(t)
        return self

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_lonlat(cls, records, crs=None, vehicle=None, name="mission", source_format=None,
                    notes=None) -> "Mission":
        """Build from dicts with ``lat, lon, mode, depth_m, altitude_m, speed_m_s, tolerance_m,
        kind``; x/y are computed in ``crs`` (default: the UTM zone of the first waypoint)."""
        records = list(records)
        if not records:
            raise InputError("a mission needs at least one waypoint")
        lon = np.array([float(r["lon"]) for r in records])
        lat = np.array([float(r["lat"]) for r in records])
        if crs is None:
            crs = utm_crs_for_lonlat(float(lon[0]), float(lat[0]))
        crs = parse_crs(crs)
        if crs.is_geographic:
            crs = utm_crs_for_lonlat(float(lon[0]), float(lat[0]))
        x, y = from_lonlat(crs, lon, lat)
        wps = [
            MissionWaypoint(
                lat=float(la), lon=float(lo), x=float(xx), y=float(yy), mode=r["mode"],
                depth_m=r.get("depth_m"), altitude_m=r.get("altitude_m"),
                speed_m_s=float(r.get("speed_m_s", math.nan)),
                tolerance_m=float(r.get("tolerance_m", math.nan)), kind=r.get("kind", "survey"),
                imaging=r.get("imaging"), actions=tuple(r.get("actions", ())),
                trigger_distance_m=r.get("trigger_distance_m"), item=r.get("item"),
            )
            for r, lo, la, xx, yy in zip(records, lon, lat, x, y)
        ]
        m = cls(wps, crs_to_string(crs), vehicle=vehicle, name=name, source_format=source_format,
                notes=list(notes or []))
        return m.update_timing()

    @classmethod
    def from_plan(cls, plan, vehicle, bathymetry, vertical_mode: str | None = None,
                  water_level_m: float = 0.0) -> "Mission":
        """The mission that flies ``plan`` with ``vehicle`` over ``bathymetry`` (module notes).

        ``water_level_m``: the sea surface's height above the raster's vertical datum during the
        dive (:func:`at_water_level`); the depths of depth legs are computed for it, so that the
        planned altitude holds at that level."""
        bathymetry = at_water_level(bathymetry, water_level_m)
        wp = np.asarray(plan.waypoints, dtype=float).reshape(-1, 2) if plan.waypoints is not None \
            else np.zeros((0, 2))
        if len(wp) == 0:
            raise InputError("the plan has no waypoints; plan a survey first (auvmission plan)")
        plan_crs = parse_crs(plan.crs)
        if not _same_crs(plan_crs, bathymetry.crs):
            raise InputError(
                f"the plan's CRS ({crs_to_string(plan_crs)[:40]}) differs from the bathymetry's "
                f"({crs_to_string(bathymetry.crs)[:40]}); plan on this bathymetry, or give the "
                "bathymetry the plan was made on"
            )
        mode = _vertical_mode(vehicle, vertical_mode)
        _check_inside(wp, bathymetry)
        keep = np.concatenate([[True], np.hypot(*np.diff(wp, axis=0).T) > DUPLICATE_TOLERANCE_M])
        plan_index = np.flatnonzero(keep)
        wp = wp[keep]

        sa = float(vehicle.survey_altitude_m)
        safe = float(vehicle.min_safe_altitude_m)
        alt_target = max(sa, safe)
        half = bathymetry.cell_size / 2.0
        min_piece = max(2.0 * bathymetry.cell_size, 2.0 * float(vehicle.waypoint_tolerance_m))

        def rule(s):
            s = np.asarray(s, dtype=float)
            d = np.minimum(float(vehicle.max_depth_m), s - sa)
            d = np.maximum(float(vehicle.min_operating_depth_m), d)
            return np.minimum(d, s - safe)

        # 1. split the plan's legs: terrain (depth mode), then length
        pts = [wp[0]]
        leg_of = []  # plan leg index of each mission leg
        for i in range(len(wp) - 1):
            p0, p1 = wp[i], wp[i + 1]
            cuts = [0.0, 1.0]
            if mode == "depth":
                cuts = _terrain_cuts(bathymetry, p0, p1, half, rule, sa, min_piece)
            length = float(np.hypot(*(p1 - p0)))
            fracs = []
            for a, b in zip(cuts[:-1], cuts[1:]):
                n = int(n_pieces((b - a) * length, float(vehicle.max_leg_length_m)))
                fracs.extend(a + (b - a) * np.arange(1, n + 1) / n)
            for f in fracs:
                pts.append(p0 + (p1 - p0) * (1.0 if f >= 1.0 else f))
                leg_of.append(int(plan_index[i]))
        pts = np.array(pts, dtype=float)
        m = len(pts) - 1  # number of mission legs between underwater waypoints

        # 2. seafloor under each leg (and under the descent at the first waypoint); with
        # navigation drift, the shallowest and deepest within the drift radius at the leg's end
        sf0 = float(bathymetry.depth_at(pts[0, 0], pts[0, 1]))
        shallow = np.empty(m)
        deep = np.empty(m)
        drift = Drift.of(vehicle)
        corridor = None if drift.none else Corridor(bathymetry)
        flown = np.cumsum(np.hypot(*np.diff(pts, axis=0).T)) if m else np.zeros(0)
        for k in range(m):
            xy, _, d = bathymetry.sample_segment(pts[k], pts[k + 1], half)
            if corridor is not None:
                sh, dp, known = corridor.extremes(xy, float(drift.radius(flown[k])))
                d = np.concatenate([d, np.where(known, sh, np.nan), np.where(known, dp, np.nan)])
            shallow[k] = np.nanmin(d) if np.isfinite(d).any() else np.nan
            deep[k] = np.nanmax(d) if np.isfinite(d).any() else np.nan
        arrive_s = np.concatenate([[sf0], shallow])   # shallowest under the leg ending at j
        arrive_g = np.concatenate([[sf0], deep])
        leave_s = np.concatenate([shallow, [np.nan]])  # shallowest under the leg starting at j

        # 3. modes per waypoint
        if mode == "altitude":
            wmode = np.where(arrive_g - alt_target > float(vehicle.max_depth_m), "depth", "altitude")
        else:
            wmode = np.full(m + 1, "depth")

        # 4. depths (only used where the mode is depth)
        d = rule(arrive_s)
        d = np.where(np.isfinite(leave_s), np.minimum(d, leave_s - safe), d)
        seg = np.hypot(*np.diff(pts, axis=0).T) if m else np.zeros(0)
        isd = wmode == "depth"
        rise = float(vehicle.max_rise_pct) / 100.0
        descent = float(vehicle.max_descent_pct) / 100.0
        for j in range(m - 1, -1, -1):
            if isd[j] and isd[j + 1]:
                d[j] = min(d[j], d[j + 1] + seg[j] * rise)
        for j in range(m):
            if isd[j] and isd[j + 1]:
                d[j + 1] = min(d[j + 1], d[j] + seg[j] * descent)
        for j in np.flatnonzero(isd & ~(d > 0)):
            where = "the first waypoint" if j == 0 else f"plan leg {leg_of[j - 1]}"
            raise InputError(
                f"the seafloor at {where} is only {np.nanmin([arrive_s[j], leave_s[j]]):.2f} m deep, "
                f"too shallow to keep the minimum safe altitude of {safe:g} m; move the plan "
                "into deeper water"
            )

        # 5. waypoints
        lon, lat = to_lonlat(plan_crs, pts[:, 0], pts[:, 1])
        speed = float(vehicle.cruise_speed_m_s)
        tol = float(vehicle.waypoint_tolerance_m)

        def make(j, kind, wm):
            return MissionWaypoint(
                lat=float(lat[j]), lon=float(lon[j]), x=float(pts[j, 0]), y=float(pts[j, 1]),
                mode=wm, depth_m=float(d[j]) if wm == "depth" else (0.0 if wm == "surface" else None),
                altitude_m=alt_target if wm == "altitude" else None, speed_m_s=speed,
                tolerance_m=tol, kind=kind,
            )

        plan_kinds = getattr(plan, "leg_kinds", None)

        def kind(j):
            if j == 0:
                return "transit"  # the descent to the first waypoint
            if plan_kinds and plan_kinds[leg_of[j - 1]] == "transit":
                return "transit"
            return "survey"

        wps = [make(0, "start", "surface")]
        wps += [make(j, kind(j), str(wmode[j])) for j in range(m + 1)]
        wps.append(make(m, "end", "surface"))
        if getattr(vehicle, "payload", None) is not None:
            for w in wps:  # the payload is on over the survey legs only
                w.imaging = w.kind == "survey"
        name = f"{vehicle.name}-{getattr(plan, 'planner', 'plan')}"
        mission = cls(wps, crs_to_string(plan_crs), vehicle=vehicle.name, name=name)
        n_split = len(pts) - len(wp)
        if n_split:
            mission.notes.append(f"{n_split} waypoints added where legs were split")
        if mode == "altitude" and isd.any():
            mission.notes.append(
                f"{int(isd.sum())} legs over water deeper than the rating plus the altitude are "
                "flown in depth mode")
        return mission.update_timing()


# ---------------------------------------------------------------------- water level
#: The highest water level (m above the datum) and the widest tide taken: beyond them a number is
#: a typo (the largest tides on Earth, in the Bay of Fundy, range about 16 m).
MAX_WATER_LEVEL_M = 50.0


def water_levels(water_level_m=0.0, tide_range_m=None) -> tuple:
    """``(W, LOW, HIGH)``: the water level during the dive and the lowest and highest water
    level of it (m above the raster's vertical datum; the range defaults to ``W`` alone). An
    InputError (one line) for a number that is not finite or beyond +-:data:`MAX_WATER_LEVEL_M`,
    a range with LOW > HIGH, or a water level outside LOW..HIGH."""
    def number(v, what):
        try:
            v = float(v)
        except (TypeError, ValueError):
            raise InputError(f"{what} {v!r}: give a number of metres above the vertical "
                             "datum (e.g. 0.4, or -1.2 below it)") from None
        if not (math.isfinite(v) and abs(v) <= MAX_WATER_LEVEL_M):
            raise InputError(f"{what} {v!r}: give a finite number of metres within "
                             f"+-{MAX_WATER_LEVEL_M:g} m of the vertical datum")
        return v

    w = number(0.0 if water_level_m is None else water_level_m, "--water-level")
    if tide_range_m is None:
        return w, w, w
    try:
        lo, hi = tide_range_m
    except (TypeError, ValueError):
        raise InputError(f"--tide-range {tide_range_m!r}: give LOW,HIGH, two numbers of metres "
                         "above the vertical datum") from None
    lo, hi = number(lo, "--tide-range LOW"), number(hi, "--tide-range HIGH")
    if lo > hi:
        raise InputError(f"--tide-range {lo:g},{hi:g}: the lowest water {lo:g} m is above the "
                         f"highest {hi:g} m; give LOW,HIGH with LOW <= HIGH")
    if not lo - 1e-9 <= w <= hi + 1e-9:
        raise InputError(f"--water-level {w:g} is outside --tide-range {lo:g},{hi:g}: the water "
                         "level during the dive lies within its lowest and highest water")
    return w, lo, hi


def at_water_level(bathymetry, water_level_m: float = 0.0):
    """``bathymetry`` with the water depths at water level ``water_level_m`` (m above its
    vertical datum): a raster depth ``d`` below the datum is ``d + W`` below the sea surface.
    The same object at 0; seafloor that dries at a low level becomes land (NaN)."""
    w = float(water_level_m or 0.0)
    if w == 0.0:
        return bathymetry
    import dataclasses

    return dataclasses.replace(bathymetry, depth=bathymetry.depth + w,
                               notes=list(getattr(bathymetry, "notes", [])))


# ---------------------------------------------------------------------- helpers
def supports_altitude(vehicle) -> bool:
    """Whether the vehicle's software can fly altitude legs in its default format."""
    if not getattr(vehicle, "altitude_mode", False):
        return False
    if _needs_terrain_frame(vehicle):
        return bool(getattr(vehicle, "terrain_frame", False))
    return True


def _needs_terrain_frame(vehicle) -> bool:
    """Whether the altitude legs of the vehicle's default format need ``[software]
    terrain_frame`` (MAVLink frame 10), as the format's registry entry (the profile's
    ``format_entry``) says."""
    return bool(getattr(getattr(vehicle, "format_entry", None), "needs_terrain_frame", False))


def _vertical_mode(vehicle, vertical_mode):
    if vertical_mode is None:
        return "altitude" if supports_altitude(vehicle) else "depth"
    if vertical_mode not in ("depth", "altitude"):
        raise InputError(f"vertical mode {vertical_mode!r} is not 'depth' or 'altitude'")
    if vertical_mode == "altitude" and not supports_altitude(vehicle):
        raise InputError(
            f"vehicle {vehicle.name}'s software cannot fly altitude legs ([software] altitude_mode"
            f"{' / terrain_frame' if _needs_terrain_frame(vehicle) else ''} is "
            "false); use the depth vertical mode"
        )
    return vertical_mode


def _same_crs(a, b) -> bool:
    a, b = parse_crs(a), parse_crs(b)
    if a == b:
        return True
    ea, eb = a.to_epsg(), b.to_epsg()
    if ea is not None and eb is not None:
        return ea == eb
    try:
        return a.equals(b, ignore_axis_order=True)
    except TypeError:  # older pyproj
        return a.equals(b)


def _check_inside(wp, bathy):
    dep = np.atleast_1d(bathy.depth_at(wp[:, 0], wp[:, 1]))
    bad = np.flatnonzero(~np.isfinite(dep))
    if bad.size == 0:
        return
    i = int(bad[0])
    x, y = wp[i]
    xmin, ymin, xmax, ymax = bathy.bounds
    half = bathy.cell_size / 2.0
    inside = (xmin + half <= x <= xmax - half) and (ymin + half <= y <= ymax - half)
    what = "over a cell with no valid depth (nodata or land)" if inside else \
        f"outside the bathymetry raster (x {xmin:.1f}..{xmax:.1f}, y {ymin:.1f}..{ymax:.1f})"
    more = f" ({bad.size} waypoints in all)" if bad.size > 1 else ""
    raise InputError(
        f"plan waypoint {i} at ({x:.1f}, {y:.1f}) is {what}{more}; move it over valid bathymetry"
    )


def _terrain_cuts(bathy, p0, p1, spacing, rule, sa, min_piece):
    """Fractions (0 ... 1) along p0 -> p1 where a depth-mode leg is split for the terrain."""
    _, s, dep = bathy.sample_segment(p0, p1, spacing)
    length = float(s[-1])
    if length <= min_piece or not np.isfinite(dep).any():
        return [0.0, 1.0]
    dep = np.where(np.isfinite(dep), dep, np.nan)
    floor_excess = dep - rule(dep)  # altitude even with a depth fitted to this sample alone
    cuts = [0]
    a = 0
    n = len(s)
    while True:
        seg = dep[a:]
        run_min = np.fmin.accumulate(np.where(np.isfinite(seg), seg, np.inf))
        run_max = np.fmax.accumulate(np.where(np.isfinite(seg), seg, -np.inf))
        run_fe = np.fmax.accumulate(np.where(np.isfinite(floor_excess[a:]), floor_excess[a:], 0.0))
        excess = run_max - rule(run_min)
        limit = TERRAIN_SPLIT_FACTOR * sa + np.maximum(0.0, run_fe - sa)
        bad = np.flatnonzero(np.isfinite(excess) & (excess > limit + 1e-9))
        if bad.size == 0:
            break
        b = a + int(bad[0]) - 1  # last sample of an acceptable piece
        if s[b] - s[a] < min_piece:
            far = np.flatnonzero(s >= s[a] + min_piece)
            if far.size == 0:
                break
            b = int(far[0])
        if b >= n - 1:
            break
        cuts.append(b)
        a = b
    cuts.append(n - 1)
    if len(cuts) > 2 and s[cuts[-1]] - s[cuts[-2]] < min_piece:
        del cuts[-2]
    return [float(s[c] / length) for c in cuts]
