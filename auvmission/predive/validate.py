"""Pre-dive validator: replay a mission against the bathymetry and the vehicle.

The replay
----------
* Horizontally the vehicle flies straight legs between waypoints at each leg's speed. At a
  waypoint where the heading changes by ``delta`` it turns at its maximum turn rate, i.e. on an
  arc of the vehicle's minimum turn radius ``r`` inscribed in the corner (it starts turning
  ``r * tan(delta / 2)`` before the waypoint). The arc passes ``r * (1 / cos(delta / 2) - 1)``
  from the waypoint; when that is more than the waypoint tolerance, or the arc does not fit in
  the two legs, the turn cannot be made within the tolerance (warning ``turn``); the replay then
  flies the corner as a pivot.
* Vertically, a depth leg moves towards its target depth, an altitude leg towards "seafloor minus
  the commanded altitude"; in both the vehicle's depth changes no faster than its climb and
  descent limits allow along track (``max_rise_pct``, ``max_descent_pct``), so a seafloor that
  rises faster than the vehicle can climb eats into the altitude. The dive at the start and the
  surfacing at the end happen in place (zero-length legs) and are not held to the along-track
  incline limits.
* The track is sampled every metre or half a cell, whichever is finer, with the bilinear
  seafloor depth of :meth:`~auvmission.terrain.bathymetry.Bathymetry.depth_at`.

Water level
-----------
The raster's depths are below its vertical datum. At water level ``L`` (m above the datum) a
raster depth ``d`` is ``d + L`` below the surface; a replay at ``L`` is the replay over
:func:`~auvmission.mission.model.at_water_level`. :func:`validate` replays at the dive's water
level for the totals and the profile, and each rule the water level moves at the end of the
tide range that is worst for it (:func:`_water_side`): clearance at the lowest water, depths and
imaging too high at the highest.

Duration (never underestimated)
-------------------------------
The replayed track at each leg's speed (turn arcs included); where a leg's depth changes faster
than the vertical speed allows, the time that change takes (``descent_speed_m_s`` down,
``ascent_speed_m_s`` up); the dive and the surfacing in place at those speeds; ``v / (2 a)``
(``acceleration_m_s2``) for every start from rest and every stop: at the first and the last
moving leg, and at every waypoint between two moving legs for a vehicle that
``stops_at_waypoints`` (or where the turn is flown as a pivot), where the vehicle also yaws to
the new heading at its maximum turn rate. The energy and its margin against the reserve come
from :func:`auvmission.vehicle.energy.dive_energy`; images, imaged length and area from
:mod:`auvmission.vehicle.payload`.

Every limit comes from the vehicle profile; none is a constant here. Rule ids, severities and
texts, and the definitions of the turn limit, the incline baseline and the launch and recovery
allowances, are the rulebook's (:mod:`auvmission.limits`), the planners' own: this replay is the
second opinion on the same rules.

Rules (id: severity)
--------------------
``seafloor_unknown``: error; ``grounding``: error; ``altitude_below_min``: error;
``depth_beyond_rating``: error; ``shallower_than_operating``: warning (away from the start and
end); ``rise_too_steep`` / ``descent_too_steep``: error (the commanded or terrain-following
profile asks for more than the vehicle's incline limits); ``turn``: warning; ``leg_too_long``:
error; ``energy_reserve``: error (the dive's energy eats into the battery's reserve);
``format``: error (rules of ``FORMATS.md``); ``zero_length_leg`` and ``duplicate_waypoint``:
warning; with a ``[payload]`` in the profile, ``payload_switching``: warning (the payload off
over a survey leg or on over a transit, legs with length) and ``imaging_altitude``: warning
(over an imaged leg the altitude below :func:`~auvmission.vehicle.payload.min_valid_altitude_m` or above
the payload's ``max_altitude_m``); with a launch or a recovery point, ``launch_position`` and
``recovery_position``: error (:func:`_dive_end_findings`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import formats
from ..terrain.bathymetry import Bathymetry
from ..motion.corridor import exact_extremes
from ..core.errors import InputError
from ..motion.field import Drift, checked_against
from ..mission.findings import ERROR, RULES, WARNING, Finding, Report, level_words
from ..mission.model import at_water_level, water_levels
from ..formats import lint
from ..core.geo import from_lonlat, to_lonlat
from ..core.io import jsonable
from ..vehicle.energy import dive_energy
from ..motion.legs import n_steps
from ..vehicle.payload import imaging_summary, leg_imaging, leg_spacing_m, min_valid_altitude_m
from ..limits import (TURN_TOLERANCE_RAD, baseline_steps, incline_baseline_m, launch_allowed_m,
                      sample_spacing_m, turn_limit_rad)

__all__ = ["ERROR", "RULES", "WARNING", "Finding", "Profile", "Report", "bathymetry_for_mission",
           "validate", "validate_file"]

#: Legs and waypoints closer than this are duplicates / zero length (metres).
ZERO_LENGTH_M = 0.01
#: Slack on the incline limits (percentage points) and on the leg length limit (metres,
#: ``ZERO_LENGTH_M``): mission files carry coordinates to about a millimetre, so a leg planned
#: exactly at a limit reads back a few micrometres longer or a few millionths of a percent
#: steeper; that is not a finding.
INCLINE_TOLERANCE_PCT = 0.01
#: Slack (m) on the altitude band where the images are valid (rule ``imaging_altitude``): about
#: what a DVL's altitude and the vehicle's altitude control are good to. A climb at the vehicle's
#: limit that dips a few centimetres below the survey altitude is not a finding.
ALTITUDE_TOLERANCE_M = 0.1


@dataclass
class Profile:
    """The replayed track, one row per sample."""

    s: np.ndarray  # along-track distance (m)
    x: np.ndarray
    y: np.ndarray
    seafloor: np.ndarray  # seafloor depth (m, positive down; NaN unknown)
    depth: np.ndarray  # vehicle depth (m)
    altitude: np.ndarray  # seafloor - vehicle depth
    leg: np.ndarray  # index of the waypoint each sample's leg ends at
    drift_radius: np.ndarray | None = None  # navigation-drift radius r(s) (m)
    shallowest: np.ndarray | None = None  # shallowest seafloor within r(s) (NaN: unknown)
    deepest: np.ndarray | None = None  # deepest seafloor within r(s)


def _pos(v) -> bool:
    return v is not None and math.isfinite(v) and v > 0


# ---------------------------------------------------------------------------- water level
#: The rules the lowest water makes worst: the seafloor nearer a vehicle held at a depth below
#: the surface (clearance, grounding, imaging too low), an altitude leg shallower, seafloor that
#: dries. The rules the highest water makes worst: the depths (rating, an altitude leg deeper)
#: and imaging too high. :func:`_water_side` sorts a finding into one of them.
_LOW_WATER_RULES = ("seafloor_unknown", "grounding", "altitude_below_min",
                    "shallower_than_operating")
_HIGH_WATER_RULES = ("depth_beyond_rating",)
_BOTH_SIDES = ("imaging_altitude", "unsafe_within_drift")


def _water_side(f):
    """``"low"``, ``"high"`` or None: at which end of the tide ``f``'s rule is worst (None: the
    water level does not move it)."""
    if f.rule in _LOW_WATER_RULES:
        return "low"
    if f.rule in _HIGH_WATER_RULES:
        return "high"
    if f.rule in _BOTH_SIDES:
        if f.limit is None or f.measured is None:
            return "low"  # unsurveyed or dry seafloor within the drift radius
        return "high" if f.measured > f.limit else "low"
    return None


def validate(mission, bathymetry, vehicle, format_findings=None, source=None,
             field=None, launch=None, recover=None, recover_radius_m=None,
             water_level_m: float = 0.0, tide_range_m=None) -> Report:
    """Replay ``mission`` over ``bathymetry`` for ``vehicle`` and return the :class:`Report`;
    ``field``: the operating area and no-go zones (:class:`auvmission.motion.field.FieldGeometry`);
    ``launch`` and ``recover``: projected (x, y) in the bathymetry's CRS where the dive is
    launched and recovered, ``recover_radius_m`` (default: the waypoint tolerance) how near the
    recovery point it must end (:func:`_dive_end_findings`); None: not checked.

    ``water_level_m`` (W) and ``tide_range_m`` (LOW, HIGH; default W alone): the sea surface's
    height above the raster's vertical datum during the dive and its lowest and highest during
    it (:func:`~auvmission.mission.model.water_levels`). A raster depth ``d`` is ``d + L`` below
    the surface at level L. The totals and the profile are the replay at W; the rules the water
    level moves are replayed at the end of the range that is worst for them (:func:`_water_side`:
    clearance at the lowest water, depths and imaging too high at the highest), each such
    finding naming its level (``water_level_m``)."""
    w, lo, hi = water_levels(water_level_m, tide_range_m)
    args = (format_findings, source, field, launch, recover, recover_radius_m)
    report = _replay(mission, at_water_level(bathymetry, w), vehicle, *args)
    if w == lo == hi == 0.0:
        return report
    ranged = hi - lo > 1e-9

    def at(level, side):
        rep = report if level == w else _replay(mission, at_water_level(bathymetry, level),
                                                vehicle, *args)
        which = f"{side}est water" if ranged else "water level"
        out = []
        for f in rep.findings:
            if _water_side(f) == side:
                f.message = f"at the {which}, {level_words(level)}: {f.message}"
                f.water_level_m = float(level)
                out.append(f)
        return out, rep

    keep = [f for f in report.findings if _water_side(f) is None]
    low_f, low_rep = at(lo, "low")
    high_f, high_rep = at(hi, "high")
    findings = keep + low_f + high_f
    order = {ERROR: 0, WARNING: 1}
    findings.sort(key=lambda f: (order.get(f.severity, 2),
                                 f.along_track_m if f.along_track_m is not None else -1.0))
    report.findings = findings
    t = report.totals
    t["water_level_m"] = w
    if ranged:
        t["tide_low_m"], t["tide_high_m"] = lo, hi
        t["min_altitude_low_water_m"] = low_rep.totals.get("min_altitude_m")
        t["max_depth_high_water_m"] = high_rep.totals.get("max_depth_m")
    report.water_level_m = w
    report.tide_range_m = (lo, hi)
    return report


# ---------------------------------------------------------------------------- replay
def _replay(mission, bathymetry, vehicle, format_findings=None, source=None,
            field=None, launch=None, recover=None, recover_radius_m=None) -> Report:
    """The replay of :func:`validate` at one water level: ``bathymetry``'s depths are below
    the sea surface (:func:`~auvmission.mission.model.at_water_level`)."""
    wps = list(mission.waypoints)
    if len(wps) < 2:
        raise InputError("the mission has fewer than two waypoints; nothing to validate")
    lat = np.array([w.lat for w in wps], dtype=float)
    lon = np.array([w.lon for w in wps], dtype=float)
    _check_same_place(lat, lon, bathymetry)
    x, y = from_lonlat(bathymetry.crs, lon, lat)
    xy = np.column_stack([x, y])
    findings: list = []
    place = _Locator(bathymetry, mission)

    # --- waypoint- and leg-level rules
    seg = np.diff(xy, axis=0)
    leg_len = np.hypot(seg[:, 0], seg[:, 1])
    kinds = [w.kind for w in wps]
    cum = np.concatenate([[0.0], np.cumsum(leg_len)])
    for k, L in enumerate(leg_len, start=1):
        vertical_only = kinds[k] in ("transit", "end") or kinds[k - 1] == "start"
        if L < ZERO_LENGTH_M and not vertical_only:
            findings.append(place.finding("zero_length_leg", f"leg to {place.wp(k)} has zero length",
                                          L, ZERO_LENGTH_M, k, xy[k], cum[k]))
        if L > vehicle.max_leg_length_m + ZERO_LENGTH_M:
            findings.append(place.finding(
                "leg_too_long", f"leg to {place.wp(k)} is {L:.0f} m; {vehicle.name} accepts at most "
                f"{vehicle.max_leg_length_m:.0f} m (split it)", L, vehicle.max_leg_length_m, k,
                xy[k - 1], cum[k - 1]))
    # duplicates: the same position at non-adjacent places, or adjacent survey waypoints.
    seen = {}
    for k, p in enumerate(np.round(xy / ZERO_LENGTH_M).astype(np.int64)):
        key = (int(p[0]), int(p[1]))
        if key in seen and kinds[k] == "survey" and kinds[seen[key]] == "survey" and k - seen[key] > 1:
            findings.append(place.finding(
                "duplicate_waypoint", f"{place.wp(k)} repeats {place.wp(seen[key])}", None, None, k,
                xy[k], cum[k]))
        seen.setdefault(key, k)

    # --- the horizontal track with turn arcs
    r_min = vehicle.min_turn_radius_m
    entry = formats.of(mission)
    if entry is not None and not entry.per_waypoint_tolerance:
        # the vehicle turns at its own waypoint radius, which the profile gives (ArduSub does
        # not store param2, the acceptance radius)
        tolerances = [vehicle.waypoint_tolerance_m] * len(wps)
    else:
        tolerances = [w.tolerance_m if _pos(w.tolerance_m) else vehicle.waypoint_tolerance_m
                      for w in wps]
    track, leg_of, turn_findings = _track(xy, r_min, tolerances, kinds, place, cum)
    findings += turn_findings
    spacing = sample_spacing_m(bathymetry.cell_size)  # the rulebook's, the planners' own
    s, px, py, leg = _sample(track, leg_of, spacing)
    if wps[0].mode == "surface" and leg.size and leg[0] != 0:
        # The vehicle starts at the surface: one sample there, so the dive is replayed from it.
        s, px, py = np.r_[0.0, s], np.r_[xy[0, 0], px], np.r_[xy[0, 1], py]
        leg = np.r_[0, leg]
    seafloor = bathymetry.depth_at(px, py)

    # --- vertical replay
    groups = _leg_groups(leg)
    depth, demanded, demanded_leg = _vertical(wps, s, leg, seafloor, vehicle, bathymetry.cell_size,
                                              groups, leg_len)
    altitude = seafloor - depth
    profile = Profile(s, px, py, seafloor, depth, altitude, leg)

    unknown = ~np.isfinite(seafloor)
    if unknown.all():
        raise InputError("the bathymetry does not cover the mission at all; check the raster and "
                         "the mission's coordinates")
    underwater = depth > 0
    findings += place.runs("seafloor_unknown", unknown, s, px, py, leg, None, None,
                           "seafloor unknown for {len:.0f} m from here")
    known = ~unknown
    findings += place.runs("grounding", known & (altitude <= 0) & underwater, s, px, py, leg,
                           altitude, 0.0, "vehicle reaches the seafloor (altitude {worst:.2f} m)",
                           worst="min")
    findings += place.runs(
        "altitude_below_min", known & (altitude > 0) & (altitude < vehicle.min_safe_altitude_m)
        & underwater, s, px, py, leg, altitude, vehicle.min_safe_altitude_m,
        "altitude {worst:.2f} m below the minimum safe altitude {limit:.2f} m", worst="min")
    findings += place.runs("depth_beyond_rating", depth > vehicle.max_depth_m + 1e-9, s, px, py,
                           leg, depth, vehicle.max_depth_m,
                           "vehicle depth {worst:.1f} m beyond its rating {limit:.1f} m", worst="max")
    # away from the start and end: samples of legs whose end is a survey waypoint
    survey_leg = np.array([kd == "survey" for kd in kinds])[leg]
    findings += place.runs(
        "shallower_than_operating", survey_leg & (depth < vehicle.min_operating_depth_m - 1e-9),
        s, px, py, leg, depth, vehicle.min_operating_depth_m,
        "vehicle depth {worst:.1f} m shallower than the minimum operating depth {limit:.1f} m",
        worst="min")
    # inclines: what the mission asks of the vehicle, against its limits
    rise_lim = vehicle.max_rise_pct
    desc_lim = vehicle.max_descent_pct
    findings += place.runs("rise_too_steep", demanded < -rise_lim - INCLINE_TOLERANCE_PCT, s, px,
                           py, demanded_leg, -demanded, rise_lim,
                           "profile asks for a {worst:.1f} % rise; the vehicle climbs at most "
                           "{limit:.1f} %", worst="max")
    findings += place.runs("descent_too_steep", demanded > desc_lim + INCLINE_TOLERANCE_PCT, s, px,
                           py, demanded_leg, demanded, desc_lim,
                           "profile asks for a {worst:.1f} % descent; the vehicle dives at most "
                           "{limit:.1f} %", worst="max")

    # --- operating area, no-go zones and navigation drift
    drift = Drift.of(vehicle)
    radius = drift.radius(s)
    profile.drift_radius = radius
    findings += _field_findings(place, field, s, px, py, leg, radius)
    end_findings, end_totals = _dive_end_findings(place, xy, s, radius, vehicle, launch, recover,
                                                  recover_radius_m)
    findings += end_findings
    if not drift.none:
        findings += _drift_seafloor_findings(place, bathymetry, wps, s, px, py, leg, depth,
                                             radius, vehicle, known, underwater, profile)

    # --- the imaging payload
    imaged = leg_imaging(mission, vehicle)
    imaging = None
    if vehicle.payload is not None:
        if vehicle.payload.triggered_by_mission:  # a timer or no trigger: nothing to switch
            findings += _payload_findings(place, vehicle, kinds, imaged, leg_len, xy, cum)
        if vehicle.payload.camera_control != "none":
            findings += _imaging_altitude_findings(place, vehicle, imaged, s, px, py, leg,
                                                   altitude, known & underwater)
        # counted as the vehicle will really take them (the camera's timer, the firmware's
        # whole metres of the file's own trigger distances)
        imaging = imaging_summary(xy, imaged[1:], vehicle.payload, vehicle,
                                  spacing_m=leg_spacing_m(mission, vehicle, imaged))

    # --- totals, duration and energy
    vertical = float(np.abs(np.diff(depth)).sum())
    horiz = float(s[-1]) if s.size else 0.0
    # vertical-only legs (dive and surfacing) add their depth change
    distance = horiz + _vertical_only_distance(wps, depth, s, leg, groups)
    speeds = np.array([w.speed_m_s if _pos(w.speed_m_s) else vehicle.cruise_speed_m_s for w in wps])
    timing = _dive_time(wps, xy, leg_len, s, leg, depth, speeds, groups, vehicle, turn_findings)
    duration = timing["duration_s"]
    imaging_s = float((leg_len / speeds[1:])[imaged[1:]].sum()) if imaging is not None else 0.0
    if imaging is not None and vehicle.payload.camera_control == "interval":
        # the camera and its lights run the whole dive, and its timer counts in time: the
        # stops at waypoints, the dive and the surfacing take images too
        imaging_s = float(duration)
        imaging["images"] = int(math.floor(duration * vehicle.payload.image_rate_hz + 1e-9)) + 1
    power = dive_energy(vehicle, duration, imaging_s)
    usable = vehicle.usable_endurance_m
    if power["margin_pct"] < -1e-9:
        what = (f"{power['energy_wh']:.0f} Wh of {power['battery_wh']:.0f} Wh; "
                f"{power['usable_wh']:.0f} Wh usable" if power["energy_wh"] is not None else
                f"{power['energy_used_pct']:.1f} % of the endurance; "
                f"{power['usable_pct']:.0f} % usable")
        findings.append(Finding(
            "energy_reserve", ERROR, f"the dive ({duration / 60:.1f} min) needs {what}: it eats "
            f"{-power['margin_pct']:.1f} % of the battery into the {vehicle.reserve_fraction * 100:g} "
            "% reserve (shorten it)", power["energy_used_pct"], power["usable_pct"], len(wps) - 1,
            along_track_m=float(horiz)))
    for f in format_findings or []:
        findings.append(f)
    finite_alt = np.where(known & underwater, altitude, np.nan)
    if np.isfinite(finite_alt).any():
        i_min = int(np.nanargmin(finite_alt))
        min_alt, min_alt_s = float(finite_alt[i_min]), float(s[i_min])
    else:
        min_alt, min_alt_s = float("nan"), float("nan")
    slope = np.diff(depth) / np.maximum(np.diff(s), 1e-9)
    moving = np.diff(s) > 1e-9
    totals = {
        "distance_m": distance,
        "horizontal_m": horiz,
        "vertical_m": vertical,
        "duration_s": duration,
        "min_altitude_m": min_alt,
        "min_altitude_along_m": min_alt_s,
        "max_depth_m": float(np.nanmax(depth)) if depth.size else 0.0,
        "max_rise_pct": float(max(0.0, -np.min(slope[moving], initial=0.0)) * 100),
        "max_descent_pct": float(max(0.0, np.max(slope[moving], initial=0.0)) * 100),
        "endurance_m": usable,
        "min_safe_altitude_m": vehicle.min_safe_altitude_m,
        "survey_altitude_m": vehicle.survey_altitude_m,
        "endurance_used_pct": 100.0 * distance / usable if usable > 0 else float("inf"),
        "waypoints": len(wps),
        "samples": int(s.size),
        "max_drift_radius_m": float(radius.max()) if s.size else 0.0,
        **{k: v for k, v in timing.items() if k != "duration_s"},
        **power,
        "reserve_pct": vehicle.reserve_fraction * 100.0,
        "imaging_s": imaging_s,
        **end_totals,
    }
    if imaging is not None:
        totals.update(imaging)
    order = {ERROR: 0, WARNING: 1}
    findings.sort(key=lambda f: (order.get(f.severity, 2),
                                 f.along_track_m if f.along_track_m is not None else -1.0))
    _number_as_the_vehicle(findings, wps)
    # what the replayed track (turn arcs included) was checked against, for the record
    checked = checked_against(field, np.column_stack([px, py]))
    return Report(findings, totals, getattr(mission, "name", ""), vehicle.name, source, profile,
                  field=checked)


def _number_as_the_vehicle(findings, wps):
    """Give each finding the vehicle's own number of its waypoint (the MAVLink mission item,
    counted with the home as 0 and the DO_ items in between, as QGroundControl, the autopilot's
    STATUSTEXT and the file count; the COLA2 step), and a format finding that names an item
    the index of its waypoint in the replay."""
    items = [getattr(w, "item", None) for w in wps]
    index = {n: k for k, n in enumerate(items) if n is not None}
    for f in findings:
        if f.item is None and f.waypoint is not None and 0 <= f.waypoint < len(items):
            f.item = items[f.waypoint]
        elif f.item is not None and f.waypoint is None:
            f.waypoint = index.get(f.item)


def _payload_findings(place, vehicle, kinds, imaged, leg_len, xy, cum) -> list:
    """``payload_switching``: the payload on over every survey leg and off over the transits
    (legs with length; the dive and the surfacing in place are not imaging). One finding per
    run of legs with the same problem."""
    out = []
    k = 1
    n = len(kinds)
    while k < n:
        bad = None
        if leg_len[k - 1] >= ZERO_LENGTH_M:
            if kinds[k] == "survey" and not imaged[k]:
                bad = "off over the survey legs"
            elif kinds[k] != "survey" and imaged[k]:
                bad = "on over the transit legs"
        if bad is None:
            k += 1
            continue
        j = k
        while j + 1 < n and leg_len[j] >= ZERO_LENGTH_M and (
                (kinds[j + 1] == "survey") == (kinds[k] == "survey")) and \
                bool(imaged[j + 1]) == bool(imaged[k]):
            j += 1
        length = float(cum[j] - cum[k - 1])
        out.append(place.finding(
            "payload_switching", f"the imaging payload is {bad} to {place.wps(k, j)} "
            f"({length:.0f} m)" if j > k else f"the imaging payload is {bad[:-1]} to {place.wp(k)} "
            f"({length:.0f} m)", length, None, k, xy[k - 1], cum[k - 1], cum[j]))
        k = j + 1
    return out


def _imaging_altitude_findings(place, vehicle, imaged, s, px, py, leg, altitude, ok) -> list:
    """``imaging_altitude``: over the imaged legs the altitude stays where the images are
    valid: not below the altitude at which the trigger spacing still gives the overlap, not
    above the payload's ``max_altitude_m``."""
    payload = vehicle.payload
    lo = min_valid_altitude_m(payload, vehicle)
    hi = float(payload.max_altitude_m)
    on = imaged[leg] & ok & np.isfinite(altitude)
    tol = ALTITUDE_TOLERANCE_M
    out = place.runs("imaging_altitude", on & (altitude < lo - tol), s, px, py, leg, altitude, lo,
                     "imaging at {worst:.2f} m, below the {limit:.2f} m where the images still "
                     f"overlap {payload.overlap_pct:g} %, for {{len:.0f}} m", worst="min")
    out += place.runs("imaging_altitude", on & (altitude > hi + tol), s, px, py, leg, altitude, hi,
                      "imaging at {worst:.2f} m, above the payload's {limit:.2f} m, for "
                      "{len:.0f} m", worst="max")
    return out


