"""Baselines a field team flies today, scored like the planners, and budget equivalence.

* :func:`lawnmower`: a full-coverage lawnmower over the operating area (or the raster's valid
  area). Lines run along the site's long axis (the principal axis of the flyable cells), spaced by
  the payload's across-track footprint at the survey altitude less the side ``overlap``
  (``line_spacing_m`` overrides). Each line is sampled at the constraints' sample spacing, the
  parts over unflyable cells dropped, the rest split into pieces of at most
  :func:`piece_length_m` and every piece checked (``legs_valid``); a failing piece is dropped, so
  a line may be split. Consecutive pieces are joined, lines boustrophedon, by the manoeuvres the
  vehicle can fly (:func:`auvmission.motion.turns.turn_towards`, every chord and the leg to the
  target checked, heading carried); a piece that cannot be reached is dropped. With a launch the
  survey starts at the line end nearest it, behind the checked transit from it. The checks use
  the drift radius of a budget-long dive (the constraints' ``along_default_m``): a full survey is
  many dives, and each of its prefixes up to a dive's length is one.
* :func:`prefix`: the first ``length_m`` metres of a survey (exact), with the checked way back to
  the recovery point added when the problem has one.
* :func:`broad_grid`: the paper's five-segment broad grid of a given length, centred on the
  flyable area along its long axis (then random placements from ``seed`` until one passes).
* :class:`PrefixScorer`: the held-out scores of every prefix of a survey, exactly as
  :meth:`HeldOutFits.score` scores ``prefix(path, L)`` (its samples are those of the whole legs
  before the cut, precomputed once, and those of the cut leg), so a bisection over prefix lengths
  costs one pass over the survey.
* :func:`equivalent_length`: bisection over prefix lengths for the shortest prefix that reaches
  a target M_K (or M_C). M_K of a prefix never rises with its length (the whole legs' samples of a
  shorter prefix are among a longer one's; only the cut leg's own samples differ), so the
  bisection is valid to within the sampling of one leg.
* :func:`baseline_study`: both, over an evaluation's planners and budgets: the lawnmower length
  needed to reach each planner run's held-out M_K, per held-out fit, as a ratio to the budget.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import plot
from ..core.errors import InputError, PlanningError
from ..core.io import jsonable
from ..motion.legs import incoming_headings, path_length, sample_legs
from ..motion.routing import Router
from ..motion.turns import pieces_valid, turn_towards
from ..planners import templates as T
from ..vehicle.payload import footprint_m

__all__ = ["BASELINES", "EQUIVALENCE_FIGURE", "DEFAULT_SIDE_OVERLAP", "PrefixScorer", "BaselineStudy", "baseline_study",
           "broad_grid", "equivalent_length", "lawnmower", "line_spacing_m", "long_axis",
           "piece_length_m", "plot_equivalence", "prefix"]

#: The figure of M_K against distance flown.
EQUIVALENCE_FIGURE = "baseline_equivalence.png"
#: The baselines ``evaluate --baseline`` knows.
BASELINES = ("lawnmower", "broad-grid")
#: Side overlap of neighbouring lines' image swaths (fraction).
DEFAULT_SIDE_OVERLAP = 0.2
#: Longest piece of a lawnmower line, in cells (and at most the vehicle's longest leg).
PIECE_CELLS = 10
#: Pieces further along a line tried when one cannot be reached.
SKIP_TRIES = 3
#: Lines ahead of the current one searched for the next piece.
LOOKAHEAD = 2
#: Pieces tried (nearest first) before giving up on joining one.
JOIN_TRIES = 8
#: Pieces of each nearby line tried, nearest first.
PER_LINE_TRIES = 3
#: Pieces given up, at most, to get out of places the terrain leaves no way on from.
MAX_BACKTRACKS = 2000
#: Pieces given up, at most, at one place.
BACKTRACK_DEPTH = 4
#: Line ends tried, nearest first, for the transit from the launch.
LAUNCH_TRIES = 40
#: Of those, the ones tried through the node grid when no straight join reaches them.
ROUTED_TRIES = 4


# ---------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------

def flyable_cells(problem) -> np.ndarray:
    """(n, 2) centres of the cells where the vehicle may be (state-valid, operating area and
    zones included)."""
    b = problem.bathymetry
    rr, cc = np.nonzero(b.valid if problem.area_mask is None else (b.valid & problem.area_mask))
    x, y = b.rc_to_xy(rr, cc)
    pts = np.column_stack([x, y])
    ok = np.zeros(len(pts), dtype=bool)
    for s in range(0, len(pts), 200_000):
        ok[s:s + 200_000] = problem.constraints.state_valid(pts[s:s + 200_000])
    if not ok.any():
        raise PlanningError("no cell of the area is flyable for the vehicle: no lawnmower")
    return pts[ok]


def long_axis(pts) -> tuple[np.ndarray, float]:
    """(centre, compass bearing in radians) of the principal axis of points (n, 2)."""
    pts = np.asarray(pts, dtype=float)
    centre = pts.mean(axis=0)
    if len(pts) < 2:
        return centre, 0.0
    w, v = np.linalg.eigh(np.cov((pts - centre).T))
    e = v[:, int(np.argmax(w))]
    b = math.atan2(e[0], e[1]) % math.pi  # a line has no direction: [0, pi)
    return centre, b


def line_spacing_m(problem, overlap: float = DEFAULT_SIDE_OVERLAP) -> float:
    """The payload's across-track footprint at the survey altitude times ``1 - overlap``."""
    overlap = float(overlap)
    if not 0.0 <= overlap < 1.0:
        raise InputError(f"side overlap {overlap!r}: give a fraction in [0, 1)")
    payload = getattr(problem.vehicle, "payload", None)
    if payload is None:
        raise InputError("the vehicle has no payload to size the lawnmower's lines; give "
                         "--line-spacing METRES")
    _, across = footprint_m(payload, problem.vehicle.survey_altitude_m)
    return float(across) * (1.0 - overlap)


