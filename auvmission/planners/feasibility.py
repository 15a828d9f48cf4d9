"""What refuses a plan before any search: the checks a problem fails whatever a planner does.

:func:`precheck` looks at a :class:`~auvmission.planners.problem.SurveyProblem` before the
planners search it (:func:`~auvmission.planners.base.plan_multistart` and
:meth:`~auvmission.planners.base.Planner.plan` call it, once per problem: its verdict is kept
on the problem) and raises a one-line :class:`~auvmission.core.errors.PlanningError` (what is
wrong, with its numbers, under the validator's rule id, and what to change) where the answer is
known at once:

1. **The recovery point beyond the budget.** Every dive ends within the recovery radius of it
   (``recovery_position``), so no dive is shorter than the straight line from the launch less
   that radius; nor, over the router's grid of checked legs
   (:class:`~auvmission.motion.routing.Router`), shorter than its distance less the radius,
   discounted by :data:`GRID_DETOUR` (the grid's 16 directions lengthen a straight way by at
   most 2.75 %). A recovery point no grid node near the launch has a checked way to is cut off.
2. **The launch.** It must be a safe state at the start of the dive (the constraints' own state
   checks, at the drift radius of the launch).
3. **The water around the launch.** Every leg of a plan is sampled at most half a cell apart
   and every sample is a safe state, so the cells a plan passes form one 8-connected chain of
   cells that hold a safe point. :func:`flyable_cells` marks a superset of those cells from the
   constraints' own masks (never a cell that holds a safe point left out: the bilinear depth of
   a point lies between the depths of the cell centres around it, the drift corridor is a test
   of the point's cell, a zone's rasterised clearance is within two cells of the exact one);
   :func:`scipy.ndimage.label` gives the region connected to the launch. The launch is refused
   when that region reaches less far from it than the planner's first leg does
   (:meth:`~auvmission.planners.base.Planner.reach_from_launch_m`: a whole expansion for the
   planners that grow expansions from the launch), and the recovery point when the region does
   not come within the recovery radius of it. The cells around the region say what closes it
   in (their rule ids; a zone by its name).

Each test is a necessary condition of a plan, so a problem it refuses has none (the property
test in ``tests/planners/test_feasibility.py`` holds InfoRRT to that over seeded random field
dives). All of it is vectorised; the region costs one labelling of the raster (and, for a
vehicle without navigation drift, two 3 x 3 filters), about 20 ms on the 741 840 cells of the
Duxbury sample.
"""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import shapely
from scipy import ndimage

from ..core.errors import PlanningError
from ..limits import REASONS, reason_text
from ..motion.field import CLEARANCE_PAD_CELLS
from ..motion.routing import TO_GO_SLACK

#: The longest detour of the router's grid (8 neighbours and 8 knight moves) over a straight
#: way in open water, ``1 / cos(13.28 deg)``, rounded up: a grid distance divided by it is no
#: longer than the straight legs a plan could fly instead.
GRID_DETOUR = 1.03
#: How far (cells) a zone's rasterised clearance may lie below the exact clearance of a point
#: of the cell (the rasteriser marks every cell a zone touches, so its centre is within half a
#: diagonal of the zone, and the point within another), with some room.
ZONE_RASTER_SLACK_CELLS = 2.0
#: Boundary cells whose reasons are looked up to say what closes a region in (a sample).
BOUNDARY_CELLS = 20_000

_HALF_DIAGONAL = math.sqrt(2.0) / 2.0


# ---------------------------------------------------------------------- the entry point
def precheck(problem, reach_m: float = 0.0) -> None:
    """Raise a one-line PlanningError when ``problem`` admits no plan (see the module notes);
    ``reach_m``: how far from the launch every plan's first leg reaches (0: nothing assumed).
    The verdict is kept on the problem (keyed by what it depends on), so a second call costs
    nothing."""
    key = _key(problem, reach_m)
    got = problem.__dict__.get("_precheck")
    if got is not None and got[0] == key:
        if got[1]:
            raise PlanningError(got[1])
        return
    why = refusal(problem, reach_m)
    problem.__dict__["_precheck"] = (key, why)
    if why:
        raise PlanningError(why)