def _dive_time(wps, xy, leg_len, s, leg, depth, speeds, groups, vehicle, turn_findings) -> dict:
    """Duration of the replayed dive and its parts (module notes, "Duration")."""
    n = s.size
    ds = np.diff(s, prepend=s[0] if n else 0.0)
    dz = np.diff(depth, prepend=depth[0] if n else 0.0)
    vz = np.where(dz < 0, vehicle.ascent_speed_m_s, vehicle.descent_speed_m_s)
    horizontal = ds / speeds[leg]
    along = np.maximum(horizontal, np.abs(dz) / vz)
    moving = ds > 1e-12
    track = float(horizontal[moving].sum())
    climb = float((along - horizontal)[moving].sum())  # where the depth change is the slower
    in_place = 0.0
    for k, change in _vertical_only(wps, depth, s, groups, signed=True):
        in_place += abs(change) / (vehicle.ascent_speed_m_s if change < 0 else
                                   vehicle.descent_speed_m_s)
    # legs that move, and the heading change at each waypoint between two of them
    mv = [k for k in range(1, len(wps)) if leg_len[k - 1] >= ZERO_LENGTH_M]
    a = max(vehicle.acceleration_m_s2, 1e-9)
    omega = math.radians(vehicle.max_turn_rate_deg_s)
    corners = []  # (waypoint, heading change in radians, speed in, speed out)
    for p, q in zip(mv[:-1], mv[1:]):
        if not all(leg_len[j - 1] < ZERO_LENGTH_M for j in range(p + 1, q)):
            continue
        u_in = (xy[p] - xy[p - 1]) / leg_len[p - 1]
        u_out = (xy[q] - xy[q - 1]) / leg_len[q - 1]
        corners.append((p, abs(_turn_geometry(u_in, u_out)), speeds[p], speeds[q]))
    accel = turns = 0.0
    if mv:
        # from rest at the start of the first moving leg, to rest at the end of the last
        accel += speeds[mv[0]] / (2 * a) + speeds[mv[-1]] / (2 * a)
    pivots = {f.waypoint for f in turn_findings}
    for p, delta, v_in, v_out in corners:
        if vehicle.stops_at_waypoints or p in pivots:
            # brake to the waypoint, yaw in place, accelerate on the next leg
            accel += v_in / (2 * a) + v_out / (2 * a)
            turns += delta / omega
    total = track + climb + in_place + accel + turns
    return {"duration_s": total, "duration_track_s": track, "duration_climb_s": climb,
            "duration_vertical_s": in_place, "duration_acceleration_s": accel,
            "duration_turns_s": turns, "stops": int(sum(
                1 for p, *_ in corners if vehicle.stops_at_waypoints or p in pivots) + (2 if mv else 0))}