_footprint_spacing = line_spacing_m


def piece_length_m(problem) -> float:
    """Longest piece of a lawnmower line: :data:`PIECE_CELLS` cells, at most the longest leg."""
    cap = float(problem.constraints.max_leg_length_m)
    return float(min(PIECE_CELLS * problem.cell_size, cap if math.isfinite(cap) else math.inf))


def _line_pieces(problem, centre, bearing, pts, spacing, piece):
    """Per line (in order across the site): its flyable, checked pieces as (m, 2, 2) arrays in
    the +u direction."""
    cons = problem.constraints
    u_dir = np.array([math.sin(bearing), math.cos(bearing)])
    v_dir = np.array([math.cos(bearing), -math.sin(bearing)])
    rel = pts - centre
    u, v = rel @ u_dir, rel @ v_dir
    half = 0.5 * problem.cell_size
    u0, u1 = float(u.min()) - half, float(u.max()) + half
    v0, v1 = float(v.min()), float(v.max())
    n_lines = max(int(math.floor((v1 - v0) / spacing)) + 1, 1)
    offs = v0 + 0.5 * ((v1 - v0) - (n_lines - 1) * spacing) + spacing * np.arange(n_lines)
    step = float(cons.sample_spacing_m)
    us = np.arange(u0, u1 + step, step)
    room = 2.0 * float(cons.min_turn_radius_m) + float(problem.vehicle.waypoint_tolerance_m)
    lines = []
    for off in offs:
        xy = centre + us[:, None] * u_dir + off * v_dir
        ok = cons.state_valid(xy)
        segs = []
        if ok.any():
            edge = np.diff(np.r_[0, ok.astype(np.int8), 0])
            starts, stops = np.flatnonzero(edge == 1), np.flatnonzero(edge == -1) - 1
            for a, b in zip(starts, stops):
                # room to turn before the unflyable water at either end
                ua, ub = us[a] + room, us[b] - room
                length = ub - ua
                if length < max(2 * step, room):
                    continue
                n = max(int(math.ceil(length / piece - 1e-9)), 1)
                t = ua + length * np.arange(n + 1) / n
                p = centre + t[:, None] * u_dir + off * v_dir
                segs.append(np.stack([p[:-1], p[1:]], axis=1))
        if segs:
            segs = np.concatenate(segs)
            fwd = pieces_valid(cons, segs[:, 0], segs[:, 1], piece)
            rev = pieces_valid(cons, segs[:, 1], segs[:, 0], piece)
            keep = fwd | rev
            lines.append((segs[keep], fwd[keep], rev[keep]))
        else:
            lines.append((np.empty((0, 2, 2)), np.zeros(0, bool), np.zeros(0, bool)))
    return lines


def _join(cons, path, target, piece):
    """Waypoints to append to ``path`` (list of points) to reach ``target`` (turns included), or
    None when the vehicle cannot get there."""
    if not path:
        return [np.asarray(target, dtype=float)]
    p = path[-1]
    h = None
    if len(path) >= 2:
        d = path[-1] - path[-2]
        h = float(math.atan2(d[0], d[1]))
    turn = turn_towards(cons, p, h, target, max_piece_m=piece)
    if turn is None:
        return None
    return [*turn, np.asarray(target, dtype=float)]


class _Gaps:
    """Checked transits across the gaps between pieces (the router's node grid, built once when
    first needed)."""

    def __init__(self, problem, piece):
        self.problem, self.piece, self.router = problem, piece, None

    def way(self, path, target):
        """Waypoints to append to ``path`` to reach ``target`` through the node grid (turns
        flown as checked manoeuvres), or None."""
        from scipy.sparse.csgraph import dijkstra

        if self.router is None:
            self.router = Router(self.problem)
        r = self.router
        if not len(r.nodes):
            return None
        src, _ = r._join(path[-1], to_goal=True)
        dst, d_dst = r._join(target, to_goal=False)
        if not len(src) or not len(dst):
            return None
        # the nodes the vehicle can turn onto from its heading (first legs kept)
        firsts = {}
        for i in src:
            step = _join(self.problem.constraints, path, r.nodes[i], self.piece)
            if step is not None:
                firsts[int(i)] = step
        if not firsts:
            return None
        src = np.fromiter(firsts, dtype=np.int64)
        dist, pred, origin = dijkstra(r._graph, indices=src, min_only=True,
                                      return_predecessors=True)
        total = dist[dst] + d_dst
        if not np.isfinite(total).any():
            return None
        end = int(dst[int(np.argmin(total))])
        chain = r._chain(end, pred, toward_root=True)[::-1]
        first = firsts[chain[0]]
        out = list(path[-2:]) + first
        added = list(first)
        pts = r._straighten([first[-1], *r.nodes[chain[1:]], np.asarray(target, dtype=float)])
        for q in pts[1:]:
            step = _join(self.problem.constraints, out, q, self.piece)
            if step is None:
                return None
            out += step
            added += step
        return added