def refusal(problem, reach_m: float = 0.0) -> str | None:
    """The first reason ``problem`` admits no plan, in one line with the fix, or None."""
    start = _point(getattr(problem, "start", None))
    recover = _point(getattr(problem, "recover", None))
    budget = float(problem.budget_m)
    if start is not None and recover is not None:
        why = _too_far(problem, start, recover, budget)
        if why:
            return why
    if start is not None:
        why = _launch_state(problem, start)
        if why:
            return why
    if start is None:
        if not flyable_cells(problem).any():
            blocked = blocked_site(problem)
            return ("no plan is possible: " + blocked) if blocked else (
                "no cell of the site is a safe place for the vehicle; check the vehicle "
                "profile, --values, the zones and the area")
        return None
    why = _region(problem, start, recover, float(reach_m))
    if why:
        return why
    if recover is not None:
        return _grid_distance(problem, start, recover, budget)
    return None


def _key(problem, reach_m):
    def pt(p):
        p = _point(p)
        return None if p is None else (float(p[0]), float(p[1]))

    cons = problem.constraints
    return (float(problem.budget_m), pt(getattr(problem, "start", None)),
            pt(getattr(problem, "recover", None)),
            None if getattr(problem, "recover_radius_m", None) is None
            else float(problem.recover_radius_m),
            float(reach_m), id(cons), id(getattr(problem, "router", None)),
            id(cons.field), float(cons.zone_margin_m), float(cons.radius(0.0)))


def _point(p):
    return None if p is None else np.asarray(p, dtype=float).reshape(2)


def distance_text(d_m: float) -> str:
    """``"2.6 km"`` or ``"850 m"``."""
    return f"{d_m / 1000:.1f} km" if d_m >= 1000 else f"{d_m:.0f} m"


def _round_up(x: float, step: float = 10.0) -> int:
    return int(math.ceil(x / step) * step)


def step_m(problem) -> float:
    """One expansion step: the expansion distance, never longer than the vehicle's longest
    leg."""
    e = float(problem.expansion_m)
    max_leg = getattr(problem.vehicle, "max_leg_length_m", None)
    return float(min(e, max_leg)) if max_leg else e


def search_budget_m(problem, way_m: float) -> int:
    """The budget (m, rounded up) with which a search can fly one expansion and still afford a
    way back of ``way_m`` metres with the reserve it keeps for the turns
    (:data:`~auvmission.motion.routing.TO_GO_SLACK`)."""
    return _round_up(TO_GO_SLACK * float(way_m) + step_m(problem))


# ---------------------------------------------------------------------- the site, at failure
def fmt_counts(counter) -> str:
    """``"rise_too_steep 12, turn 3"``, most frequent first; when empty, "0" and that no leg
    reached the checks (never a bare "none": a message must then say what refused the plan
    instead, as :func:`~auvmission.planners.base.why_no_plan` does)."""
    if not counter:
        return "0 (no leg reached the checks)"
    return ", ".join(f"{k} {v}" for k, v in counter.most_common())


#: The most cells :func:`blocked_site` checks (a random sample of a larger site).
BLOCKED_SITE_CELLS = 200_000


