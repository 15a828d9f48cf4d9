"""The rulebook's conformance test: every ``kind == "vehicle"`` row of
:data:`auvmission.limits.LIMITS` has one crafted case, a path or mission that breaks exactly that
limit and its clean twin, and both sides of the package agree on it under the row's rule id.

* Rows with a planner check: the planners' path check (:meth:`Constraints.path_valid`) refuses
  the bad path under the rule, and the pre-dive validator (:func:`validate`) refuses the same
  path flown as a mission (:meth:`Mission.from_plan`, altitude mode at the survey altitude; a
  mission flying the path's own waypoints where ``from_plan`` would repair the very thing the
  case breaks) with a finding of the rule; the clean twin passes both.
* Rows the planners cannot check (``planner is None``): a hand-built mission fires the rule in
  the validator and its twin does not; no planner reason code has the rule's name.
* At the edges (off the raster, a zone within the drift radius, the drift corridor's width, the
  energy's overheads, one-cell steps): the planners are never looser than the validator, name
  what they refuse with the validator's rule ids, and refuse more only by their declared margin.
* The meta test: the rule ids with a case are exactly the table's vehicle rows.
* The table's consistency: the planners' reason codes, the compiled kernels' codes, the
  validator's rule table and the profile fields the rows name.

Sites are 60 x 60 cells of 10 m (600 m square), one terrain per case, built once per module.
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import numpy as np
import pytest
from affine import Affine
from shapely.geometry import box

from auvmission import limits
from auvmission.core.geo import to_lonlat
from auvmission.mission import findings
from auvmission.mission.model import Mission
from auvmission.motion import constraints as constraints_module
from auvmission.motion import kernels
from auvmission.motion.constraints import Constraints
from auvmission.motion.field import FieldGeometry, Zone
from auvmission.planners.plan import SurveyPlan
from auvmission.predive.validate import validate
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.vehicle.profile import load_vehicle

CELL = 10.0
ROWS = COLS = 60
SIZE = CELL * ROWS  # 600 m square
X0, Y0 = 358000.0, 4680000.0  # the site's south-west corner
CRS = "EPSG:32619"
DEPTH = 20.0  # the seafloor of every site away from its feature
Y_LINE = 300.0  # the survey line of most cases runs east along the site's middle

VEHICLE_RULES = tuple(lim.rule for lim in limits.LIMITS if lim.kind == "vehicle")
ERRORS = {lim.rule for lim in limits.LIMITS if lim.severity == limits.ERROR}


# ---------------------------------------------------------------------- sites and vehicles
def xy(*offsets):
    """Projected points from (x, y) offsets (m) from the site's south-west corner."""
    return np.array([[X0 + a, Y0 + b] for a, b in offsets], dtype=float)


def site(depth_fn):
    """A 60 x 60 site whose seafloor depth at each cell centre is ``depth_fn(x, y)`` (offsets
    from the south-west corner, metres; NaN: nodata)."""
    r, c = np.mgrid[0:ROWS, 0:COLS]
    xo = (c + 0.5) * CELL
    yo = (ROWS - r - 0.5) * CELL
    depth = np.asarray(depth_fn(xo, yo), dtype=float)
    return Bathymetry.from_array(depth, Affine(CELL, 0, X0, 0, -CELL, Y0 + SIZE), CRS)


def ramp(x0, x1, d0, d1):
    """Depth ``d0`` west of ``x0``, ``d1`` east of ``x1``, a plane in between (1-d in x)."""
    def fn(x, y):
        t = np.clip((x - x0) / (x1 - x0), 0.0, 1.0)
        return d0 + (d1 - d0) * t
    return fn


def mesa(x0, x1, top, slope=0.10):
    """``DEPTH`` around, ``top`` between ``x0`` and ``x1`` (all y), with sides at ``slope``."""
    run = (DEPTH - top) / slope

    def fn(x, y):
        up = ramp(x0 - run, x0, DEPTH, top)(x, y)
        down = ramp(x1, x1 + run, top, DEPTH)(x, y)
        return np.where(x <= x0, up, np.where(x >= x1, down, top))
    return fn


def flat(x, y):
    return np.full_like(x, DEPTH, dtype=float)