def _extension_ok(cons, path, ext) -> bool:
    """Whether the legs from ``path``'s end through ``ext`` pass the finished path's checks
    (heading carried from ``path``, turn arcs included)."""
    if not path:
        return True
    head = [np.asarray(q, dtype=float) for q in path[-2:]]
    pts = np.asarray([*head, *ext], dtype=float)
    h = incoming_headings(pts)
    s = len(head) - 1
    codes = cons.leg_codes(pts[s:-1], pts[s + 1:], h[s:], arcs=True)
    return bool((codes == 0).all())


def lawnmower(problem, line_spacing_m: float | None = None,
              overlap: float = DEFAULT_SIDE_OVERLAP) -> dict:
    """The full-coverage lawnmower of ``problem`` (see the module notes).

    Returns ``{"waypoints" (n, 2), "leg_kinds" (survey / turn / transit), "line_spacing_m",
    "bearing_deg", "n_lines", "pieces", "pieces_dropped", "length_m"}``."""
    cons = problem.constraints
    spacing = _footprint_spacing(problem, overlap) if line_spacing_m is None \
        else float(line_spacing_m)
    if not (spacing > 0 and math.isfinite(spacing)):
        raise InputError(f"line spacing {spacing!r}: give a positive distance in metres")
    pts = flyable_cells(problem)
    centre, bearing = long_axis(pts)
    piece = piece_length_m(problem)
    lines = _line_pieces(problem, centre, bearing, pts, spacing, piece)
    n_pieces = int(sum(len(s) for s, _, _ in lines))
    fwd_ok = [f for _, f, _ in lines]
    rev_ok = [r for _, _, r in lines]
    lines = [s for s, _, _ in lines]
    if not any(len(s) for s in lines):
        raise PlanningError("no flyable lawnmower line fits the area")
    # the four ways through: first line from either end, lines in either order
    order = list(range(len(lines)))
    candidates = []
    for rev_lines in (False, True):
        ids = order[::-1] if rev_lines else order
        for flip in (False, True):
            candidates.append((ids, flip))

    def first_point(ids, flip):
        for i in ids:
            if len(lines[i]):
                return lines[i][-1, 1] if flip else lines[i][0, 0]

    ids, flip = candidates[0]
    if problem.start is not None:
        ids, flip = min(candidates, key=lambda c: float(np.hypot(
            *(first_point(*c) - problem.start))))
    path, kinds = [], []
    lead = None
    if problem.start is not None:
        router = problem.transit_router()
        lead = router.way_from_launch(first_point(ids, flip))
        if lead is None:  # the nearest line ends the launch can reach
            ends = np.concatenate([s.reshape(-1, 2) for s in lines if len(s)])
            for q in ends[np.argsort(np.hypot(*(ends - problem.start).T))][:LAUNCH_TRIES]:
                lead = router.way_from_launch(q)
                if lead is not None:
                    break
        if lead is None:
            raise PlanningError("no checked transit leads from the launch to the lawnmower")
        path = [np.asarray(q, dtype=float) for q in lead[:-1]]
        kinds = ["transit"] * max(len(path) - 1, 0)
    # pieces in sweep order: (line rank, piece); the first piece entered from the chosen end
    rank = {i: r for r, i in enumerate(ids)}
    todo = {i: set(range(len(lines[i]))) for i in ids if len(lines[i])}
    n_kept = 0
    stack, backtracks, snapshot = [], 0, None
    # how far a piece of the lines at hand may be to be joined directly (farther: the sweep
    # goes on there only when nothing nearer can be reached)
    reach = 3.0 * spacing + 2.0 * piece
    gaps = _Gaps(problem, piece)
    cur = ids[0]
    pos = None
    if path:
        pos = path[-1]
    else:
        first = next(i for i in ids if len(lines[i]))
        k0 = len(lines[first]) - 1 if flip else 0
        pos = lines[first][k0, 1 if flip else 0]
        cur = first
    while todo:
        # candidates: the pieces of this line and the next LOOKAHEAD lines of the sweep, this
        # line first, nearest end first; then any piece, nearest first
        def options(line, off):
            """(off, distance, line, piece, reversed) of a line's remaining pieces, by the
            distance to the end they are entered at."""
            ks = np.fromiter(todo[line], dtype=np.int64)
            segs = lines[line][ks]
            da = np.hypot(*(segs[:, 0] - pos).T)
            db = np.hypot(*(segs[:, 1] - pos).T)
            dist = np.r_[np.where(fwd_ok[line][ks], da, np.inf),
                         np.where(rev_ok[line][ks], db, np.inf)]
            order = np.argsort(dist, kind="stable")
            order = order[np.isfinite(dist[order])]
            n = len(ks)
            return [(off, float(dist[o]), line, int(ks[o % n]), bool(o >= n)) for o in order]

        def candidates():
            # this line and the next LOOKAHEAD lines of the sweep, the nearest few of each;
            # then (only when none of those can be reached) the nearest pieces anywhere
            r0 = rank[cur]
            window = range(r0, min(r0 + LOOKAHEAD + 1, len(ids)))
            for r in window:
                if ids[r] in todo:
                    yield from [o for o in options(ids[r], r - r0)[:PER_LINE_TRIES]
                                if o[1] <= reach]
            far = []
            for i in todo:
                if rank[i] not in window:
                    far += options(i, 99)[:JOIN_TRIES]
            far.sort(key=lambda o: o[1])
            yield from far[:JOIN_TRIES]

        cands = candidates()
        done = False
        routed = 0
        for _, dist, i, k, rev in cands:
            a, b = lines[i][k][::-1] if rev else lines[i][k]
            if path and dist < 1e-6:
                step = []
                if not _extension_ok(cons, path, [b]):
                    continue
            else:
                step = _join(cons, path, a, piece)
                if step is not None and not _extension_ok(cons, path, [*step, b]):
                    step = None
                if step is None and path and routed < ROUTED_TRIES:
                    routed += 1
                    step = gaps.way(path, a)
                    if step is not None and not _extension_ok(cons, path, [*step, b]):
                        step = None
                if step is None:
                    continue
            stack.append((len(path), len(kinds), cur, pos))
            kinds += ["transit" if lead is not None and n_kept == 0 else "turn"] * \
                (len(step) - (0 if path else 1))
            path += step
            path.append(b)
            kinds.append("survey")
            n_kept += 1
            todo[i].discard(k)
            if not todo[i]:
                del todo[i]
            cur, pos, done = i, b, True
            break
        if done:
            snapshot = None
            continue
        # stuck (the terrain leaves no way on): give up the last few pieces and go on from
        # before them; when that does not help, keep what was flown and drop the rest
        if snapshot is None:
            snapshot = (list(path), list(kinds), list(stack), n_kept, cur, pos, 0)
        elif snapshot[-1] >= BACKTRACK_DEPTH or not stack or backtracks >= MAX_BACKTRACKS:
            path, kinds, stack, n_kept, cur, pos, _ = snapshot
            break
        backtracks += 1
        snapshot = snapshot[:-1] + (snapshot[-1] + 1,)
        if stack:
            n_path, n_kinds, cur, pos = stack.pop()
            del path[n_path:], kinds[n_kinds:]
            n_kept -= 1
        else:
            first = min(todo, key=lambda i: rank[i])
            k0 = min(todo[first])
            todo[first].discard(k0)
            if not todo[first]:
                del todo[first]
            if not path and todo:
                nxt = min(todo, key=lambda i: rank[i])
                pos, cur = lines[nxt][min(todo[nxt]), 0], nxt
    wp = np.asarray(path, dtype=float)
    return {"waypoints": wp, "leg_kinds": kinds, "line_spacing_m": spacing,
            "bearing_deg": math.degrees(bearing), "n_lines": int(sum(1 for s in lines if len(s))),
            "pieces": n_pieces, "pieces_dropped": n_pieces - n_kept, "piece_m": piece,
            "length_m": path_length(wp)}