def _field_findings(place, field, s, px, py, leg, radius) -> list:
    """The track (turn arcs included, sampled every metre) against the operating area and the
    no-go zones, exactly (shapely): on the track itself, and within the drift radius."""
    if field is None or field.empty:
        return []
    xy = np.column_stack([px, py])
    out = []
    zc = field.zone_clearance(xy)
    ac = field.area_clearance(xy)
    out += place.runs("inside_no_go_zone", zc < 0, s, px, py, leg, -zc, field.buffer_m,
                      "the track comes {worst:.1f} m inside a no-go zone's {limit:.1f} m buffer "
                      "(more than the buffer: inside the zone) for {len:.0f} m", worst="max")
    out += place.runs("outside_operating_area", ac < 0, s, px, py, leg, -ac, 0.0,
                      "the track leaves the operating area by {worst:.1f} m for {len:.0f} m",
                      worst="max")
    need = np.minimum(zc, ac)
    close = (need >= 0) & (need < radius)
    out += place.runs("unsafe_within_drift", close, s, px, py, leg, radius - need, None,
                      "a no-go zone's buffer or the area's boundary lies within the drift "
                      "radius, up to {worst:.1f} m closer than the radius, for {len:.0f} m",
                      worst="max")
    return out


def _drift_seafloor_findings(place, bathymetry, wps, s, px, py, leg, depth, radius, vehicle,
                             known, underwater, profile) -> list:
    """Within the drift radius of the track (checked every half cell): the seafloor known
    everywhere, and on depth legs the minimum safe altitude over the shallowest of it. The
    band of seafloor within the radius goes into the profile."""
    step = max(bathymetry.cell_size / 2.0, 1e-9)
    pick = np.flatnonzero(np.diff(np.floor(s / step), prepend=-1) > 0)
    pick = pick[known[pick] & underwater[pick]]
    if not pick.size:
        return []
    sh, dp, ok = exact_extremes(bathymetry, np.column_stack([px[pick], py[pick]]), radius[pick])
    profile.shallowest = np.interp(s, s[pick], np.where(ok, sh, np.nan))
    profile.deepest = np.interp(s, s[pick], np.where(ok, dp, np.nan))
    unknown = np.zeros(s.size, dtype=bool)
    unknown[pick[~ok]] = True
    out = place.runs("unsafe_within_drift", unknown, s, px, py, leg, radius, None,
                     "unsurveyed seafloor (nodata, or off the raster) lies within the drift "
                     "radius of {worst:.1f} m for {len:.0f} m", worst="max")
    modes = np.array([w.mode for w in wps])[leg[pick]]
    alt = np.full(s.size, np.nan)
    alt[pick] = np.where(ok & (modes == "depth"), sh - depth[pick], np.nan)
    with np.errstate(invalid="ignore"):
        low = alt < vehicle.min_safe_altitude_m
    out += place.runs("unsafe_within_drift", low, s, px, py, leg, alt,
                      vehicle.min_safe_altitude_m,
                      "within the drift radius the shallowest seafloor leaves only {worst:.2f} m "
                      "of altitude, below the minimum safe altitude {limit:.2f} m, for "
                      "{len:.0f} m", worst="min")
    # an altitude leg follows the seafloor where the vehicle really is: the deepest within the
    # radius takes it deepest
    deep_depth = np.full(s.size, np.nan)
    alt_m = np.array([w.altitude_m if w.altitude_m is not None else np.nan for w in wps])
    deep_depth[pick] = np.where(ok & (modes == "altitude"), dp - alt_m[leg[pick]], np.nan)
    with np.errstate(invalid="ignore"):
        too_deep = deep_depth > vehicle.max_depth_m + 1e-9
    out += place.runs("unsafe_within_drift", too_deep, s, px, py, leg, deep_depth,
                      vehicle.max_depth_m,
                      "following the deepest seafloor within the drift radius takes the vehicle "
                      "to {worst:.1f} m, beyond its rating {limit:.1f} m, for {len:.0f} m",
                      worst="max")
    return out