@functools.lru_cache(maxsize=None)
def terrain(name):
    """The cases' terrains, each built once."""
    if name == "flat":
        return site(flat)
    if name == "hole":  # a 40 m x 40 m nodata hole centred at (300, 300)
        def holed(x, y):
            d = flat(x, y)
            d[(np.abs(x - 300) < 20) & (np.abs(y - 300) < 20)] = np.nan
            return d
        return site(holed)
    if name.startswith("mesa"):  # "mesa4": a shelf at 4 m from x = 300 to 400
        return site(mesa(300.0, 400.0, float(name[4:])))
    if name.startswith("basin"):  # "basin40": 40 m from x = 400 east, a 10 % slope down to it
        deep = float(name[5:])
        return site(ramp(400.0 - (deep - DEPTH) / 0.10, 400.0, DEPTH, deep))
    if name.startswith("step"):  # "step2.6": 2.6 m shallower from the cell centre x = 305 east
        h = float(name[4:])
        return site(lambda x, y: np.where(x >= 300.0, DEPTH - h, DEPTH))
    if name.startswith("rise") or name.startswith("fall"):  # "rise17": 17 % from x = 250 to 300
        pct = float(name[4:]) / 100.0
        sign = -1.0 if name.startswith("rise") else 1.0
        return site(ramp(250.0, 300.0, DEPTH, DEPTH + sign * pct * 50.0))
    raise KeyError(name)


@functools.lru_cache(maxsize=None)
def sparus():
    return load_vehicle("sparus2")


def vehicle(**kw):
    """The Sparus II without navigation drift (the rules one at a time: the drift has a case of
    its own), with ``kw`` changed."""
    base = dict(nav_drift_pct=0.0, initial_position_error_m=0.0)
    base.update(kw)
    return dataclasses.replace(sparus(), **base)


def battery(v, wh):
    """``v`` with a ``wh`` battery, its endurance (the planners' budget) to match."""
    power = v.cruise_power_w + v.hotel_power_w
    return dataclasses.replace(v, battery_capacity_wh=wh,
                               endurance_m=wh * 3600.0 / power * v.cruise_speed_m_s)


# ---------------------------------------------------------------------- missions
def flown(points, v, modes=None, imaging=None):
    """A mission flying the waypoints ``points`` (projected, (n, 2)) as ``Mission.from_plan``
    lays one out: the start at the surface above the first, the dive to it (transit), survey
    legs, the surfacing at the last. ``modes``: ``(mode, value)`` of each waypoint (default:
    altitude mode at the survey altitude); ``imaging``: whether the payload is on over the survey
    legs (default: yes, where the vehicle has one)."""
    pts = np.asarray(points, dtype=float)
    modes = modes or [("altitude", v.survey_altitude_m)] * len(pts)
    lon, lat = to_lonlat(CRS, pts[:, 0], pts[:, 1])
    recs = [dict(lat=lat[0], lon=lon[0], mode="surface", kind="start")]
    for k, ((mode, value), lo, la) in enumerate(zip(modes, lon, lat)):
        rec = dict(lat=la, lon=lo, mode=mode, kind="transit" if k == 0 else "survey")
        rec["depth_m" if mode == "depth" else "altitude_m"] = float(value)
        recs.append(rec)
    recs.append(dict(lat=lat[-1], lon=lon[-1], mode="surface", kind="end"))
    on = (v.payload is not None) if imaging is None else imaging
    for r in recs:
        r.update(speed_m_s=v.cruise_speed_m_s, tolerance_m=v.waypoint_tolerance_m)
        if v.payload is not None:
            r["imaging"] = bool(on) and r["kind"] == "survey"
    return Mission.from_lonlat(recs, crs=CRS, vehicle=v.name)