def leg_failures(problem, waypoints) -> np.ndarray:
    """Indices of the legs of a survey that fail the motion checks (heading carried, turn arcs
    included), at the drift radius of a budget-long dive."""
    wp = np.asarray(waypoints, dtype=float)
    if len(wp) < 2:
        return np.zeros(0, dtype=np.int64)
    codes = problem.constraints.leg_codes(wp[:-1], wp[1:], incoming_headings(wp), arcs=True)
    return np.flatnonzero(codes != 0)


def prefix(path, length_m: float, problem=None) -> np.ndarray:
    """The first ``length_m`` metres of ``path`` (cut inside a leg where it ends there). With a
    ``problem``: a cut leg too short for the turn at its start is left out (the prefix ends at
    the waypoint before it), and with a recovery point the checked way back from the end is
    appended (PlanningError when there is none)."""
    wp = np.asarray(path, dtype=float)
    if len(wp) < 2 or length_m >= path_length(wp):
        out = wp.copy()
    else:
        seg = np.hypot(*np.diff(wp, axis=0).T)
        cum = np.r_[0.0, np.cumsum(seg)]
        length_m = max(float(length_m), 0.0)
        j = int(np.searchsorted(cum, length_m, side="right")) - 1  # last waypoint at or before
        j = min(j, len(seg) - 1)
        t = min((length_m - cum[j]) / seg[j], 1.0) if seg[j] > 0 else 0.0
        cut = wp[j] + t * (wp[j + 1] - wp[j])
        out = np.vstack([wp[:j + 1], cut[None, :]]) if t > 0 else wp[:j + 1].copy()
    if problem is not None and len(out) >= 3 and not _extension_ok(
            problem.constraints, list(out[:-1]), [out[-1]]):
        out = out[:-1]  # a cut just after a corner leaves too short a leg to turn onto
    if problem is not None and problem.recover is not None:
        out = with_way_back(problem, out)
    return out