def blocked_site(problem, seed: int = 0) -> str | None:
    """What refuses every plan on ``problem`` before any leg is tried, in words with the fix,
    or None: no cell of the site is a safe place to be (the zones, with their clearance and the
    position uncertainty, cover every flyable cell; or the vehicle's limits), or the recovery
    point is cut off from the rest of the site. Looked at when a plan fails, to say so instead
    of the rejection counts of the legs."""
    cons, b = problem.constraints, problem.bathymetry
    rows, cols = np.nonzero(b.valid)
    n = len(rows)
    if n > BLOCKED_SITE_CELLS:
        pick = np.random.default_rng(seed).choice(n, BLOCKED_SITE_CELLS, replace=False)
        rows, cols = rows[pick], cols[pick]
    if len(rows):
        x, y = b.rc_to_xy(rows, cols)
        codes, _ = cons._state_codes(x, y, cons.radius(0.0))
        if not (codes == 0).any():
            why = Counter(REASONS[int(c) - 1] for c in codes.ravel())
            checked = f"{len(rows)} {'sampled ' if n > len(rows) else ''}cells"
            if why.most_common(1)[0][0] == "inside_no_go_zone":
                return (f"the no-go zones and the operating area's edge, with the clearance kept "
                        f"from them (their buffer, then {cons.zone_margin_m:g} m and the "
                        "position uncertainty), "
                        f"cover every flyable cell of the site (none of {checked} is clear: "
                        f"{fmt_counts(why)}); shrink or drop a zone (--avoid), lower "
                        "--avoid-buffer or give a larger --area")
            return (f"no cell of the site is a safe place for the vehicle (none of {checked} "
                    f"passes: {fmt_counts(why)}); check the vehicle profile, --values and the "
                    "area")
    router = getattr(problem, "router", None)
    if getattr(problem, "recover", None) is not None and router is not None \
            and getattr(router, "dist_to", None) is not None and len(router.nodes):
        reach = int(np.count_nonzero(np.isfinite(router.dist_to)))
        if reach <= max(3, 0.02 * len(router.nodes)):
            return (f"the recovery point is cut off: a checked way to it is known from only "
                    f"{reach} of the site's {len(router.nodes)} flyable grid points (the "
                    "vehicle's limits, the zones or the area close it in); move --recover, "
                    "or the zones")
    return None


# ---------------------------------------------------------------------- 1. the recovery point
def _too_far(problem, start, recover, budget) -> str | None:
    way = grid_way_m(problem, start)
    return recovery_beyond_budget(start, recover, budget, problem.recover_radius_m,
                                  step_m(problem), way_m=way if math.isfinite(way) else None)


def recovery_beyond_budget(start, recover, budget_m, recover_radius_m, step_m_: float = 0.0,
                           way_m: float | None = None) -> str | None:
    """The refusal of a recovery point farther from the launch in a straight line, less the
    recovery radius, than the budget (or None): needs nothing but the points, so it can be said
    before the router is built. ``step_m_``: one expansion step; ``way_m``: the checked way's
    length where known (for the budget suggested)."""
    start = np.asarray(start, dtype=float).reshape(2)
    recover = np.asarray(recover, dtype=float).reshape(2)
    budget = float(budget_m)
    radius = float(recover_radius_m or 0.0)
    line = float(np.hypot(*(recover - start)))
    if line - radius <= budget + 1e-6:
        return None
    need = _round_up(TO_GO_SLACK * max(line, float(way_m or 0.0)) + float(step_m_))
    return (f"the recovery point is {distance_text(line)} from the launch in a straight line "
            f"({line:.0f} m), farther than the {budget:g} m budget can fly and end within "
            f"{radius:g} m of it (recovery_position); raise --budget to at least ~{need} m "
            f"or move --recover within {budget + radius:.0f} m of the launch")


def grid_way_m(problem, start) -> float:
    """The router's distance (m) from ``start`` to the recovery point, without the estimate's
    slack for the turns (inf: none known)."""
    router = getattr(problem, "router", None)
    if router is None or getattr(router, "dist_to", None) is None or not len(router.nodes):
        return math.inf
    best = float(router.to_go(start)[0]) / TO_GO_SLACK
    sid = getattr(router, "source_id", None)
    if sid is not None and np.allclose(router.nodes[sid], start):
        best = min(best, float(router.dist_to[sid]))
    return best


def _grid_distance(problem, start, recover, budget) -> str | None:
    router = getattr(problem, "router", None)
    if router is None or getattr(router, "dist_to", None) is None or not len(router.nodes):
        return None
    radius = float(problem.recover_radius_m or 0.0)
    way = grid_way_m(problem, start)
    if not math.isfinite(way):
        # no grid node within the first leg's reach of the launch has a checked way there
        near = router.tree.query_ball_point(start, step_m(problem) + 2.5 * router.spacing)
        if np.isfinite(router.dist_to[np.asarray(near, dtype=np.int64)]).any():
            return None
        return (f"the recovery point, {distance_text(float(np.hypot(*(recover - start))))} "
                "from the launch, cannot be reached: no checked way leads from the launch to "
                "it (recovery_position; the vehicle's limits, the zones or the area cut them "
                "apart); move --recover or --launch, or the zones")
    if way / GRID_DETOUR - radius <= budget + 1e-6:
        return None
    line = float(np.hypot(*(recover - start)))
    return (f"the recovery point is about {way:.0f} m from the launch by the shortest checked "
            f"way, more than the {budget:g} m budget (the straight line is {line:.0f} m; "
            f"recovery_position): give --budget {search_budget_m(problem, way)} or more, or a "
            "recovery point nearer the launch")


