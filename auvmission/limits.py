"""The rulebook: one declaration of every limit a mission is held to, read by both sides.

Two parts of the package decide whether a mission is safe to fly: the planners' checks
(:class:`auvmission.motion.constraints.Constraints`, which refuse a leg while a plan is searched
and report on a finished path) and the pre-dive validator (:mod:`auvmission.predive.validate`,
which replays any mission file with its turn arcs and vertical motion, the second opinion). Both
take their rule ids, severities, texts and the definitions of the measured quantities from
here, so a limit cannot mean one thing to the planner and another to the validator:

* :data:`LIMITS`: one :class:`Limit` per rule, in the planner's check order. A planner's rejection
  reason *is* the rule id (``Constraints.REASONS`` is derived from the rows with a ``code``), and
  the validator's ``RULES`` (:mod:`auvmission.mission.findings`) is derived from all rows.
* The shared definitions: :func:`baseline_steps` (rise and descent are measured over the same
  along-track baseline, :data:`INCLINE_BASELINE_CELLS` cells), :func:`turn_limit_rad` (the
  sharpest corner a turn arc can fly), :func:`launch_allowed_m`; the recovery allowance is
  :meth:`auvmission.motion.field.Drift.recovery_allowed_m`.
* The planner's margins: :data:`INCLINE_MARGIN` on the incline limits (the replay samples more
  finely and cuts corners on turn arcs); the waypoint tolerance added to every zone and area
  clearance (a turn arc strays at most that far from its corner).

A row whose ``planner`` is None is one only the validator can measure (the replay's altitude,
the payload); its ``planner`` text is replaced by ``why_no_planner_check``, which says what
keeps plans clear of it. File rules (``kind == "file"``) are about what a mission file says
rather than where the vehicle goes; the format modules raise them
(:mod:`auvmission.formats.lint`). Every ``kind == "vehicle"`` row has a conformance test
(``tests/test_limits.py``): a mission that breaks exactly that limit is refused by both sides
under the row's rule id, and its clean twin passes both.

A leaf module: it imports nothing else of the package.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

ERROR = "error"
WARNING = "warning"

#: Fraction of the vehicle's incline limits that plans may use: the replay samples the track
#: more finely than the planners (1 m or half a cell against half a cell) and flies each corner
#: on its turn arc, a shorter way over about the same change of depth.
INCLINE_MARGIN = 0.9
#: Fraction of the battery above its reserve that a planned path may use (the planners' energy
#: is the validator's duration model on the straight legs; the margin covers rounding).
ENERGY_MARGIN = 0.99
#: Along-track baseline, in cells, over which rise and descent are measured by both sides: the
#: scale the raster resolves. Over shorter baselines the slope of a bilinear surface jumps at
#: every cell edge; over longer ones a step of one cell reads as half its slope, which the
#: vehicle cannot climb (the replay's rate limiter then loses the altitude).
INCLINE_BASELINE_CELLS = 1.0


@dataclass(frozen=True)
class Limit:
    """One rule: its id, severity, the profile fields it reads, how each side checks it, the
    planner's margin and the text users see."""

    rule: str
    severity: str
    #: the vehicle-profile fields (``VehicleProfile`` attributes) the limit reads
    fields: tuple
    #: how the planners check it (None: they cannot; see ``why_no_planner_check``)
    planner: str | None
    #: how the validator measures it on the replayed track
    validator: str
    #: what the planners keep in hand so that what they plan passes the validator
    margin: str
    #: one line for users: what a finding of this rule means
    text: str
    #: plain words for a point or leg the planner refuses under this rule
    reason_text: str = ""
    #: the planners' numeric reason code (``Constraints``, the compiled kernels); None for rules
    #: the planners check on a whole path only
    code: int | None = None
    why_no_planner_check: str = ""
    kind: str = "vehicle"


_SAMPLES = "samples half a cell apart along each leg"
_REPLAY = "the replayed track, turn arcs included, sampled every 1 m or half a cell"