def _dive_end_findings(place, xy, s, radius, vehicle, launch, recover, recover_radius_m):
    """``launch_position`` and ``recovery_position``: the dive's ends, measured on the replay,
    against where the boat launches and recovers the vehicle; returns ``(findings, totals)``.

    The start (the surface point the vehicle dives from: a MAVLink file's home, the first
    waypoint of any other) must be within the vehicle's initial position error of the launch
    (never less than its waypoint tolerance, for a profile without drift): the drift model
    starts from a GPS fix at the launch good to that error, so a nearer start is the launch as
    far as the vehicle can tell, and a farther one a mission made for another launch.

    The end (the last waypoint, where the vehicle surfaces) is ``d`` from the recovery point,
    and the vehicle really surfaces anywhere within the drift radius ``r`` at the end of the
    replayed track. The end must be within the recovery radius ``R`` (default: the waypoint
    tolerance ``tol``), and where ``R`` leaves room for the drift, all of it must fit: ``d + r
    <= R``. No mission can place the vehicle better than on its last waypoint, reached within
    ``tol``, so an end within ``min(R, tol)`` of the recovery point passes whatever the drift:
    with the default radius the end must be the recovery point as the vehicle navigates, and
    the drift, which no mission removes, is the boat's to cover (``recovery_surfacing_within_m``
    in the totals, ``d + r``). In all: the end passes iff ``d <= max(R - r, min(R, tol))``.
    """
    out, totals = [], {}
    tol = float(vehicle.waypoint_tolerance_m)

    def latlon(p):
        lon, lat = to_lonlat(place.crs, np.array([float(p[0])]), np.array([float(p[1])]))
        return f"{float(lat[0]):.6f}, {float(lon[0]):.6f}"

    if launch is not None:
        launch = np.asarray(launch, dtype=float).reshape(2)
        d0 = float(np.hypot(*(xy[0] - launch)))
        near = launch_allowed_m(vehicle)
        totals.update(launch_distance_m=d0, launch_tolerance_m=near)
        if d0 > near + ZERO_LENGTH_M:
            out.append(place.finding(
                "launch_position", f"the mission starts {d0:.1f} m from the launch "
                f"({latlon(launch)}), at {latlon(xy[0])}: {d0 - near:.1f} m beyond the "
                f"{near:.1f} m the vehicle's position is known to at launch; start the mission "
                "at the launch, or give the launch it was made for (--launch)",
                d0, near, 0, xy[0], 0.0))
    if recover is not None:
        recover = np.asarray(recover, dtype=float).reshape(2)
        big_r = tol if recover_radius_m is None else float(recover_radius_m)
        d = float(np.hypot(*(xy[-1] - recover)))
        r = float(radius[-1]) if np.size(radius) else 0.0
        along = float(s[-1]) if np.size(s) else 0.0
        allowed = Drift.of(vehicle).recovery_allowed_m(big_r, along, tol)
        totals.update(recovery_distance_m=d, recovery_radius_m=big_r, recovery_drift_radius_m=r,
                      recovery_allowed_m=allowed, recovery_surfacing_within_m=d + r)
        if d > allowed + ZERO_LENGTH_M:
            where = (f"the dive ends {d:.1f} m from the recovery point ({latlon(recover)}), at "
                     f"{latlon(xy[-1])}")
            if d > big_r + ZERO_LENGTH_M:
                msg = (f"{where}: {d - big_r:.1f} m beyond the {big_r:.1f} m recovery radius (and "
                       f"the vehicle surfaces anywhere within {r:.1f} m of its end, its drift "
                       f"radius); end the mission within {allowed:.1f} m of the recovery point, "
                       "or give the recovery it was made for (--recover, --recover-radius)")
            else:
                msg = (f"{where}, inside the {big_r:.1f} m recovery radius, but within the "
                       f"{r:.1f} m drift radius there the vehicle may surface {d + r:.1f} m from "
                       f"it, {d + r - big_r:.1f} m beyond the radius; end the mission within "
                       f"{allowed:.1f} m of the recovery point, or widen --recover-radius to "
                       f"{d + r:.1f} m")
            out.append(place.finding("recovery_position", msg, d, allowed, len(xy) - 1, xy[-1],
                                     along))
    return out, totals