def with_way_back(problem, wp) -> np.ndarray:
    """``wp`` with the checked way back to the recovery point appended."""
    router = problem.transit_router()
    if np.hypot(*(wp[-1] - problem.recover)) <= float(problem.recover_radius_m) + 1e-9:
        return wp
    cons = problem.constraints
    for drop in range(0, min(4, len(wp) - 1)):
        keep = wp[:len(wp) - drop]
        h = float(math.atan2(*(keep[-1] - keep[-2]))) if len(keep) >= 2 else None
        back = router.way_back(keep[-1], heading=h, along=path_length(keep))
        # the turn onto the way back (a cut may leave too short a leg to turn at its start)
        if back is not None and _extension_ok(cons, [*keep[:-1]], [keep[-1], *back]):
            return np.vstack([keep, back])
    raise PlanningError("no checked way back to the recovery point from the survey's end")


def broad_grid(problem, budget_m: float, seed: int = 0, tries: int = 200) -> np.ndarray:
    """The paper's broad grid (five equal segments, :func:`auvmission.planners.templates
    .broad_grid`) of ``budget_m`` metres in all, transits from the launch and back to the
    recovery point included: first centred on the flyable area along its long axis, then at
    random places and bearings drawn from ``seed``; the first whose whole path passes
    ``path_valid``. PlanningError when none does."""
    cons = problem.constraints
    geom = T.corner_geometry(problem)
    pts = flyable_cells(problem)
    centre, bearing = long_axis(pts)
    rng = np.random.default_rng(int(seed))
    piece = T.piece_length_m(problem)
    budget_m = float(budget_m)
    routes = problem.transit_router() if (problem.start is not None or
                                          problem.recover is not None) else None
    for i in range(int(tries)):
        if i == 0:
            c, b, mirror = centre, bearing, False
        else:
            c = pts[rng.integers(0, len(pts))]
            b, mirror = float(rng.uniform(0, 2 * math.pi)), bool(rng.random() < 0.5)
        length = budget_m
        if routes is not None:
            if problem.start is not None:
                length -= float(routes.from_launch(c[None, :])[0])
            if problem.recover is not None:
                length -= float(routes.to_go(c[None, :])[0])
        # with transits, the grid takes what they leave (their estimate may be short)
        for scale in ((1.0, 0.9, 0.8) if routes is not None else (1.0,)):
            grid_len = scale * length
            if not (grid_len > 0 and math.isfinite(grid_len)):
                break
            seg = (grid_len + 4.0 * geom.shortening_m) / 5.0
            if seg < 2.0 * geom.setback_m + geom.min_leg_m:
                break
            corners = T.place(T.cut_corners(T.broad_grid(seg), geom), c, b, mirror)
            wp = T.split_legs(corners, piece, geom.min_leg_m)
            if problem.start is not None:
                lead = routes.way_from_launch(wp[0])
                if lead is None:
                    continue
                wp = np.vstack([lead[:-1], wp])
            if problem.recover is not None:
                try:
                    wp = with_way_back(problem, wp)
                except PlanningError:
                    continue
            if path_length(wp) > budget_m + 1e-6:
                continue
            ok, _ = cons.path_valid(wp, launch=problem.start, recover=problem.recover,
                                    recover_radius_m=problem.recover_radius_m)
            if ok:
                return wp
    raise PlanningError(f"no {budget_m:g} m broad grid passes the vehicle's checks on this site")


# ---------------------------------------------------------------------------------------------
# Scoring prefixes
# ---------------------------------------------------------------------------------------------