# ---------------------------------------------------------------------- 2. the launch
def _launch_state(problem, start) -> str | None:
    cons = problem.constraints
    code, _ = cons._state_codes(start[:1], start[1:], cons.radius(0.0))
    code = int(code[0])
    if code == 0:
        return None
    rule = REASONS[code - 1]
    return (f"the launch (E {start[0]:.1f}, N {start[1]:.1f}) is not a safe place to start: "
            f"{reason_text(rule)} ({rule}); {_fix(problem, Counter({rule: 1}), 'launch')}")


# ---------------------------------------------------------------------- 3. the region
def flyable_cells(problem) -> np.ndarray:
    """(rows, cols) bool: every cell that may hold a point that is a safe state at the launch's
    drift radius (a superset: see the module notes), built from the constraints' own masks and
    kept on the problem."""
    cons = problem.constraints
    b = problem.bathymetry
    r0 = float(cons.radius(0.0))
    key = (id(cons), id(b.depth), id(cons.field), float(cons.zone_margin_m), r0,
           id(cons.area_mask))
    got = problem.__dict__.get("_flyable_cells")
    if got is not None and got[0] == key:
        return got[1]
    depth = b.depth
    valid = np.isfinite(depth)
    tol = 1e-9
    if cons.corridor is not None:
        # the corridor test of a point is its cell's: the window of the radius's band clear
        band = int(np.asarray(cons.masks.band(np.array([r0]))).reshape(-1)[0])
        ok = cons.masks.drift_ok(band, exact=True).reshape(depth.shape).copy()
    else:
        # the bilinear depth of a point lies between those of the four centres around it, all
        # in its cell's 3 x 3 neighbourhood, its own cell's among them
        deep = ndimage.maximum_filter(np.where(valid, depth, -np.inf), size=3, mode="nearest")
        shallow = ndimage.minimum_filter(np.where(valid, depth, np.inf), size=3, mode="nearest")
        ok = valid & (deep >= cons.min_seafloor_depth_m - tol) & \
            (shallow <= cons.max_seafloor_depth_m + tol)
    if cons.area_mask is not None:
        ok &= cons.area_mask
    if cons.field is not None:
        ok &= ~_zone_excluded(cons, b, r0)
    problem.__dict__["_flyable_cells"] = (key, ok)
    return ok


def _zone_excluded(cons, b, r0) -> np.ndarray:
    """Cells every point of which is closer to a zone or the area's boundary than the clearance
    the checks keep (the margin plus the drift radius), from the rasterised clearance: it is
    within :data:`ZONE_RASTER_SLACK_CELLS` cells (and the buffer's polygon) of the exact one,
    except where it is capped at the raster's padding (never excluded)."""
    cell = float(b.cell_size)
    rc = cons._zone_clearance_raster().reshape(b.shape)
    f = cons.field
    need = cons.zone_margin_m + r0
    slack = ZONE_RASTER_SLACK_CELLS * cell + 0.01 * float(f.buffer_m)
    cap = CLEARANCE_PAD_CELLS * cell - max(float(f.buffer_m), cell)
    return (rc + slack < need) & (rc < cap - 1e-6)