def replayed_xy(mission, bathymetry, vehicle) -> np.ndarray:
    """The horizontal track :func:`validate` replays for ``mission`` (turn arcs included, the
    same samples as its ``report.profile`` x, y), without the checks: (n, 2) projected in the
    bathymetry's CRS. What the ``plan`` summary measures the zones against."""
    wps = list(mission.waypoints)
    lat = np.array([w.lat for w in wps], dtype=float)
    lon = np.array([w.lon for w in wps], dtype=float)
    x, y = from_lonlat(bathymetry.crs, lon, lat)
    xy = np.column_stack([x, y])
    if len(xy) < 2:
        return xy
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    entry = formats.of(mission)
    if entry is not None and not entry.per_waypoint_tolerance:
        tolerances = [vehicle.waypoint_tolerance_m] * len(wps)
    else:
        tolerances = [w.tolerance_m if _pos(w.tolerance_m) else vehicle.waypoint_tolerance_m
                      for w in wps]
    track, leg_of, _ = _track(xy, vehicle.min_turn_radius_m, tolerances,
                              [w.kind for w in wps], _Locator(bathymetry, mission), cum)
    _, px, py, _ = _sample(track, leg_of, min(1.0, bathymetry.cell_size / 2.0))
    return np.column_stack([px, py])