class PrefixScorer:
    """Held-out scores of the prefixes of one survey: ``score(L)`` equals
    ``fits.score(prefix(path, L), features, spacing)`` (see the module notes)."""

    def __init__(self, fits, features, spacing, path, chunk=20_000):
        self.fits, self.features, self.spacing = fits, features, float(spacing)
        wp = np.asarray(path, dtype=float)
        d = np.diff(wp, axis=0)
        seg = np.hypot(d[:, 0], d[:, 1])
        keep = seg > 0
        self.wp = np.vstack([wp[:1], wp[1:][keep]])  # zero-length legs add nothing
        self.seg = seg[keep]
        self.cum = np.r_[0.0, np.cumsum(self.seg)]
        self.length_m = float(self.cum[-1])
        n_legs = len(self.seg)
        if n_legs:
            pts, counts = sample_legs(self.wp[:-1], self.wp[1:], self.spacing)
            pts[np.cumsum(counts) - 1] = self.wp[1:]
            leg = np.repeat(np.arange(n_legs), counts) + 1
        else:
            pts, leg = np.empty((0, 2)), np.zeros(0, dtype=np.int64)
        pts = np.vstack([self.wp[:1], pts])
        leg = np.r_[0, leg]  # row 0: the first point; row j: leg j - 1
        z = features.sample(pts[:, 0], pts[:, 1])
        ok = np.isfinite(z).all(axis=1)
        z, leg = z[ok], leg[ok]
        self.ks = fits.ks
        # per fit: per K the running min distance of every centre after each leg, and the
        # first row at which each mixture cluster is visited
        self.cmin, self.first = [], []
        rows = n_legs + 1
        for sp, centres in zip(fits.spaces_, fits.centres_):
            per_k = {k: np.full((rows, len(centres[k])), np.inf) for k in self.ks}
            first = np.full(sp.n_clusters_, np.iinfo(np.int64).max)
            for s in range(0, len(z), chunk):
                zz, ll = z[s:s + chunk], leg[s:s + chunk]
                zw = sp.transform(zz)
                run = np.flatnonzero(np.diff(ll, prepend=-1))
                for k in self.ks:
                    dist = _dist(zw, centres[k])
                    mins = np.minimum.reduceat(dist, run, axis=0)
                    per_k[k][ll[run]] = np.minimum(per_k[k][ll[run]], mins)
                lab = sp.labels(zz)
                good = (lab >= 0) & (lab < sp.n_clusters_)
                np.minimum.at(first, lab[good], ll[good])
            for k in self.ks:
                np.minimum.accumulate(per_k[k], axis=0, out=per_k[k])
            self.cmin.append(per_k)
            self.first.append(first)

    def score(self, length_m: float) -> dict:
        """The held-out scores of the prefix of ``length_m`` metres (as :meth:`HeldOutFits.score`;
        M_K inf where no sample has features yet)."""
        L = min(max(float(length_m), 0.0), self.length_m)
        j = int(np.searchsorted(self.cum, L, side="right")) - 1  # whole legs before the cut
        part = None
        if j < len(self.seg) and L > self.cum[j]:
            t = (L - self.cum[j]) / self.seg[j]
            cut = self.wp[j] + t * (self.wp[j + 1] - self.wp[j])
            pts, _ = sample_legs(self.wp[j:j + 1], cut[None, :], self.spacing)
            pts[-1] = cut
            zp = self.features.sample(pts[:, 0], pts[:, 1])
            part = zp[np.isfinite(zp).all(axis=1)]
            if not len(part):
                part = None
        by_k = {k: [] for k in self.ks}
        mc = []
        for f, (sp, centres) in enumerate(zip(self.fits.spaces_, self.fits.centres_)):
            zw = sp.transform(part) if part is not None else None
            for k in self.ks:
                d = self.cmin[f][k][j]
                if zw is not None:
                    d = np.minimum(d, _dist(zw, centres[k]).min(axis=0))
                by_k[k].append(float(d.sum()))
            seen = self.first[f] <= j
            if part is not None:
                lab = sp.labels(part)
                lab = lab[(lab >= 0) & (lab < sp.n_clusters_)]
                seen = seen.copy()
                seen[lab] = True
            mc.append(float(np.count_nonzero(seen)) / sp.n_clusters_)
        return {"m_k": list(by_k[int(self.fits.n_centres)]), "m_c": mc,
                "m_k_by_k": {str(k): v for k, v in by_k.items()}}


def _dist(zw, centres):
    """(n, K) distances of whitened features to centres."""
    diff = zw[:, None, :] - np.asarray(centres)[None, :, :]
    return np.sqrt(np.einsum("nkd,nkd->nk", diff, diff))


def equivalent_length(score, target: float, length_m: float, fit: int = 0, key: str = "m_k",
                      tol_m: float = 1.0, lo_m: float = 0.0):
    """The shortest prefix length (to ``tol_m``) whose held-out ``key`` on fit ``fit`` reaches
    ``target`` (M_K at or below it; M_C at or above it), by bisection over prefix lengths from
    ``lo_m`` to ``length_m``; ``None`` when not even the whole survey reaches it. ``score``:
    length -> held-out scores (:meth:`PrefixScorer.score`)."""
    def reached(L):
        v = score(L)[key][fit]
        return v <= target + 1e-12 if key == "m_k" else v >= target - 1e-12

    if not reached(length_m):
        return None
    lo, hi = float(lo_m), float(length_m)
    if reached(lo):
        return lo
    while hi - lo > tol_m:
        mid = 0.5 * (lo + hi)
        if reached(mid):
            hi = mid
        else:
            lo = mid
    return hi


# ---------------------------------------------------------------------------------------------
# The study
# ---------------------------------------------------------------------------------------------