def _region(problem, start, recover, reach_m) -> str | None:
    b = problem.bathymetry
    ok = flyable_cells(problem)
    r, c = b.cell_index(start[:1], start[1:])
    r, c = int(r[0]), int(c[0])
    if r < 0 or not ok[r, c]:
        return None  # the launch's own checks decide (the superset holds every safe point)
    need_reach = reach_m > 0
    if not need_reach and recover is None:
        return None
    # the region connected to the launch (8-connected: a leg's samples, half a cell apart,
    # pass from a cell to one of its 8 neighbours)
    labels, _ = ndimage.label(ok, structure=np.ones((3, 3), dtype=bool))
    k = int(labels[r, c])
    box = ndimage.find_objects(labels, max_label=k)[k - 1]
    if need_reach and _reach_at_least(b, box, start) < reach_m:
        extent = _extent(b, labels, k, box, start)
        if extent < reach_m - 1e-6:
            what = _closed_by(problem, labels == k, box)
            return (f"the launch is boxed in: the water it can reach lies within {extent:.0f} m "
                    f"of it, short of the {reach_m:.0f} m the planner's first leg must reach "
                    f"(one expansion step; a transect's whole line); {what['why']}; "
                    f"{what['fix']}")
    if recover is not None and not _touches(b, labels, k, recover,
                                            float(problem.recover_radius_m or 0.0)):
        extent = _extent(b, labels, k, box, start)
        what = _closed_by(problem, labels == k, box)
        line = float(np.hypot(*(recover - start)))
        return (f"the recovery point ({distance_text(line)} from the launch) is cut off from "
                f"it (recovery_position): no water connects them, the water the launch can "
                f"reach lying within {extent:.0f} m of it; {what['why']}; {what['fix']}, or "
                "move --recover")
    return None


def _reach_at_least(b, box, start) -> float:
    """A lower bound of how far region ``box`` reaches from the launch: it holds a cell in each
    of its bounding box's outer rows and columns."""
    x0, y0 = b.rc_to_xy(box[0].start, box[1].start)
    x1, y1 = b.rc_to_xy(box[0].stop - 1, box[1].stop - 1)
    return float(max(abs(x0 - start[0]), abs(x1 - start[0]), abs(y0 - start[1]),
                     abs(y1 - start[1])))


def _extent(b, labels, k, box, start) -> float:
    """The farthest any point of region ``k`` (bounding box ``box``) lies from the launch (an
    upper bound: its cells' centres, plus half a cell's diagonal)."""
    rr, cc = np.nonzero(labels[box] == k)
    x, y = b.rc_to_xy(rr + box[0].start, cc + box[1].start)
    return float(np.hypot(x - start[0], y - start[1]).max()) + \
        _HALF_DIAGONAL * float(b.cell_size)


def _touches(b, labels, k, recover, radius) -> bool:
    """Whether region ``k`` holds a cell with a point within ``radius`` of ``recover``."""
    cell = float(b.cell_size)
    reach = radius + _HALF_DIAGONAL * cell + 1e-6
    row, col = b.xy_to_rc(recover[0], recover[1])
    w = int(math.ceil(reach / cell)) + 1
    r0, r1 = max(int(math.floor(row)) - w, 0), min(int(math.ceil(row)) + w + 1, b.rows)
    c0, c1 = max(int(math.floor(col)) - w, 0), min(int(math.ceil(col)) + w + 1, b.cols)
    if r0 >= r1 or c0 >= c1:
        return True  # off the raster: the recovery point's own checks decide
    rr, cc = np.nonzero(labels[r0:r1, c0:c1] == k)
    if not len(rr):
        return False
    x, y = b.rc_to_xy(rr + r0, cc + c0)
    return bool((np.hypot(x - recover[0], y - recover[1]) <= reach).any())