def validate_file(path, bathymetry, vehicle, fmt=None, mission=None, field=None, launch=None,
                  recover=None, recover_radius_m=None, water_level_m: float = 0.0,
                  tide_range_m=None) -> Report:
    """Read any supported mission file, lint it against the format rules, and replay it
    (against ``field``'s operating area and no-go zones, and the launch and recovery point, when
    given; over the water level and the tide range given; as :func:`validate`).

    ``mission`` is the file already read (to avoid reading it twice)."""
    p = Path(path)
    if mission is None:
        mission = formats.read(p, fmt=fmt)
    name = mission.source_format or (formats.get(fmt).name if fmt else None)
    format_findings = lint.lint_file(p, name, vehicle) if name else []
    return validate(mission, bathymetry, vehicle, format_findings=format_findings, source=str(p),
                    field=field, launch=launch, recover=recover, recover_radius_m=recover_radius_m,
                    water_level_m=water_level_m, tide_range_m=tide_range_m)


def _check_same_place(lat, lon, bathy):
    x0, y0, x1, y1 = bathy.bounds
    clon, clat = to_lonlat(bathy.crs, np.array([(x0 + x1) / 2]), np.array([(y0 + y1) / 2]))
    clat, clon = float(clat[0]), float(clon[0])
    mlat, mlon = float(np.median(lat)), float(np.median(lon))
    if abs(clat) > 0.5 and abs(mlat) > 0.5 and np.sign(clat) != np.sign(mlat):
        raise InputError(
            f"the mission is at {abs(mlat):.4f} {'N' if mlat > 0 else 'S'} but the bathymetry at "
            f"{abs(clat):.4f} {'N' if clat > 0 else 'S'}: a lost sign? check the file's latitudes")
    if abs(clon) > 0.5 and abs(mlon) > 0.5 and np.sign(clon) != np.sign(mlon):
        raise InputError(
            f"the mission is at {abs(mlon):.4f} {'E' if mlon > 0 else 'W'} but the bathymetry at "
            f"{abs(clon):.4f} {'E' if clon > 0 else 'W'}: a lost sign? check the file's longitudes")


class _Locator:
    """Builds findings with lat/lon, easting/northing and along-track positions."""

    def __init__(self, bathy, mission=None):
        self.crs = bathy.crs
        wps = getattr(mission, "waypoints", None) or []
        self._items = [getattr(w, "item", None) for w in wps]
        entry = formats.of(mission)
        self._word = "item" if entry is None else entry.numbering_word

    def wp(self, k) -> str:
        """Waypoint ``k`` (index in the replay) as the vehicle numbers it: "item 19" (MAVLink,
        the home 0), "step 5" (COLA2), else "waypoint k"."""
        n = self._items[k] if 0 <= k < len(self._items) else None
        return f"waypoint {k}" if n is None else f"{self._word} {n}"

    def wps(self, k, j) -> str:
        """Waypoints ``k`` to ``j`` in the same words."""
        a, b = self.wp(k), self.wp(j)
        return f"{a.split()[0]}s {a.split()[1]}-{b.split()[1]}" if a.split()[0] == b.split()[0] \
            else f"{a} to {b}"

    def finding(self, rule, message, measured, limit, wp, xy, along, end_along=None):
        sev = RULES[rule][0]
        lon, lat = to_lonlat(self.crs, np.array([xy[0]]), np.array([xy[1]]))
        return Finding(rule, sev, message, jsonable(measured), jsonable(limit), wp, float(lat[0]),
                       float(lon[0]), float(xy[0]), float(xy[1]), jsonable(along), jsonable(end_along))

    def runs(self, rule, mask, s, x, y, leg, values, limit, template, worst="min"):
        """One finding per contiguous run of ``mask``, placed at the run's first sample."""
        mask = np.asarray(mask, dtype=bool)
        if not mask.any():
            return []
        d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
        starts = np.flatnonzero(d == 1)
        ends = np.flatnonzero(d == -1)  # exclusive
        out = []
        for a, b in zip(starts, ends):
            if values is not None:
                seg = values[a:b]
                w = float(np.nanmin(seg) if worst == "min" else np.nanmax(seg))
            else:
                w = None
            msg = template.format(worst=w if w is not None else float("nan"),
                                  limit=limit if limit is not None else float("nan"),
                                  len=float(s[b - 1] - s[a]))
            f = self.finding(rule, msg, w, limit, int(leg[a]), (x[a], y[a]), float(s[a]),
                             float(s[b - 1]))
            out.append(f)
        return out