LIMITS = (
    Limit("outside_operating_area", ERROR, ("waypoint_tolerance_m",),
          f"every point of a leg ({_SAMPLES}) in the survey area; the exact leg's clearance from "
          "the operating area's boundary at least the waypoint tolerance plus the drift radius",
          f"{_REPLAY}, against the operating area's polygon (shapely)",
          "the waypoint tolerance from the boundary (a turn arc strays at most that far)",
          "the track leaves the operating area", "outside the survey area", code=1),
    Limit("seafloor_unknown", ERROR, (),
          f"a finite bilinear depth at {_SAMPLES}",
          f"a finite bilinear depth at every sample of {_REPLAY}",
          "the seafloor within the drift radius must be known too (unsafe_within_drift)",
          "seafloor unknown under the track (outside the raster or nodata)",
          "on land or in nodata", code=2),
    Limit("shallower_than_operating", WARNING, ("survey_altitude_m", "min_operating_depth_m"),
          f"seafloor depth at least survey_altitude_m + min_operating_depth_m at {_SAMPLES}",
          "the replayed vehicle depth on survey legs at least min_operating_depth_m",
          "none needed: the planners refuse what the validator warns of",
          "vehicle shallower than its minimum operating depth",
          "too shallow for the survey altitude and the minimum operating depth", code=3),
    Limit("depth_beyond_rating", ERROR, ("max_depth_m", "survey_altitude_m"),
          f"seafloor depth at most max_depth_m + survey_altitude_m at {_SAMPLES}",
          "the replayed vehicle depth at most max_depth_m",
          "the deepest seafloor within the drift radius too (unsafe_within_drift)",
          "vehicle depth beyond its rated depth",
          "deeper than the vehicle's rated depth allows", code=4),
    Limit("leg_too_long", ERROR, ("max_leg_length_m",),
          "each leg at most max_leg_length_m", "each leg of the file at most max_leg_length_m "
          "(1 cm of slack for the file's coordinate precision)", "none needed: the same length",
          "leg longer than the vehicle's software accepts", "longer than the vehicle accepts",
          code=5),
    Limit("turn", WARNING, ("cruise_speed_m_s", "max_turn_rate_deg_s", "waypoint_tolerance_m"),
          "the heading change at each waypoint at most turn_limit_rad(r, tolerance, legs)",
          "turn_limit_rad on the file's waypoints; the arc is then flown in the replay (a corner "
          "beyond it is flown as a pivot)",
          "none needed: the same definition; the planners hold each turn to the leg after it "
          "(the search knows no other), the validator also to the leg before it (a turn that "
          "does not fit there is this warning, flown as a pivot)",
          "turn the vehicle cannot make within the waypoint tolerance",
          "a turn sharper than the vehicle can fly within its waypoint tolerance", code=6),
    Limit("rise_too_steep", ERROR, ("max_rise_pct", "survey_altitude_m"),
          "the rise of the terrain-following depth over INCLINE_BASELINE_CELLS cells "
          f"({_SAMPLES}) at most INCLINE_MARGIN x max_rise_pct",
          f"the same incline of the commanded depth on {_REPLAY}",
          "INCLINE_MARGIN (10 % of the limit)",
          "profile rises more steeply than the vehicle can climb",
          "the seafloor rises more steeply than the vehicle can climb", code=7),
    Limit("descent_too_steep", ERROR, ("max_descent_pct", "survey_altitude_m"),
          "the descent of the terrain-following depth over INCLINE_BASELINE_CELLS cells "
          f"({_SAMPLES}) at most INCLINE_MARGIN x max_descent_pct",
          f"the same incline of the commanded depth on {_REPLAY}",
          "INCLINE_MARGIN (10 % of the limit)",
          "profile descends more steeply than the vehicle can dive",
          "the seafloor falls more steeply than the vehicle can dive", code=8),
    Limit("inside_no_go_zone", ERROR, ("zone_buffer_m", "waypoint_tolerance_m"),
          "the exact leg's clearance from every zone's buffer at least the waypoint tolerance "
          "plus the drift radius (a rasterised clearance as a pre-filter)",
          f"{_REPLAY}, against each zone buffered by zone_buffer_m (shapely)",
          "the waypoint tolerance (a turn arc strays at most that far from its corner)",
          "the track comes within a no-go zone's buffer",
          "inside a no-go zone's buffer or outside the operating area", code=9),
    Limit("unsafe_within_drift", ERROR,
          ("nav_drift_pct", "initial_position_error_m", "survey_altitude_m",
           "min_operating_depth_m", "max_depth_m"),
          "within the drift radius r(s) of every sample the seafloor known, deep enough and not "
          "too deep, and no zone or area boundary",
          "the same corridor around every sample of the replayed track",
          "the radius at each leg's end (the largest on it) for the whole leg",
          "within the navigation-drift radius of the track the seafloor is unknown or too "
          "shallow, or a zone or the area's boundary is that close",
          "too close to unsurveyed, shallow or deep seafloor for the position uncertainty",
          code=10),
    Limit("recovery_position", ERROR,
          ("waypoint_tolerance_m", "nav_drift_pct", "initial_position_error_m"),
          "while searching, no leg after which the rest of the budget cannot reach the recovery "
          "point; a finished path ends within Drift.recovery_allowed_m of it",
          "the last waypoint within Drift.recovery_allowed_m of the recovery point, with the "
          "drift radius at the end of the replayed track",
          "the allowance for a dive as long as the budget (the drift radius never grows past it)",
          "the mission does not end within the recovery radius, the navigation drift at the end "
          "included where the radius leaves room for it",
          "no way back to the recovery point within the budget", code=11),
    Limit("launch_position", ERROR, ("initial_position_error_m", "waypoint_tolerance_m"),
          "a path starts within launch_allowed_m of the launch (planners start at it)",
          "the start (a MAVLink file's home, else the first waypoint) within launch_allowed_m",
          "none needed: plans start at the launch itself",
          "the mission does not start at the launch (farther than the vehicle's initial "
          "position error)", "not at the launch"),
    Limit("energy_reserve", ERROR,
          ("endurance_m", "battery_capacity_wh", "cruise_power_w", "hotel_power_w",
           "reserve_fraction", "cruise_speed_m_s", "payload"),
          "the budget at most plannable_length_m (the usable endurance less the payload's "
          "draw); a finished path's energy (energy.path_energy: its legs, stops, dive and "
          "surfacing) within ENERGY_MARGIN of the battery above its reserve",
          "the replayed dive's time and energy (turns, stops, the dive and the surfacing) "
          "against the battery less its reserve",
          "ENERGY_MARGIN (1 % of the battery above the reserve)",
          "the dive's energy eats into the battery's reserve",
          "longer than the vehicle's usable endurance"),
    Limit("grounding", ERROR, ("survey_altitude_m", "max_rise_pct", "max_descent_pct"),
          None, "the rate-limited replayed depth reaches the seafloor (altitude at or below 0)",
          "", "the vehicle reaches the seafloor (altitude at or below 0)",
          why_no_planner_check="plans fly at survey_altitude_m and within the incline limits "
          "(rise_too_steep, descent_too_steep), so the replay never loses the altitude"),
    Limit("altitude_below_min", ERROR,
          ("min_safe_altitude_m", "survey_altitude_m", "max_rise_pct", "max_descent_pct"),
          None, "the rate-limited replayed altitude below min_safe_altitude_m", "",
          "altitude below the vehicle's minimum safe altitude",
          why_no_planner_check="plans fly at survey_altitude_m, which the profile loader holds "
          "at or above min_safe_altitude_m, and within the incline limits"),
    Limit("imaging_altitude", WARNING, ("survey_altitude_m", "payload"),
          None, "over an imaged leg the replayed altitude inside the payload's valid band", "",
          "over an imaged leg the altitude leaves the band where the images overlap and are "
          "usable",
          why_no_planner_check="plans image at survey_altitude_m, which the profile loader "
          "holds inside the payload's band"),
    Limit("payload_switching", WARNING, ("payload",),
          None, "the payload on over survey legs and off over transits (legs with length)", "",
          "the imaging payload is off over a survey leg or on over a transit",
          why_no_planner_check="the export switches the payload by each leg's kind"),
    # what a mission file says, whatever the track: raised by the formats' rules
    Limit("format", ERROR, (), None, "rules of the vehicle software (formats.lint)", "",
          "file breaks a rule the vehicle's software enforces", kind="file",
          why_no_planner_check="a file rule: the writers follow it"),
    Limit("ignored_item", WARNING, (), None, "items the vehicle software skips", "",
          "item the vehicle's software accepts but silently ignores", kind="file",
          why_no_planner_check="a file rule: the writers never emit such items"),
    Limit("camera_trigger", WARNING, ("payload",), None,
          "camera commands against what the firmware runs", "",
          "a camera command the vehicle's firmware cannot run, or reads as a different trigger "
          "distance", kind="file",
          why_no_planner_check="a file rule: the writers emit whole metres"),
    Limit("zero_length_leg", WARNING, (), None, "legs shorter than 1 cm away from the ends", "",
          "zero-length leg", kind="file", why_no_planner_check="a file rule"),
    Limit("duplicate_waypoint", WARNING, (), None, "survey waypoints repeated", "",
          "duplicate waypoint", kind="file", why_no_planner_check="a file rule"),
)