@dataclass
class Case:
    """One side of a pair: a path (offsets from the site's corner) over a terrain for a vehicle,
    with the field, launch and recovery both sides are given."""

    terrain: str
    path: tuple
    vehicle: object = None
    field: object = None
    launch: tuple | None = None
    recover: tuple | None = None
    recover_radius_m: float | None = None
    #: fly the path's own waypoints (``flown``) rather than ``Mission.from_plan``'s mission
    direct: bool = False
    #: a hand-built mission (the validator-only rules): (modes, imaging) for ``flown``
    modes: list | None = None
    imaging: bool | None = None
    #: other rules the bad case is known to fire besides its own (warnings that follow from it)
    also: frozenset = frozenset()

    def __post_init__(self):
        self.vehicle = self.vehicle or vehicle()

    @property
    def bathymetry(self):
        return terrain(self.terrain)

    @property
    def points(self):
        return xy(*self.path)

    def _ends(self):
        return dict(launch=None if self.launch is None else xy(self.launch)[0],
                    recover=None if self.recover is None else xy(self.recover)[0],
                    recover_radius_m=self.recover_radius_m)

    def planner(self):
        """``(ok, rules)`` of the planners' path check."""
        c = Constraints(self.bathymetry, self.vehicle, field=self.field)
        ok, failures = c.path_valid(self.points, **self._ends())
        return ok, [rule for _, rule in failures]

    def mission(self):
        if self.direct or self.modes is not None or self.imaging is not None:
            return flown(self.points, self.vehicle, self.modes, self.imaging)
        plan = SurveyPlan(self.points, CRS, vehicle=self.vehicle.name)
        return Mission.from_plan(plan, self.vehicle, self.bathymetry)

    def validator(self):
        return validate(self.mission(), self.bathymetry, self.vehicle, field=self.field,
                        **self._ends())


def line(*xs, y=Y_LINE):
    return tuple((x, y) for x in xs)


def area_field(v, area=None, zones=()):
    return FieldGeometry(crs=CRS, area=area, zones=tuple(zones), buffer_m=v.zone_buffer_m)


# ---------------------------------------------------------------------- the cases
# Each returns (bad, clean). The sparus2 numbers: survey altitude 3 m, minimum operating depth
# 2 m, rated 200 m, rise 15 % (the planners 13.5 %), descent 30 % (27 %), turn radius 5.73 m,
# waypoint tolerance 3 m (the sharpest corner 97.9 deg), legs to 750 m, zone buffer 10 m, drift
# 5 m + 1 % of the distance flown (off but in the drift case), imaging band 3 m to 6 m.
def case_outside_operating_area():
    v = vehicle()
    fg = area_field(v, area=box(X0 + 50, Y0 + 50, X0 + 550, Y0 + 550))
    # the bad line runs 20 m out of the area (still over the raster), the twin stops 50 m short
    return (Case("flat", line(100, 570), v, field=fg),
            Case("flat", line(100, 500), v, field=fg))


def case_seafloor_unknown():
    # straight over a 40 m nodata hole; the twin passes 100 m south of it
    return (Case("hole", line(100, 500)), Case("hole", line(100, 500, y=200.0)))


def case_shallower_than_operating():
    # a shelf at 4 m (the vehicle 1 m deep, under its 2 m); the twin's shelf is at 6 m (3 m deep)
    return (Case("mesa4", line(100, 500)), Case("mesa6", line(100, 500)))


def case_depth_beyond_rating():
    # rated 30 m: a 40 m basin takes the vehicle 37 m deep, a 32 m one 29 m. Flown on its own
    # waypoints: from_plan flies a leg over water deeper than the rating in depth mode, at it
    v = vehicle(max_depth_m=30.0)
    return (Case("basin40", line(100, 500), v, direct=True),
            Case("basin32", line(100, 500), v, direct=True))


def case_leg_too_long():
    # legs to 200 m: one 300 m leg; the twin splits it in two. Flown on its own waypoints:
    # from_plan splits a leg longer than the vehicle accepts
    v = vehicle(max_leg_length_m=200.0)
    return (Case("flat", line(100, 400), v, direct=True),
            Case("flat", line(100, 250, 400), v, direct=True))


def case_turn():
    # back on itself (166 deg at the corner); the twin turns 90 deg
    return (Case("flat", ((100, 300), (400, 300), (150, 240))),
            Case("flat", ((100, 300), (400, 300), (400, 100))))


def case_rise_too_steep():
    # a 17 % rise over 50 m (the vehicle climbs 15 %: it loses 1 m of altitude on it, under the
    # imaging band's 3 m); the twin's 12 % rise is within the planners' 13.5 %
    return (Case("rise17", line(100, 500), also=frozenset({"imaging_altitude"})),
            Case("rise12", line(100, 500)))


def case_descent_too_steep():
    # a 33 % fall over 50 m (the vehicle dives 30 %: 1.5 m higher at its foot, inside the band);
    # the twin's 25 % is within the planners' 27 %
    return (Case("fall33", line(100, 500)), Case("fall25", line(100, 500)))