def _turn_geometry(u_in, u_out):
    """Signed heading change (radians) between two unit vectors."""
    cross = u_in[0] * u_out[1] - u_in[1] * u_out[0]
    dot = float(np.clip(u_in @ u_out, -1.0, 1.0))
    return math.atan2(cross, dot)


def _track(xy, r_min, tolerances, kinds, place, cum):
    """Pieces of the horizontal track: ('line', p0, p1, leg) and ('arc', centre, r, a0, da, leg)."""
    n = len(xy)
    findings = []
    # Only legs with length take part in turning; zero-length legs (dive, surfacing) are skipped.
    moving = [k for k in range(1, n) if np.hypot(*(xy[k] - xy[k - 1])) >= ZERO_LENGTH_M]
    pieces = []
    cut_in = {}  # leg k -> distance cut at its start by the turn arc
    cut_out = {}  # leg k -> distance cut at its end
    arcs = {}
    for a, b in zip(moving[:-1], moving[1:]):
        if b != a + 1 and not all(np.hypot(*(xy[j] - xy[j - 1])) < ZERO_LENGTH_M
                                  for j in range(a + 1, b)):
            continue
        # the turn happens at waypoint a (end of leg a, start of leg b)
        p = xy[a]
        u_in = (xy[a] - xy[a - 1]) / np.hypot(*(xy[a] - xy[a - 1]))
        u_out = (xy[b] - xy[b - 1]) / np.hypot(*(xy[b] - xy[b - 1]))
        delta = _turn_geometry(u_in, u_out)
        if abs(delta) < 1e-6 or r_min <= 0:
            continue
        half = abs(delta) / 2.0
        tangent = r_min * math.tan(half) if half < math.pi / 2 - 1e-9 else float("inf")
        miss = r_min * (1.0 / math.cos(half) - 1.0) if half < math.pi / 2 - 1e-9 else float("inf")
        len_in = float(np.hypot(*(xy[a] - xy[a - 1])))
        len_out = float(np.hypot(*(xy[b] - xy[b - 1])))
        tol = tolerances[a]
        # the rulebook's turn (limits.turn_limit_rad), the planners' own definition
        fits = abs(delta) <= turn_limit_rad(r_min, float("inf"), len_in, len_out) + \
            TURN_TOLERANCE_RAD
        if abs(delta) > turn_limit_rad(r_min, tol, len_in, len_out) + TURN_TOLERANCE_RAD:
            why = (f"a {math.degrees(abs(delta)):.0f} deg turn at a {r_min:.1f} m turn radius passes "
                   f"{miss:.1f} m from {place.wp(a)} (tolerance {tol:.1f} m)")
            if not fits:
                why += "; the turn arc does not fit in the legs"
            findings.append(place.finding("turn", why, miss, tol, a, p, cum[a]))
            continue
        centre_dir = np.array([-u_in[1], u_in[0]]) * (1 if delta > 0 else -1)
        start = p - u_in * tangent
        centre = start + centre_dir * r_min
        a0 = math.atan2(start[1] - centre[1], start[0] - centre[0])
        arcs[a] = ("arc", centre, r_min, a0, delta, b)
        cut_out[a] = tangent
        cut_in[b] = tangent
    for k in range(1, n):
        p0 = xy[k - 1]
        p1 = xy[k]
        L = np.hypot(*(p1 - p0))
        if L < ZERO_LENGTH_M:
            pieces.append(("line", p0, p1, k))
            continue
        u = (p1 - p0) / L
        q0 = p0 + u * cut_in.get(k, 0.0)
        q1 = p1 - u * cut_out.get(k, 0.0)
        pieces.append(("line", q0, q1, k))
        if k in arcs:
            pieces.append(arcs[k])
    leg_of = [pc[-1] for pc in pieces]
    return pieces, leg_of, findings


def _sample(pieces, leg_of, spacing):
    xs, ys, ss, legs = [], [], [], []
    s0 = 0.0
    for pc, leg in zip(pieces, leg_of):
        if pc[0] == "line":
            _, p0, p1, _ = pc
            L = float(np.hypot(*(p1 - p0)))
            n = int(n_steps(L, spacing))
            t = np.arange(n + 1) / n
            px = p0[0] + t * (p1[0] - p0[0])
            py = p0[1] + t * (p1[1] - p0[1])
            sl = s0 + t * L
        else:
            _, c, r, a0, da, _ = pc
            L = abs(da) * r
            n = int(n_steps(L, spacing))
            t = np.arange(n + 1) / n
            ang = a0 + t * da
            px = c[0] + r * np.cos(ang)
            py = c[1] + r * np.sin(ang)
            sl = s0 + t * L
        if xs:  # drop the joint sample repeated at the start of each piece
            px, py, sl = px[1:], py[1:], sl[1:]
            if px.size == 0:
                # zero-length piece: keep one sample so its leg appears in the profile
                px, py, sl = np.array([xs[-1][-1]]), np.array([ys[-1][-1]]), np.array([s0])
        xs.append(px)
        ys.append(py)
        ss.append(sl)
        legs.append(np.full(px.size, leg, dtype=np.int64))
        s0 = float(sl[-1]) if sl.size else s0
    return (np.concatenate(ss), np.concatenate(xs), np.concatenate(ys), np.concatenate(legs))


def _leg_groups(leg):
    """Sample indices of each leg, ascending: ``{leg: index array}``.

    One stable sort instead of a ``leg == k`` mask per leg (O(samples) rather than
    O(legs x samples)). Legs are almost always contiguous and in order; a turn arc flown before
    an in-place (zero-length) leg makes the next leg's samples non-contiguous, which the sort
    handles too.
    """
    n = leg.size
    if n == 0:
        return {}
    if (leg[1:] >= leg[:-1]).all():
        order = np.arange(n)
        sorted_leg = leg
    else:
        order = np.argsort(leg, kind="stable")
        sorted_leg = leg[order]
    keys, starts = np.unique(sorted_leg, return_index=True)
    ends = np.append(starts[1:], n)
    return {int(k): order[a:b] for k, a, b in zip(keys, starts, ends)}