#: Every row by its rule id.
BY_RULE = {lim.rule: lim for lim in LIMITS}
#: The planners' reason codes 1..n, in their check order: ``REASONS[code - 1]`` is the rule id.
REASONS = tuple(lim.rule for lim in sorted((x for x in LIMITS if x.code is not None),
                                           key=lambda x: x.code))
#: ``rule -> (severity, text)``: the validator's rule table.
RULES = {lim.rule: (lim.severity, lim.text) for lim in LIMITS}


def _check_table() -> None:
    codes = sorted(x.code for x in LIMITS if x.code is not None)
    if codes != list(range(1, len(codes) + 1)):
        raise AssertionError(f"limits: reason codes must be 1..n without gaps, not {codes}")
    if len(BY_RULE) != len(LIMITS):
        raise AssertionError("limits: a rule id is declared twice")
    for x in LIMITS:
        if x.planner is None and not x.why_no_planner_check:
            raise AssertionError(f"limits: {x.rule} has no planner check and does not say why")


_check_table()


def reason_text(rule: str) -> str:
    """Plain words for a point the planner refuses under ``rule`` (the id itself if none)."""
    lim = BY_RULE.get(rule)
    return lim.reason_text if lim is not None and lim.reason_text else rule


def baseline_steps(baseline_m, step_m):
    """Sample steps spanning the incline baseline ``baseline_m`` at sample step ``step_m``: the
    nearest whole number, at least 1 (scalar or array; a zero or undefined step gives 1). The
    planners and the validator both measure rise and descent over this many steps."""
    with np.errstate(divide="ignore", invalid="ignore"):
        k = np.rint(np.asarray(baseline_m, dtype=float) / np.asarray(step_m, dtype=float))
    k = np.where(np.isfinite(k), k, 1)
    out = np.maximum(k, 1).astype(np.int64)
    return int(out) if out.ndim == 0 else out