def case_inside_no_go_zone():
    v = vehicle()
    zone = Zone("mooring", box(X0 + 280, Y0 + 290, X0 + 320, Y0 + 330))
    fg = area_field(v, zones=[zone])
    # the bad line crosses the zone; the twin passes 60 m south of its 10 m buffer
    return (Case("flat", line(100, 500), v, field=fg),
            Case("flat", line(100, 500, y=220.0), v, field=fg))


def case_unsafe_within_drift():
    v = sparus()  # the drift on: 5 m + 1 % of the distance flown
    # the line passes 15 m south of the hole's southern cell centres (5 m south of where its
    # bilinear seafloor turns unknown): the seafloor within the drift radius (7 m there) is
    # unknown though the track's own is known. The twin passes 105 m south.
    return (Case("hole", line(100, 500, y=270.0), v), Case("hole", line(100, 500, y=180.0), v))


def case_recovery_position():
    # recovered at the line's end (the default radius, the waypoint tolerance); the bad line
    # stops 100 m short of it
    return (Case("flat", line(100, 400), recover=(500, Y_LINE)),
            Case("flat", line(100, 500), recover=(500, Y_LINE)))


def case_launch_position():
    # launched at (100, 300); the bad line starts 100 m east of it
    return (Case("flat", line(200, 500), launch=(100, Y_LINE)),
            Case("flat", line(100, 500), launch=(100, Y_LINE)))


def case_energy_reserve():
    # a 30 Wh battery: 494 m of usable endurance; the bad path flies 800 m, the twin 200 m
    v = battery(vehicle(), 30.0)
    return (Case("flat", ((100, 300), (500, 300), (500, 500), (300, 500)), v),
            Case("flat", line(100, 300), v))


def case_grounding():
    # depth mode at 20.5 m over the 20 m seafloor; the twin at 17 m (no payload: the imaging
    # band is a rule of its own)
    v = vehicle(payload=None)
    pts = line(100, 500)
    return (Case("flat", pts, v, modes=[("depth", 20.5)] * 2),
            Case("flat", pts, v, modes=[("depth", 17.0)] * 2))


def case_altitude_below_min():
    # depth mode at 19 m over 20 m: 1 m of altitude, under the 1.5 m minimum; the twin at 17 m
    v = vehicle(payload=None)
    pts = line(100, 500)
    return (Case("flat", pts, v, modes=[("depth", 19.0)] * 2),
            Case("flat", pts, v, modes=[("depth", 17.0)] * 2))


def case_imaging_altitude():
    # imaging at 8 m altitude, above the payload's 6 m; the twin at the survey altitude, 3 m
    pts = line(100, 500)
    return (Case("flat", pts, modes=[("altitude", 8.0)] * 2),
            Case("flat", pts, modes=[("altitude", 3.0)] * 2))


def case_payload_switching():
    # the payload off over the survey legs; the twin has it on
    pts = line(100, 300, 500)
    return (Case("flat", pts, imaging=False), Case("flat", pts, imaging=True))


CASES = {
    "outside_operating_area": case_outside_operating_area,
    "seafloor_unknown": case_seafloor_unknown,
    "shallower_than_operating": case_shallower_than_operating,
    "depth_beyond_rating": case_depth_beyond_rating,
    "leg_too_long": case_leg_too_long,
    "turn": case_turn,
    "rise_too_steep": case_rise_too_steep,
    "descent_too_steep": case_descent_too_steep,
    "inside_no_go_zone": case_inside_no_go_zone,
    "unsafe_within_drift": case_unsafe_within_drift,
    "recovery_position": case_recovery_position,
    "launch_position": case_launch_position,
    "energy_reserve": case_energy_reserve,
    "grounding": case_grounding,
    "altitude_below_min": case_altitude_below_min,
    "imaging_altitude": case_imaging_altitude,
    "payload_switching": case_payload_switching,
}

def _describe(rep):
    return "\n" + rep.to_text()