def _closed_by(problem, region, box) -> dict:
    """What closes ``region`` in: the rule ids of the cells around it (a zone by name) and the
    fix, as ``{"why", "fix"}``."""
    cons, b = problem.constraints, problem.bathymetry
    r0 = max(box[0].start - 1, 0), min(box[0].stop + 1, b.rows)
    c0 = max(box[1].start - 1, 0), min(box[1].stop + 1, b.cols)
    sub = region[r0[0]:r0[1], c0[0]:c0[1]]
    ring = ndimage.binary_dilation(sub, structure=np.ones((3, 3), dtype=bool)) & ~sub
    rr, cc = np.nonzero(ring)
    edge = (box[0].start == 0 or box[1].start == 0 or box[0].stop == b.rows
            or box[1].stop == b.cols)
    if len(rr) > BOUNDARY_CELLS:
        pick = np.random.default_rng(0).choice(len(rr), BOUNDARY_CELLS, replace=False)
        rr, cc = rr[pick], cc[pick]
    x, y = b.rc_to_xy(rr + r0[0], cc + c0[0])
    codes, _ = cons._state_codes(x, y, cons.radius(0.0))
    why = Counter(REASONS[int(v) - 1] for v in codes.ravel() if v)
    zone_rule = "inside_no_go_zone"
    names = []
    if zone_rule in why and cons.field is not None:
        # a cell refused for its clearance: nearer a zone (its buffer, the clearance kept and
        # the position uncertainty reaching it) or the operating area's boundary
        pts = np.column_stack([x, y])[codes.ravel() == REASONS.index(zone_rule) + 1]
        n = why.pop(zone_rule)
        zc = cons.field.zone_clearance(pts)
        ac = cons.field.area_clearance(pts)
        near_zone = zc <= ac
        why.update(+Counter({zone_rule: int(near_zone.sum()),
                             "outside_operating_area": n - int(near_zone.sum())}))
        names = _zones_near(cons.field, pts[near_zone])
    total = sum(why.values()) or 1
    parts = []
    for rule, n in why.most_common(3):
        words = reason_text(rule)
        if rule == zone_rule and names:
            words = ("the no-go zone" + ("s " if len(names) > 1 else " ")
                     + ", ".join(repr(s) for s in names) + " with its buffer, the clearance "
                     "kept and the position uncertainty")
        parts.append(f"{words} ({rule}, {100 * n / total:.0f} % of the cells around it)")
    if edge:
        parts.append("the raster's edge")
    if not parts:
        parts.append("the vehicle's limits")
    closed = "it is closed in by " + (", ".join(parts[:-1]) + " and " + parts[-1]
                                      if len(parts) > 1 else parts[0])
    return {"why": closed, "fix": _fix(problem, why, "launch", names)}


def _zones_near(field, pts, most: int = 3) -> list:
    """The names of the zones nearest most of ``pts``, most often nearest first."""
    zones = list(getattr(field, "zones", ()) or ())
    if not zones or not len(pts):
        return []
    g = shapely.points(pts)
    d = np.stack([shapely.distance(g, z.geometry) for z in zones])
    near = Counter(int(i) for i in np.argmin(d, axis=0))
    return [zones[i].name for i, _ in near.most_common(most)]


def _fix(problem, why: Counter, what: str = "launch", zones=()) -> str:
    """What to change for the most frequent of the rule ids ``why``."""
    v = problem.vehicle
    top = why.most_common(1)[0][0] if why else None
    flag = "--launch" if what == "launch" else "--recover"
    if top == "inside_no_go_zone":
        which = f" {', '.join(repr(z) for z in zones)}" if zones else ""
        return (f"move {flag}, shrink or drop the zone{which} (--avoid) or lower "
                "--avoid-buffer")
    if top == "outside_operating_area":
        return f"move {flag} farther inside the area, or give a larger --area"
    if top == "seafloor_unknown":
        return f"move {flag} into open water, away from land and nodata"
    if top == "shallower_than_operating":
        need = float(v.survey_altitude_m) + float(v.min_operating_depth_m)
        return (f"move {flag} into water at least {need:g} m deep (the survey altitude "
                f"{float(v.survey_altitude_m):g} m plus the minimum operating depth "
                f"{float(v.min_operating_depth_m):g} m), or use a vehicle profile that flies "
                "shallower")
    if top == "depth_beyond_rating":
        return (f"move {flag} into water the vehicle is rated for (at most "
                f"{float(v.max_depth_m) + float(v.survey_altitude_m):g} m of seafloor depth)")
    if top == "unsafe_within_drift":
        return (f"move {flag} farther from unsafe seafloor and the zones (the position "
                f"uncertainty reaches {float(problem.constraints.radius(0.0)):g} m at the "
                "launch), or use a vehicle with less navigation drift")
    return f"move {flag} or use a vehicle with looser limits"
