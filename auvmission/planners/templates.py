"""Informative survey-template placement (the paper's "Informative Survey Template Placement").

Many candidate placements of a survey template are drawn at random and each is scored by M_K (the
sum over the feature space's K k-means centres of the minimum Mahalanobis distance to a feature
sampled on the template; lower is better). The best candidate whose whole path satisfies the
vehicle's constraints is returned::

    X_path = argmin_{X in RandomPlacements, X feasible} M_K(Z_path; Z_area)

Templates (``shapes``), in a local frame whose first leg runs along +u, the turns going to +v:

* ``broad_grid`` (the paper's): five equal segments of ``s = scale * budget / 5``: three parallel
  lines of length ``s`` joined by two cross legs of length ``s``, i.e. the boustrophedon
  ``(0,0) (s,0) (s,s) (0,s) (0,2s) (s,2s)`` covering an ``s x 2s`` rectangle with four 90-degree
  turns (a spatially balanced broad grid).
* ``lawnmower``: ``n`` parallel lines ``line_spacing_m`` apart joined by short cross legs of that
  length, ``n`` drawn uniformly from 2 to the most lines of at least the spacing's length that fit;
  the line length is ``(scale * budget - (n - 1) * spacing) / n``. Each 180-degree reversal at a
  line end is two 90-degree corners. The default spacing is the expansion distance, or the
  shortest cross leg the corners allow (below) when that is longer; a shorter spacing is refused
  up front. When not even two lines fit the budget, the lawnmower is left out of the default
  shapes (an error if it is the only one).

Corners and the turn limit. The motion checks limit the heading change at the start of a leg by
the leg's length and by the waypoint tolerance (``constraints.max_turn_rad``). When a 90-degree
turn is possible, the leg after every corner must be at least ``L_90`` long, the shortest leg that
allows it (so a cross leg needs ``spacing >= L_90``). When it is not (a slow-turning vehicle whose
turn arc would leave the waypoint tolerance), each corner is cut by a polygonal arc of ``k``
equal turns of ``90 / k`` degrees (the fewest the checks allow, at most
:data:`MAX_CORNER_TURNS`) joined by legs just long enough for each turn; the shape is enlarged so
that the cut template still measures ``scale * budget``. A vehicle that would need more turns
cannot fly a template: a PlanningError says so.

Each candidate has a random shape (among ``shapes``), centre (a random state-valid location: the
centre of the template's bounding box), orientation (uniform bearing of the first leg), handedness
(turning left or right) and scale (uniform in [``min_scale``, 1]; the template's length is
``scale * budget``, so with the default ``min_scale = 1`` every template uses the whole budget).

Scoring is vectorised over a batch of candidates: every candidate's points every
``problem.sample_spacing_m`` are sampled together, whitened, and their distances to the K centres
reduced per candidate with ``minimum.reduceat``. A candidate with any sampled point that is not
state-valid is dropped before scoring (a conservative pre-filter: such a template usually fails its
motion checks). The remaining candidates are checked in order of M_K: the template's legs are split
into equal pieces of at most the expansion distance (and the vehicle's maximum leg length), but
into fewer, longer pieces where that keeps every piece long enough for the turn at its start;
the whole piecewise path must pass ``constraints.path_valid``
(every piece a valid motion, heading carried through the corners); the first that passes is the
batch's best, and it replaces the plan when it beats the best so far. The returned waypoints are
those pieces.

``n_candidates`` (1000) candidates are drawn in batches; an iteration limit caps them too (one
iteration = one candidate), and a time limit stops between batches (anytime). When no candidate is
feasible the result is empty, and the planner interface raises a PlanningError naming the rejection
counts (pre-filter reasons and motion-check reasons of the candidates checked).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.errors import InputError, PlanningError
from ..motion.legs import n_pieces, sample_legs
from ..core.bounds import SAMPLES_PER_BATCH
from .base import Checks, Param, Planner, PlanResult, Status, register
from .start import step_length_m
from .toolkit import objective_terms

SHAPES = ("broad_grid", "lawnmower")
#: Candidates generated and scored at once (fewer when their samples would exceed
#: :data:`auvmission.core.bounds.SAMPLES_PER_BATCH`, see :meth:`TemplatePlacement.batch_size`).
BATCH = 250
#: Most turns a cut corner may take (a vehicle needing more cannot fly templates).
MAX_CORNER_TURNS = 12
#: Rows of the (points x centres) distance block held at once.
POINT_CHUNK = 200_000


def leg_for_turn(problem, angle_rad: float) -> float:
    """The shortest leg at whose start the motion checks allow a heading change of ``angle_rad``
    (``inf`` when no leg up to the vehicle's maximum leg does): bisection on
    ``constraints.max_turn_rad``, which grows with the leg's length."""
    cons = problem.constraints
    need = float(angle_rad) + 1e-9
    hi = float(cons.max_leg_length_m)
    if not math.isfinite(hi):
        hi = 1e6
    if float(cons.max_turn_rad(hi)) < need:
        return math.inf
    lo = 0.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if float(cons.max_turn_rad(mid)) >= need:
            hi = mid
        else:
            lo = mid
    return hi * (1.0 + 1e-9)


def corner_leg_m(problem) -> float:
    """The shortest leg on which the motion checks allow a 90-degree turn (``inf`` if none)."""
    return leg_for_turn(problem, 0.5 * math.pi)


@dataclass(frozen=True)
class CornerGeometry:
    """How a template's 90-degree corners are flown: ``k`` turns of ``theta`` joined by ``k - 1``
    inner legs of ``inner_m``, starting ``setback_m`` before the corner and ending as far after
    it; each corner shortens the template by ``shortening_m``; every leg after a turn is at least
    ``min_leg_m`` long."""

    k: int
    theta: float
    inner_m: float
    setback_m: float
    shortening_m: float
    min_leg_m: float


def corner_geometry(problem) -> CornerGeometry:
    """Plain corners when the vehicle may turn 90 degrees on some leg; else each corner is cut by
    a polygonal arc of the fewest equal turns the motion checks allow. PlanningError when even
    that needs more than :data:`MAX_CORNER_TURNS` turns."""
    cons = problem.constraints
    hi = float(cons.max_leg_length_m) if math.isfinite(cons.max_leg_length_m) else 1e6
    sharpest = float(cons.max_turn_rad(hi))
    if sharpest >= 0.5 * math.pi + 1e-9:
        return CornerGeometry(1, 0.5 * math.pi, 0.0, 0.0, 0.0, corner_leg_m(problem))
    k = int(math.ceil(0.5 * math.pi / (sharpest * (1.0 - 1e-6)))) if sharpest > 0 else 0
    if k < 2 or k > MAX_CORNER_TURNS:
        raise PlanningError(
            f"templates: the vehicle cannot fly a template's 90-degree corners (its sharpest "
            f"turn within the waypoint tolerance is {math.degrees(sharpest):.1f} degrees, so a "
            f"corner would need more than {MAX_CORNER_TURNS} turns); use a free-form planner "
            "(rrt, mcts) or a vehicle with looser turn limits"
        )
    theta = 0.5 * math.pi / k
    inner = leg_for_turn(problem, theta)
    j = np.arange(1, k)
    setback = inner * float(np.cos(j * theta - 0.25 * math.pi).sum()) / math.sqrt(2.0)
    return CornerGeometry(k, theta, inner, setback, 2.0 * setback - (k - 1) * inner, inner)


def cut_corners(corners, geom: CornerGeometry) -> np.ndarray:
    """Replace every interior (90-degree) corner by ``geom.k`` turns of ``geom.theta``."""
    c = np.asarray(corners, dtype=float)
    if geom.k <= 1 or len(c) < 3:
        return c
    out = [c[0]]
    for i in range(1, len(c) - 1):
        u_in = c[i] - c[i - 1]
        u_in = u_in / np.hypot(*u_in)
        u_out = c[i + 1] - c[i]
        sign = 1.0 if u_in[0] * u_out[1] - u_in[1] * u_out[0] > 0 else -1.0
        v = c[i] - geom.setback_m * u_in
        out.append(v)
        for step in range(1, geom.k):
            a = sign * step * geom.theta
            ca, sa = math.cos(a), math.sin(a)
            v = v + geom.inner_m * np.array([ca * u_in[0] - sa * u_in[1],
                                             sa * u_in[0] + ca * u_in[1]])
            out.append(v)
    out.append(c[-1])
    return np.asarray(out)


def piece_length_m(problem) -> float:
    """Longest piece of a template leg: the expansion distance (and the vehicle's maximum leg)."""
    return float(step_length_m(problem))


def broad_grid(s: float) -> np.ndarray:
    """Local corners (u, v) of the paper's broad grid of five equal segments of length ``s``."""
    return np.array([[0, 0], [s, 0], [s, s], [0, s], [0, 2 * s], [s, 2 * s]], dtype=float)


def lawnmower(n_lines: int, line_m: float, spacing_m: float) -> np.ndarray:
    """Local corners (u, v) of ``n_lines`` parallel lines of ``line_m`` ``spacing_m`` apart."""
    i = np.arange(n_lines)
    u0 = np.where(i % 2 == 0, 0.0, line_m)
    u1 = line_m - u0
    v = i * spacing_m
    return np.column_stack([np.column_stack([u0, u1]).ravel(), np.repeat(v, 2)])


def max_lines(length_m: float, spacing_m: float, shortening_m: float = 0.0) -> int:
    """Most lawnmower lines whose line length is at least the spacing, when each of the
    ``2 (n - 1)`` corners shortens the template by ``shortening_m``."""
    w, d = spacing_m, shortening_m
    return max(int(math.floor((length_m + w - 2.0 * d) / (2.0 * w - 2.0 * d) + 1e-9)), 1)


def place(local, centre, bearing, mirror):
    """World corners: local +u along the compass ``bearing``, +v to its right (left if mirror),
    the bounding-box centre of the local shape at ``centre``."""
    local = np.asarray(local, dtype=float)
    mid = 0.5 * (local.min(axis=0) + local.max(axis=0))
    uv = local - mid
    if mirror:
        uv = uv * np.array([1.0, -1.0])
    su, cu = math.sin(bearing), math.cos(bearing)
    u_dir = np.array([su, cu])
    v_dir = np.array([cu, -su])  # 90 degrees clockwise of u
    return np.asarray(centre, dtype=float) + uv[:, :1] * u_dir + uv[:, 1:] * v_dir


def split_legs(corners, max_piece_m: float, min_piece_m: float = 0.0) -> np.ndarray:
    """Waypoints with every leg split into equal pieces of at most ``max_piece_m``, but into fewer
    (longer) pieces when that keeps them at least ``min_piece_m`` long (the leg the vehicle needs
    to turn a corner)."""
    c = np.asarray(corners, dtype=float)
    d = np.diff(c, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    n = n_pieces(lengths, max_piece_m)
    if min_piece_m > 0:
        n = np.minimum(n, np.maximum(np.floor(lengths / min_piece_m + 1e-9), 1))
    n = n.astype(np.int64)
    leg = np.repeat(np.arange(len(n)), n)
    k = np.arange(leg.size) - np.repeat(np.cumsum(n) - n, n) + 1
    pts = c[:-1][leg] + (k / n[leg])[:, None] * d[leg]
    ends = np.cumsum(n) - 1
    pts[ends] = c[1:]
    return np.vstack([c[:1], pts])


def _sample_points(corner_list, spacing):
    """Points every ``spacing`` along each candidate's corners (first point included).

    Returns (points (m, 2), starts (n_candidates,) offsets of each candidate's points)."""
    firsts = np.vstack([c[:1] for c in corner_list])
    p0 = np.vstack([c[:-1] for c in corner_list])
    p1 = np.vstack([c[1:] for c in corner_list])
    owner_leg = np.repeat(np.arange(len(corner_list)), [len(c) - 1 for c in corner_list])
    pts, counts = sample_legs(p0, p1, spacing)
    owner = np.repeat(owner_leg, counts)
    # each candidate: its first point, then its leg points (already grouped by candidate)
    n_cand = len(corner_list)
    per = np.bincount(owner, minlength=n_cand) + 1
    starts = np.concatenate([[0], np.cumsum(per)[:-1]])
    out = np.empty((int(per.sum()), 2))
    out[starts] = firsts
    mask = np.ones(len(out), dtype=bool)
    mask[starts] = False
    out[mask] = pts
    return out, starts


@register
class TemplatePlacement(Planner):
    name = "templates"
    default_iterations = 1000  # candidate placements, as the paper's 1000 candidate surveys
    checks = Checks(iterations=80, field_iterations=150, quality_iterations=400)
    parameters = {
        "n_candidates": Param(1000, "random template placements scored (an iteration limit caps "
                                    "them)", int, low=1, high=10_000_000),
        "shapes": Param("broad_grid,lawnmower", "templates drawn from", str, choices=SHAPES,
                        multiple=True),
        "line_spacing_m": Param(None, "lawnmower line spacing (m); default: the expansion "
                                      "distance", float, low=0.0, low_open=True, optional=True),
        "min_scale": Param(1.0, "smallest template length as a fraction of the budget", float,
                           low=0.0, high=1.0, low_open=True),
    }

    def _config(self, problem):
        p = self.params
        n = p["n_candidates"]
        shapes = tuple(s.strip() for s in p["shapes"].split(","))
        min_scale = p["min_scale"]
        geom = corner_geometry(problem)
        turn_m = 2.0 * geom.setback_m + geom.min_leg_m  # shortest cross leg
        spacing = p["line_spacing_m"]
        if spacing is None:
            spacing = max(float(problem.expansion_m), turn_m)
        else:
            if "lawnmower" in shapes and spacing < turn_m:
                raise InputError(
                    f"templates line_spacing_m {spacing:g} m is shorter than the {turn_m:.1f} m "
                    "leg the vehicle needs to turn 90 degrees; give a wider line spacing"
                )
        if "lawnmower" in shapes and 3.0 * spacing > min_scale * problem.budget_m:
            if len(shapes) == 1:
                raise InputError(
                    f"templates: no lawnmower of {spacing:g} m line spacing fits a "
                    f"{min_scale * problem.budget_m:g} m template (two lines need 3 x the "
                    "spacing); give a narrower line spacing or a longer budget"
                )
            shapes = tuple(s for s in shapes if s != "lawnmower")
        # the broad grid's middle segments run from one corner to the next
        seg_min = 2.0 * geom.setback_m + geom.min_leg_m
        if "broad_grid" in shapes and problem.budget_m + 4.0 * geom.shortening_m < 5.0 * seg_min:
            shapes = tuple(s for s in shapes if s != "broad_grid")
            if not shapes:
                raise PlanningError(
                    f"templates: a {problem.budget_m:g} m broad grid is too small for the "
                    f"vehicle's corners (its segments must be at least {seg_min:.1f} m for the "
                    "turns); raise the budget or use a free-form planner (rrt, mcts)"
                )
        if problem.start is None and problem.recover is None:
            self._check_fits(problem, shapes, min_scale, spacing, geom)
        return n, shapes, min_scale, spacing, geom

    @staticmethod
    def _check_fits(problem, shapes, min_scale, spacing, geom):
        """PlanningError when no template of the shortest length drawn fits on the raster:
        a rectangle of sides a and b fits in the raster's box only if neither side is longer
        than its diagonal and its area is within the box's (a necessary condition, so no
        template that could fit is ever refused). Without it every candidate would be drawn,
        sampled and dropped for leaving the raster."""
        x0, y0, x1, y1 = problem.bathymetry.bounds
        w_box, h_box = x1 - x0, y1 - y0
        across, area = math.hypot(w_box, h_box), w_box * h_box
        length = min_scale * float(problem.budget_m)
        dc = geom.shortening_m
        sides = []
        if "broad_grid" in shapes:
            seg = (length + 4.0 * dc) / 5.0
            sides.append((np.array([seg]), np.array([2.0 * seg])))
        if "lawnmower" in shapes:
            k = np.arange(1, max(max_lines(length, spacing, dc), 2))  # lines - 1
            line = (length + 2.0 * k * dc - k * spacing) / (k + 1)
            sides.append((line, k * spacing))
        for a, b in sides:
            if ((np.maximum(a, b) <= across) & (a * b <= area)).any():
                return
        raise PlanningError(
            f"templates: no {length:g} m template ({', '.join(shapes)}) fits on the raster "
            f"({w_box:.0f} x {h_box:.0f} m): every one would leave it; lower --budget or use a "
            "free-form planner (rrt, mcts)")

    def _draw(self, problem, rng, n, shapes, min_scale, spacing, geom, room=None):
        """n random candidates: (corners list, description list). ``room(centres)``: the length
        each candidate's template may have (default: the budget)."""
        budget = float(problem.budget_m)
        centres = problem.random_valid_xy(n, rng)
        if len(centres) < n:
            centres = centres[rng.integers(0, len(centres), n)]
        kind = rng.integers(0, len(shapes), n)
        bearing = rng.uniform(0.0, 2.0 * math.pi, n)
        mirror = rng.random(n) < 0.5
        scale = rng.uniform(min_scale, 1.0, n) if min_scale < 1.0 else np.ones(n)
        u_lines = rng.random(n)
        space = np.full(n, budget) if room is None else room(centres)
        corners, desc = [], []
        for i in range(n):
            length = scale[i] * space[i]
            if not length > 0:
                corners.append(None)
                desc.append(None)
                continue
            shape = shapes[kind[i]]
            dc = geom.shortening_m  # each cut corner shortens the template by this much
            if shape == "broad_grid":
                seg = (length + 4.0 * dc) / 5.0
                local = broad_grid(seg)
                d = {"shape": shape, "segment_m": float(seg)}
            else:
                n_max = max(max_lines(length, spacing, dc), 2)
                n_lines = 2 + int(u_lines[i] * (n_max - 1))
                line = (length + 2.0 * (n_lines - 1) * dc - (n_lines - 1) * spacing) / n_lines
                local = lawnmower(n_lines, line, spacing)
                d = {"shape": shape, "n_lines": n_lines, "line_m": float(line),
                     "spacing_m": float(spacing)}
            local = cut_corners(local, geom)
            corners.append(place(local, centres[i], bearing[i], bool(mirror[i])))
            d.update(bearing_deg=float(math.degrees(bearing[i])), mirror=bool(mirror[i]),
                     corner_turns=geom.k, scale=float(scale[i]), length_m=float(length))
            desc.append(d)
        return corners, desc

    def _score(self, problem, corners):
        """M_K of each candidate (inf where the pre-filter drops it, or where there is none;
        the first invalid point of each dropped candidate counted by the constraints)."""
        cons = problem.constraints
        have = np.array([c is not None for c in corners])
        if not have.all():
            mk = np.full(len(corners), np.inf)
            if have.any():
                mk[have] = self._score(problem, [c for c in corners if c is not None])
            return mk
        pts, starts = _sample_points(corners, float(problem.sample_spacing_m))
        n = len(corners)
        ok = cons.state_valid(pts)
        owner = np.repeat(np.arange(n), np.diff(np.append(starts, len(pts))))
        bad_any = np.bincount(owner, weights=~ok, minlength=n) > 0
        if bad_any.any():
            first_bad = np.full(n, -1)
            bad_idx = np.flatnonzero(~ok)
            first_bad[owner[bad_idx[::-1]]] = bad_idx[::-1]  # earliest invalid point per candidate
            cons.count(cons.state_reasons(pts[first_bad[bad_any]]))
        mk = np.full(n, np.inf)
        keep = ~bad_any
        if not keep.any():
            return mk
        sel = keep[owner]
        z = problem.features_w(pts[sel])
        own = owner[sel]
        good = np.isfinite(z).all(axis=1)
        z, own = z[good], own[good]
        if len(z) == 0:
            return mk
        centres, floor, weights = objective_terms(problem)
        c2 = np.einsum("ij,ij->i", centres, centres)
        best = np.full((n, len(centres)), np.inf)
        for s in range(0, len(z), POINT_CHUNK):
            zz = z[s:s + POINT_CHUNK]
            oo = own[s:s + POINT_CHUNK]
            d2 = np.einsum("ij,ij->i", zz, zz)[:, None] + c2[None, :] - 2.0 * (zz @ centres.T)
            np.maximum(d2, 0.0, out=d2)
            # rows are grouped by candidate: reduce each run
            run = np.flatnonzero(np.diff(oo, prepend=-1))
            mins = np.minimum.reduceat(d2, run, axis=0)
            best[oo[run]] = np.minimum(best[oo[run]], mins)
        has = np.isfinite(best).all(axis=1)
        # the features collected before lower every term; the objective weighs them
        mk[has] = np.minimum(np.sqrt(best[has]), floor[None, :]) @ weights
        return mk

    def _plan(self, problem, stop, rng) -> PlanResult:
        n_total, shapes, min_scale, spacing, geom = self._config(problem)
        if stop.max_iterations is not None:
            n_total = min(n_total, int(stop.max_iterations))
        cons = problem.constraints
        piece = piece_length_m(problem)
        corner = geom.min_leg_m
        routes = problem.transit_router() if (problem.start is not None
                                              or problem.recover is not None) else None
        room = None if routes is None else (lambda c: self._room(problem, routes, c))
        best_mk, best_path, best_desc, best_n_in = math.inf, np.empty((0, 2)), None, 0
        rewards = []
        done = 0
        n_prefiltered = n_checked = n_feasible = 0
        status = Status.ITERATION_LIMIT  # every candidate scored
        batch = self.batch_size(problem)
        while done < n_total:
            if stop.done(done):
                status = stop.status()
                break
            m = min(batch, n_total - done)
            corners, desc = self._draw(problem, rng, m, shapes, min_scale, spacing, geom, room)
            mk = self._score(problem, corners)
            done += m
            n_prefiltered += int(np.count_nonzero(~np.isfinite(mk)))
            for i in np.argsort(mk, kind="stable"):
                if not (mk[i] < best_mk):
                    break
                n_checked += 1
                path, n_in = self._fly(problem, routes, split_legs(corners[i], piece, corner))
                if path is None:
                    continue
                ok, failures = cons.path_valid(path)
                if ok:
                    n_feasible += 1
                    best_mk, best_path, best_desc, best_n_in = float(mk[i]), path, desc[i], n_in
                    rewards.append(best_mk)
                    break
                cons.count([failures[0][1]])
        info = {"objective": "m_k (lower is better)", "candidates": done, "shapes": list(shapes),
                "prefiltered": n_prefiltered, "checked": n_checked, "template": best_desc}
        kinds = None
        if best_n_in:
            kinds = ["transit"] * best_n_in + ["survey"] * (len(best_path) - 1 - best_n_in)
        return PlanResult(path=best_path, status=status, iterations=done,
                          reward=best_mk if best_desc else 0.0, rewards=rewards, info=info,
                          leg_kinds=kinds)

    @staticmethod
    def batch_size(problem) -> int:
        """Candidates scored at once: :data:`BATCH`, or fewer so that their samples stay within
        :data:`~auvmission.core.bounds.SAMPLES_PER_BATCH`. A template measures at most the budget
        and is sampled every ``sample_spacing_m`` with each leg's end (a lawnmower has at most
        one leg per spacing of its length, the cut corners a few more), so a candidate has at
        most ``2 x budget / spacing`` samples and some for its corners."""
        per = 2.0 * float(problem.budget_m) / float(problem.sample_spacing_m) + 64.0
        return int(max(1, min(BATCH, SAMPLES_PER_BATCH // per)))

    @staticmethod
    def _room(problem, routes, centres):
        """The length a template centred at each of ``centres`` may have: the budget less the
        estimated transits from the launch and back to recovery (through the centre)."""
        room = np.full(len(centres), float(problem.budget_m))
        if problem.start is not None:
            room -= routes.from_launch(centres)
        if problem.recover is not None:
            room -= routes.to_go(centres)
        return np.where(np.isfinite(room), room, 0.0)

    @staticmethod
    def _fly(problem, routes, template):
        """The template with its checked transit from the launch in front, only if the two fit
        the budget (and, with a recovery point, the estimated way back too): (path, legs of
        transit), or (None, 0) with the reason counted."""
        if routes is None:
            return template, 0
        cons = problem.constraints
        path, n_in = template, 0
        if problem.start is not None:
            lead = routes.way_from_launch(template[0])
            if lead is None:
                cons.count(["recovery_position"])
                return None, 0
            path, n_in = np.vstack([lead[:-1], template]), len(lead) - 1
        flown = float(np.hypot(*np.diff(path, axis=0).T).sum())
        if flown > problem.budget_m:
            # the room was estimated through the template's centre; its first corner may be
            # farther from the launch
            cons.count(["over_budget"])
            return None, 0
        if problem.recover is not None:
            if flown + float(routes.to_go(path[-1:])[0]) > problem.budget_m:
                cons.count(["recovery_position"])
                return None, 0
        return path, n_in