def _vertical(wps, s, leg, seafloor, vehicle, cell_size, groups=None, leg_len_m=None):
    """Rate-limited vehicle depth along the samples; and the incline each leg demands (%)."""
    n = s.size
    rise = vehicle.max_rise_pct / 100.0
    desc = vehicle.max_descent_pct / 100.0
    if groups is None:
        groups = _leg_groups(leg)
    target = np.empty(n)
    for k, w in enumerate(wps):
        sel = groups.get(k)
        if sel is None:
            continue
        if w.mode == "altitude":
            target[sel] = seafloor[sel] - float(w.altitude_m)
        elif w.mode == "surface":
            target[sel] = 0.0
        else:
            target[sel] = float(w.depth_m)
    # Where the seafloor is unknown an altitude leg holds its last depth.
    bad = ~np.isfinite(target)
    if bad.any():
        idx = np.where(~bad, np.arange(n), 0)
        np.maximum.accumulate(idx, out=idx)
        target = np.where(bad, target[idx], target)
        target = np.where(np.isfinite(target), target, 0.0)
    # The dive at the start happens in place: the vehicle begins the first moving leg at the
    # depth the start asks for. Then a causal rate limiter along track.
    ds = np.diff(s, prepend=s[0])
    # samples of zero-length legs jump straight to their target (vertical moves in place)
    span = np.zeros(int(leg.max()) + 1 if n else 0)
    for k, sel in groups.items():
        span[k] = float(s[sel].max() - s[sel].min()) if sel.size > 1 else 0.0
    vertical_only = (span[leg] < ZERO_LENGTH_M) & (ds < 1e-12)
    out = []
    append = out.append
    cur = float(target[0]) if n else 0.0
    for t, step, jump in zip(target.tolist(), ds.tolist(), vertical_only.tolist()):
        if jump:
            cur = t
        else:
            lo = cur - rise * step
            hi = cur + desc * step
            cur = lo if t < lo else (hi if t > hi else t)
        append(cur)
    depth = np.array(out, dtype=float)
    # What the mission demands: the target profile's incline (%), per sample, over the
    # rulebook's baseline of along-track distance centred on it (limits.INCLINE_BASELINE_CELLS,
    # the scale the bathymetry resolves; what shorter bumps do to the altitude the rate-limited
    # replay catches), the turn arcs included; for depth legs, the change from the
    # previous leg's depth to this one over the leg's length.
    demanded = np.zeros(n)
    step = float(np.median(np.diff(s))) if n > 1 else 1.0
    # the rulebook's baseline, the planners' own (limits.incline_baseline_m, baseline_steps)
    window = int(baseline_steps(incline_baseline_m(cell_size), step))
    moving = ~vertical_only
    for k, w in enumerate(wps):
        sel = groups.get(k)
        if sel is None:
            continue
        sel = sel[moving[sel]]
        if sel.size < 2:
            continue
        if w.mode == "altitude":
            t = target[sel]
            ss = s[sel]
            w_ = min(window, sel.size - 1)
            dz = t[w_:] - t[:-w_]
            dd = ss[w_:] - ss[:-w_]
            g = np.where(dd > 1e-9, dz / np.maximum(dd, 1e-9), 0.0) * 100.0
            # each incline belongs to the middle of its baseline, so a finding is placed where
            # the slope is, not a baseline later
            h = w_ // 2
            demanded[sel[h:h + g.size]] = g
        elif w.mode == "depth" and k > 0:
            prev = _leg_start_depth(wps, k)
            if prev is None:
                continue
            # over the leg's waypoint-to-waypoint length: the turn arcs of the replay shorten
            # the flown track a little, but the commanded change is spread over the leg
            L = float(leg_len_m[k - 1]) if leg_len_m is not None else \
                float(s[sel[-1]] - s[max(sel[0] - 1, 0)])
            if L > ZERO_LENGTH_M:
                demanded[sel] = (float(w.depth_m) - prev) / L * 100.0
    return depth, demanded, leg


def _leg_start_depth(wps, k):
    """Commanded depth at the start of leg k (the previous waypoint's), or None if unknown."""
    p = wps[k - 1]
    if p.mode == "depth":
        return float(p.depth_m)
    if p.mode == "surface":
        return None  # the dive from the surface happens in place
    return None


def _vertical_only(wps, depth, s, groups, signed=False):
    """(leg, depth change) of each vertical-only (zero-length) leg after the first waypoint;
    the change is positive down when ``signed``, else its size."""
    out = []
    for k in range(1, len(wps)):
        sel = groups.get(k)
        if sel is not None and float(s[sel].max() - s[sel].min()) < ZERO_LENGTH_M:
            prev = depth[sel[0] - 1] if sel[0] > 0 else 0.0
            change = float(depth[sel[-1]]) - float(prev)
            out.append((k, change if signed else abs(change)))
    return out


def _vertical_only_distance(wps, depth, s, leg, groups=None):
    groups = _leg_groups(leg) if groups is None else groups
    total = 0.0
    for _, dz in _vertical_only(wps, depth, s, groups):
        total += dz
    return total


def bathymetry_for_mission(mission, path, values="auto", crs=None, margin_m=500.0, band=None):
    """Read only the part of the raster at ``path`` around ``mission`` (plus ``margin_m``;
    ``band``: the band of a raster of several, as ``Bathymetry.open`` takes it).

    A mission the raster does not cover at all, or one in the other hemisphere, is an
    InputError that says so.
    """

    ll = mission.lonlat()
    lon0, lat0 = float(ll[:, 0].min()), float(ll[:, 1].min())
    lon1, lat1 = float(ll[:, 0].max()), float(ll[:, 1].max())
    dlat = margin_m / 111_000.0
    dlon = margin_m / (111_000.0 * max(math.cos(math.radians((lat0 + lat1) / 2)), 0.05))
    area = (f"lonlat:{max(lon0 - dlon, -180)},{max(lat0 - dlat, -90)},"
            f"{min(lon1 + dlon, 180)},{min(lat1 + dlat, 90)}")
    try:
        return Bathymetry.open(path, values=values, crs=crs, area=area, band=band)
    except InputError as exc:
        if "does not overlap" not in str(exc):
            raise
    full = Bathymetry.open(path, values=values, crs=crs, band=band)
    _check_same_place(ll[:, 1], ll[:, 0], full)
    raise InputError(
        f"{path}: the bathymetry does not cover the mission at all (mission near "
        f"{float(np.median(ll[:, 1])):.5f}, {float(np.median(ll[:, 0])):.5f}); give the raster of the "
        "dive site")