#: Slack on the turn limit (radians): a heading computed from a file's millimetre coordinates
#: over a leg of a metre is good to about this; a corner planned exactly at the limit is not a
#: finding.
TURN_TOLERANCE_RAD = 1e-3
#: The longest step (m) between the seafloor samples either side takes along a track.
SAMPLE_STEP_MAX_M = 1.0


def sample_spacing_m(cell_size_m: float) -> float:
    """The spacing of the seafloor samples along a track, the same for the planners' leg checks
    and the validator's replay: 1 m or half a cell, whichever is finer. The same samples give the
    same rises and descents: at half a cell on a 5 m raster the planners' windows of one cell
    fall between the replay's and miss slopes it finds."""
    return min(SAMPLE_STEP_MAX_M, float(cell_size_m) / 2.0)


def incline_baseline_m(cell_size_m: float) -> float:
    """The along-track baseline (m) of the rise and descent rules on a raster of this cell."""
    return INCLINE_BASELINE_CELLS * float(cell_size_m)


def turn_limit_rad(radius_m: float, tolerance_m: float, *leg_lengths_m) -> float:
    """The largest heading change (radians) a vehicle with minimum turn radius ``radius_m`` can
    fly at a waypoint between legs of ``leg_lengths_m`` (the incoming and the outgoing; either
    may be left out when unknown): on an arc of radius ``r`` inscribed in the corner, which
    starts ``r tan(a/2)`` before the waypoint (within half of each leg) and passes
    ``r (1/cos(a/2) - 1)`` from it (within the waypoint tolerance ``t``). So
    ``a <= 2 min(atan(L / 2r), acos(r / (r + t)))`` with ``L`` the shorter leg. A vehicle that
    turns on the spot (``r`` = 0) can fly any corner."""
    r = float(radius_m)
    if r <= 0:
        return math.pi
    limit = 2.0 * math.acos(r / (r + float(tolerance_m)))
    for length in leg_lengths_m:
        if length is not None and math.isfinite(length):
            limit = min(limit, 2.0 * math.atan(float(length) / (2.0 * r)))
    return limit


def launch_allowed_m(vehicle) -> float:
    """How far from the launch a mission may start: the vehicle's initial position error, never
    less than its waypoint tolerance (a nearer start is the launch as far as it can tell)."""
    return max(float(getattr(vehicle, "initial_position_error_m", 0.0) or 0.0),
               float(vehicle.waypoint_tolerance_m))