@pytest.mark.parametrize("rule", VEHICLE_RULES)
def test_each_limit_is_refused_by_both_sides_and_its_twin_passes(rule):
    if rule not in CASES:
        pytest.fail(f"the rulebook's row {rule!r} has no conformance case: add one to CASES")
    lim = limits.BY_RULE[rule]
    bad, clean = CASES[rule]()
    rep = bad.validator()
    fired = rep.rules_fired()
    assert rule in fired, f"the validator misses {rule}:" + _describe(rep)
    assert fired - {rule} <= bad.also, f"the validator fires more than {rule}:" + _describe(rep)
    assert all(f.severity == lim.severity for f in rep.findings if f.rule == rule)
    twin = clean.validator()
    assert rule not in twin.rules_fired(), f"the clean twin fires {rule}:" + _describe(twin)
    assert twin.findings == [], "the clean twin is not clean:" + _describe(twin)
    if lim.planner is None:
        assert rule not in limits.REASONS and rule not in constraints_module.REASONS
        return
    ok, reasons = bad.planner()
    assert not ok and rule in reasons, f"the planners miss {rule}: {reasons}"
    assert set(reasons) == {rule}, f"the planners refuse more than {rule}: {reasons}"
    ok, reasons = clean.planner()
    assert ok, f"the planners refuse the clean twin of {rule}: {reasons}"


# ---------------------------------------------------------------------- at the edges
# Paths at the edges of the rules, where the two sides measure the same limit in different ways
# (the planners on straight legs and cell windows, the validator on the replayed track).
def lawnmower(lines, spacing=12.0):
    """East-west lines 560 m long, ``spacing`` apart, from the site's south-west."""
    pts = []
    for i in range(lines):
        y = 20.0 + i * spacing
        pts += [(20.0, y), (580.0, y)] if i % 2 == 0 else [(580.0, y), (20.0, y)]
    return tuple(pts)


def edge_off_the_raster():
    # a mission file whose line runs 40 m past the raster's east edge
    return Case("flat", line(100, 640), direct=True)


def edge_zone_within_the_drift_radius():
    # drift on (7 m at the zone); the line passes 4 m outside a zone's 10 m buffer
    v = sparus()
    zone = Zone("mooring", box(X0 + 280, Y0 + 320, X0 + 320, Y0 + 360))
    return Case("flat", line(100, 500, y=306.0), v, field=area_field(v, zones=[zone]))


def edge_drift_corridor_width():
    # drift on; the line passes 30 m south of the hole's cell centres (20 m from its bilinear
    # nodata), beyond the validator's reach (r + sqrt(2) cell = 7 + 14.1 m there)
    return Case("hole", line(100, 500, y=255.0), sparus())


def edge_energy_overheads():
    # the Sparus II's own battery (drift off): 37 lines, 21152 m, 91.8 % of the 23040 m usable
    # endurance
    return Case("flat", lawnmower(37))


def edge_short_bump(rise_pct, step_m):
    def build():
        # a one-cell step: the seafloor rises step_m over the 10 m between two cell centres
        return Case(f"step{step_m:g}", line(100, 500), vehicle(max_rise_pct=rise_pct))
    return build


#: name -> (case, what it checks)
EDGES = {
    "off_the_raster": (
        edge_off_the_raster,
        "a mission file leaving the raster (40 m past its edge): seafloor_unknown to both (the "
        "row's text: 'outside the raster or nodata')"),
    "zone_within_the_drift_radius": (
        edge_zone_within_the_drift_radius,
        "a track 4 m outside a no-go zone's 10 m buffer with a 7 m drift radius: the margin "
        "(the 3 m waypoint tolerance) is kept, the drift radius reaches the buffer: "
        "unsafe_within_drift to both"),
    "drift_corridor_width": (
        edge_drift_corridor_width,
        "a line 30 m from nodata cell centres (drift radius 7 m there, 9 m at the leg's end): "
        "the planners' square corridor of whole cells refuses it, the validator's reach "
        "(r + sqrt(2) cell = 21 m) passes it; the planners' declared margin"),
    "energy_overheads": (
        edge_energy_overheads,
        "a 21152 m path (91.8 % of the Sparus II's 23040 m at cruise draw): with the payload's "
        "20 W, the dive, the surfacing and the stops it takes 81.6 % of the battery against "
        "80 % usable: energy_reserve to both"),
    "short_bump_imaging": (
        edge_short_bump(15.0, 2.6),
        "a 2.6 m one-cell step (26 % over the one-cell baseline): rise_too_steep to both (the "
        "validator also finds the dip below the imaging band)"),
    "short_bump_altitude": (
        edge_short_bump(30.0, 5.3),
        "a 5.3 m one-cell step for a 30 % climb: rise_too_steep to both (the validator's "
        "replay also loses the altitude: altitude_below_min)"),
    "short_bump_grounding": (
        edge_short_bump(50.0, 8.9),
        "an 8.9 m one-cell step for a 50 % climb: rise_too_steep to both (the replay "
        "grounds)"),
}