def _stats(values) -> dict:
    """``{"mean", "std", "n"}`` of the finite values (sample std; 0 for one value), as the
    results' tables give them."""
    v = np.array([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    return {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
            "n": int(v.size)}


@dataclass
class BaselineStudy:
    """The baseline of an evaluation and its budget equivalence."""

    kind: str
    budgets: list
    planners: list
    info: dict
    scores: dict  # budget -> held-out stats of the baseline flown to that budget
    equivalence: dict = field(default_factory=dict)  # planner -> budget -> stats
    curve: dict = field(default_factory=dict)  # lengths, m_k mean/std over the fits
    points: dict = field(default_factory=dict)  # planner -> budget -> (D mean, M_K mean, std)

    def for_budget(self, b) -> dict:
        key = f"{float(b):g}"
        return {"kind": self.kind, "info": self.info, "score": self.scores.get(key),
                "equivalence": {p: (self.equivalence.get(p) or {}).get(key)
                                for p in self.planners}}

    def to_dict(self) -> dict:
        return jsonable({"kind": self.kind, "budgets": self.budgets, "planners": self.planners,
                         "info": self.info, "scores": self.scores,
                         "equivalence": self.equivalence, "curve": self.curve,
                         "points": self.points})

    def markdown(self, budgets=None) -> list:
        budgets = self.budgets if budgets is None else budgets
        i = self.info
        name = "Lawnmower" if self.kind == "lawnmower" else "Broad grid"
        lines = [f"## Baseline: {name.lower()}", ""]
        if self.kind == "lawnmower":
            lines += [f"Full-coverage lawnmower: {i['n_lines']} lines along the site's long axis "
                      f"(bearing {i['bearing_deg']:.1f} deg), {i['line_spacing_m']:.2f} m apart "
                      f"({i['spacing_from']}), {i['length_m'] / 1000:.1f} km in all; "
                      f"{i['pieces_dropped']} of {i['pieces']} line pieces dropped (unflyable or "
                      f"unreachable), {i['legs_failing']} legs failing the checks. Its prefix of "
                      "each budget is scored on the same held-out fits"
                      + (", with the way back to recovery" if i.get("recover") else "") + ".", ""]
        else:
            lines += ["The paper's broad grid (five equal segments) of each budget, centred on "
                      "the flyable area along its long axis, scored on the same held-out fits.",
                      ""]
        lines += ["| budget (m) | D (m) | M_K (held-out) | M_C (held-out) |", "|---|---:|---:|---:|"]
        for b in budgets:
            s = self.scores.get(f"{float(b):g}")
            if s is None:
                lines.append(f"| {b:g} | n/a | n/a | n/a |")
                continue
            lines.append(f"| {b:g} | {s['length_m']:.0f} | {_pm(s['m_k'])} | {_pm(s['m_c'])} |")
        if self.equivalence:
            lines += ["", "### Budget equivalence", "",
                      "L_lawnmower / B: the lawnmower prefix length (bisection over flyable "
                      "prefixes of the full survey) that reaches each planner run's held-out "
                      "M_K (or M_C) on each fit, over the budget B; mean ± std over the runs x "
                      "fits, median, and how many reached it within the full survey.", "",
                      "| planner | budget (m) | L / B for M_K | median | reached | "
                      "L / B for M_C | reached |", "|---|---:|---:|---:|---:|---:|---:|"]
            for p in self.planners:
                for b in budgets:
                    e = (self.equivalence.get(p) or {}).get(f"{float(b):g}")
                    if not e:
                        continue
                    mk, mc = e["m_k"], e["m_c"]
                    lines.append(
                        f"| {p} | {b:g} | {_pm(mk['ratio'], 2)} | {_num(mk['median'], 2)} | "
                        f"{mk['reached']}/{mk['n']} | {_pm(mc['ratio'], 2)} | "
                        f"{mc['reached']}/{mc['n']} |")
            allc = self.info.get("all_clusters_m")
            if allc is not None:
                txt = ", ".join("not reached within the full survey" if v is None else f"{v:.0f}"
                                for v in allc)
                lines += ["", f"Lawnmower length at which every mixture cluster is visited, per "
                              f"held-out fit (m): {txt}."]
        return lines + [""]


def _pm(st, dec=3):
    if not st or st.get("mean") is None:
        return "n/a"
    return f"{st['mean']:.{dec}f} ± {st['std']:.{dec}f}"


def _num(v, dec):
    return "n/a" if v is None else f"{v:.{dec}f}"


def _held(stats_in):
    return {"m_k": _stats(stats_in["m_k"]), "m_c": _stats(stats_in["m_c"])}


def baseline_study(problem, results: dict, fits, kind: str = "lawnmower", line_spacing=None,
                   overlap: float = DEFAULT_SIDE_OVERLAP, seed: int = 0,
                   curve_points: int = 120) -> BaselineStudy:
    """The baseline ``kind`` over ``results`` (budget -> EvaluationResult, their runs scored on
    ``fits``) on ``problem`` (the site's problem, at the largest budget)."""
    if kind not in BASELINES:
        raise InputError(f"--baseline {kind!r}: choose from {', '.join(BASELINES)}")
    budgets = sorted(float(b) for b in results)
    planners = list(next(iter(results.values())).planners) if results else []
    feats, spacing = problem.features, problem.sample_spacing_m
    study = BaselineStudy(kind=kind, budgets=budgets, planners=planners, info={}, scores={})
    if kind == "broad-grid":
        for b in budgets:
            try:
                wp = broad_grid(problem, b, seed=seed)
            except PlanningError as exc:
                study.info.setdefault("errors", {})[f"{b:g}"] = str(exc)
                continue
            s = fits.score(wp, feats, spacing)
            study.scores[f"{b:g}"] = {**_held(s), "length_m": path_length(wp),
                                      "waypoints": wp.tolist()}
            study.points.setdefault("broad-grid", {})[f"{b:g}"] = [
                path_length(wp), float(np.mean(s["m_k"])), float(np.std(s["m_k"]))]
        _planner_points(study, results)
        return study
    lm = lawnmower(problem, line_spacing, overlap)
    wp = lm["waypoints"]
    scorer = PrefixScorer(fits, feats, spacing, wp)
    total = scorer.length_m
    study.info = {k: v for k, v in lm.items() if k not in ("waypoints", "leg_kinds")}
    study.info.update(spacing_from="--line-spacing" if line_spacing is not None else
                      f"the camera's across-track footprint at the survey altitude, "
                      f"{overlap:.0%} side overlap", legs_failing=int(len(leg_failures(problem,
                                                                                      wp))),
                      recover=problem.recover is not None, overlap=overlap)
    memo = {}

    def score(L):
        key = round(float(L), 6)
        if key not in memo:
            memo[key] = scorer.score(key)
        return memo[key]

    def flown(L):
        """Distance flown by the prefix of L (with its way back)."""
        if problem.recover is None:
            return min(L, total)
        try:
            return path_length(prefix(wp, L, problem))
        except PlanningError:
            return math.nan

    n_fits = len(fits.spaces_)
    tol = max(float(spacing), 1e-3)
    for b in budgets:
        # the prefix flown within the budget (its way back included)
        L = b
        if problem.recover is not None:
            for _ in range(30):
                f = flown(L)
                if not math.isfinite(f) or f <= b + 1e-6:
                    break
                L -= (f - b) + tol
            L = max(L, 0.0)
        s = scorer.score(L)
        study.scores[f"{b:g}"] = {**_held(s), "length_m": flown(L), "prefix_m": L}
    study.info["all_clusters_m"] = [
        equivalent_length(score, 1.0, total, f, "m_c", tol) for f in range(n_fits)]
    for p in planners:
        eq = {}
        for b in budgets:
            res = results[b]
            mk_r, mc_r = [], []
            for r in res.ok_runs(p):
                if not r.held_out:
                    continue
                for f in range(n_fits):
                    for key, out in (("m_k", mk_r), ("m_c", mc_r)):
                        L = equivalent_length(score, float(r.held_out[key][f]), total, f, key,
                                              tol)
                        out.append(None if L is None else flown(L) / b)
            eq[f"{b:g}"] = {key: {"ratio": _stats([v for v in vals if v is not None]),
                                  "median": (float(np.median([v for v in vals if v is not None]))
                                             if any(v is not None for v in vals) else None),
                                  "reached": sum(v is not None for v in vals), "n": len(vals),
                                  "ratios": vals}
                            for key, vals in (("m_k", mk_r), ("m_c", mc_r))}
        study.equivalence[p] = eq
    # the curve: M_K of prefixes, log-spaced lengths from the smallest budget / 10 to the end
    lo = max(min(budgets) / 10.0, 10 * float(spacing))
    lengths = np.unique(np.r_[np.geomspace(lo, max(total, lo), curve_points), total])
    mk = np.array([score(L)["m_k"] for L in lengths])
    mc = np.array([score(L)["m_c"] for L in lengths])
    study.curve = {"length_m": lengths.tolist(), "m_k_mean": mk.mean(axis=1).tolist(),
                   "m_k_std": mk.std(axis=1, ddof=1).tolist() if n_fits > 1 else [0.0] * len(mk),
                   "m_c_mean": mc.mean(axis=1).tolist()}
    _planner_points(study, results)
    return study


def _planner_points(study, results):
    for p in study.planners:
        for b in study.budgets:
            runs = [r for r in results[b].ok_runs(p) if r.held_out]
            if not runs:
                continue
            mk = [float(np.mean(r.held_out["m_k"])) for r in runs]
            d = [float(r.metrics.get("length_m") or 0.0) for r in runs]
            study.points.setdefault(p, {})[f"{b:g}"] = [
                float(np.mean(d)), float(np.mean(mk)),
                float(np.std(mk, ddof=1)) if len(mk) > 1 else 0.0]


def plot_equivalence(study: BaselineStudy, path, overwrite: bool = False, title=None):
    """M_K (held-out, mean over the fits) against distance flown: the baseline's prefixes as a
    curve (± std over the fits), the planners (and a broad grid) as points with error bars (std
    over the runs)."""
    plt = plot._plt()
    fig, ax = plt.subplots(figsize=(7.0, 4.6))
    c = study.curve
    if c:
        x = np.asarray(c["length_m"])
        m, s = np.asarray(c["m_k_mean"]), np.asarray(c["m_k_std"])
        ok = np.isfinite(m)
        ax.plot(x[ok], m[ok], color="0.25", lw=1.4, label="lawnmower prefixes")
        ax.fill_between(x[ok], (m - s)[ok], (m + s)[ok], color="0.6", alpha=0.3, lw=0)
    markers = "osD^v<>phX*"
    for i, (name, by_b) in enumerate(study.points.items()):
        pts = np.array([v for v in by_b.values()], dtype=float)
        ax.errorbar(pts[:, 0], pts[:, 1], yerr=pts[:, 2], fmt=markers[i % len(markers)],
                    ms=6, capsize=3, label=name)
    for b in study.budgets:
        ax.axvline(b, color="0.8", lw=0.6, ls=":", zorder=0)
    ax.set_xscale("log")
    ax.set_xlabel("distance flown (m)")
    ax.set_ylabel("M_K (held-out, lower is better)")
    ax.set_title(title or "M_K against distance flown")
    ax.legend(fontsize=8)
    ax.grid(True, which="both", alpha=0.2)
    return plot._save(fig, path, overwrite)