#: Edges where the planners are stricter than the validator by their declared margin (they may
#: refuse what the validator passes, never the reverse).
STRICTER = {
    "drift_corridor_width": "the planners' corridor is a square window of whole cells "
                            "(corridor.band_of), up to sqrt(2) r + 1.5 cells; the validator's "
                            "reaches r + sqrt(2) cell",
}


@pytest.mark.parametrize("name", list(EDGES))
def test_both_sides_name_the_same_rules_at_the_edges(name):
    """At each edge the planners are never looser than the validator: whatever the validator
    finds (an error, or a warning of a vehicle row the planners check) they refuse, under the
    same rule ids; they refuse more only where their margin says so (:data:`STRICTER`)."""
    case = EDGES[name][0]()
    ok, reasons = case.planner()
    rep = case.validator()
    checked = {lim.rule for lim in limits.LIMITS if lim.planner is not None}
    found = {f.rule for f in rep.findings if f.severity == limits.ERROR or f.rule in checked}
    if found:
        assert not ok, f"the planners pass what the validator finds: {_describe(rep)}"
    if name in STRICTER:
        assert not ok and not rep.errors, (reasons, _describe(rep))
        return
    assert set(reasons) & found, (reasons, _describe(rep))
    assert set(reasons) <= rep.rules_fired(), (reasons, _describe(rep))


def test_every_vehicle_row_has_a_case():
    missing = sorted(set(VEHICLE_RULES) - set(CASES))
    stale = sorted(set(CASES) - set(VEHICLE_RULES))
    assert not missing, f"rows of limits.LIMITS without a conformance case: {missing}"
    assert not stale, f"cases for rules that are not vehicle rows of limits.LIMITS: {stale}"


# ---------------------------------------------------------------------- the table itself
def test_the_planners_reasons_are_the_rulebooks():
    assert constraints_module.REASONS == limits.REASONS
    assert Constraints.reason_of(np.arange(1, len(limits.REASONS) + 1)) == list(limits.REASONS)
    for code, rule in enumerate(limits.REASONS, start=1):
        assert limits.BY_RULE[rule].code == code
        assert limits.BY_RULE[rule].kind == "vehicle" and limits.BY_RULE[rule].planner is not None


def test_the_compiled_kernels_codes_name_the_same_rows():
    names = {"OUTSIDE": "outside_operating_area", "NO_BATHYMETRY": "seafloor_unknown",
             "TOO_SHALLOW": "shallower_than_operating", "TOO_DEEP": "depth_beyond_rating",
             "LEG_TOO_LONG": "leg_too_long", "TURN": "turn", "RISE": "rise_too_steep",
             "DESCENT": "descent_too_steep", "IN_ZONE": "inside_no_go_zone",
             "DRIFT": "unsafe_within_drift"}
    for const, rule in names.items():
        code = getattr(kernels, const)
        assert limits.REASONS[code - 1] == rule, (const, code)
    assert kernels.OK == 0 and kernels.UNDECIDED not in range(0, len(limits.REASONS) + 1)


def test_the_validators_rule_table_is_derived_from_the_rulebook():
    assert findings.RULES is limits.RULES or findings.RULES == limits.RULES
    assert set(findings.RULES) == {lim.rule for lim in limits.LIMITS}
    for lim in limits.LIMITS:
        assert findings.RULES[lim.rule] == (lim.severity, lim.text)
        assert lim.severity in (limits.ERROR, limits.WARNING)
        assert lim.kind in ("vehicle", "file")


@pytest.mark.parametrize("rule", [lim.rule for lim in limits.LIMITS if lim.fields])
def test_the_fields_a_row_reads_are_profile_fields(rule):
    v = sparus()
    lim = limits.BY_RULE[rule]
    unknown = [f for f in lim.fields if f != "payload" and not hasattr(v, f)]
    assert not unknown, f"{rule}: {unknown} are not VehicleProfile attributes"
