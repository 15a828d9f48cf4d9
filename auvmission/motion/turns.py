"""Turning manoeuvres: how a vehicle that reaches a waypoint on one heading sets off towards a
target that needs a sharper turn than the motion checks allow.

The turn rule (:mod:`auvmission.motion.constraints`) lets a leg of length ``L`` start with a heading
change of at most ``max_turn_rad(L) = 2 min(atan(L / 2r), acos(r / (r + t)))`` (``r`` the minimum
turn radius, ``t`` the waypoint tolerance). A sharper change is flown as a *polygonal arc*: chords
of one length ``l`` with the same turn ``d`` at the waypoint and at every vertex, so that each
chord passes the turn check on its own. ``d`` is the vehicle's sharpest turn within the waypoint
tolerance, at most 90 degrees, and ``l = 2 r tan(d / 2)`` the shortest chord that allows it: the
vertices lie on a circle of radius ``r / cos(d / 2)``, just wider than the minimum turn radius.
When that chord is longer than the longest piece the caller flies (``max_piece_m``), the chord
is that piece and ``d`` the turn it allows. A wider arc (twice the chord, same turns) is tried as
well, and the last chord may turn by a fraction of ``d`` to line up with the target. After the
arc, the straight leg to the target must need a turn within the limit of its first piece.

Both ways round are tried, vectorised over every number of chords: the shorter turn first (it
wins whenever it works, being shorter); turning the other way handles a target inside the
turning circle on the near side, or terrain that blocks the short way. A target too close to
turn onto at all (near the waypoint, behind it) is reached by running straight on for a chord or
a few before the arc (a teardrop). Every chord and the leg to the target (in pieces of at most
``max_piece_m``) are checked with the motion constraints, terrain included, the heading carried
from leg to leg; the shortest manoeuvre that passes is returned, or ``None`` when none does.
"""

from __future__ import annotations

import math

import numpy as np

from .legs import n_pieces, split_pieces

#: Relative margin kept from the constraints' turn limit, so rounding never fails a planned turn.
TURN_MARGIN = 1e-6

#: Sharpest turn per chord (radians): a coarser polygon strays further from the vehicle's arc.
MAX_CHORD_TURN = 0.5 * math.pi
#: Arcs tried, as multiples of the shortest chord for the turn.
RADIUS_SCALES = (1.0, 2.0)
#: Fractions of the full turn the last chord of the arc may take (to line up with the target).
LAST_TURN_FRACTIONS = (0.25, 0.5, 0.75, 1.0)
#: Straight chords flown before the arc (a teardrop for targets too close to turn onto).
RUN_OUTS = (0, 1, 2, 4)
#: Relative margin kept from the turn limit so that rounding never fails a planned turn.
_MARGIN = TURN_MARGIN
_TWO_PI = 2.0 * math.pi


def chord_geometry(cons, max_chord_m=None, scale=1.0):
    """``(d, l)``: the turn (radians) at each vertex of a manoeuvre's polygonal arc and its chord
    (m): ``scale`` times the shortest chord that allows the turn, at most ``max_chord_m`` and the
    vehicle's maximum leg. ``d <= max_turn_rad(l)`` always holds."""
    r = float(cons.min_turn_radius_m)
    cap = float(cons.max_leg_length_m)
    if max_chord_m is not None:
        cap = min(cap, float(max_chord_m))
    d = min(float(cons.max_turn_tolerance_rad), MAX_CHORD_TURN) * (1.0 - _MARGIN)
    chord = 2.0 * r * math.tan(0.5 * d) * (1.0 + _MARGIN) * float(scale)
    if chord > cap:
        chord = cap
        d = min(d, float(cons.max_turn_rad(chord)) * (1.0 - _MARGIN))
    return d, chord


def turn_needed(cons, p, heading_in, target, max_piece_m=None) -> bool:
    """Whether the straight leg p -> target (its first piece of at most ``max_piece_m``), entered
    on ``heading_in``, needs a sharper turn than the motion checks allow."""
    if heading_in is None or not np.isfinite(heading_in):
        return False
    d = np.asarray(target, dtype=float).reshape(2) - np.asarray(p, dtype=float).reshape(2)
    length = float(np.hypot(*d))
    if length <= 0:
        return False
    first = length / int(n_pieces(length, max_piece_m))
    resid = abs((math.atan2(*d) - float(heading_in) + math.pi) % _TWO_PI - math.pi)
    return resid > float(cons.max_turn_rad(first)) + 1e-9


def turn_towards(constraints, p, heading_in, target, max_piece_m=None, check_target_leg=True):
    """Intermediate waypoints (k, 2) of the manoeuvre at ``p`` after which the leg to ``target``
    is flyable, or ``None`` when there is none.

    Parameters
    ----------
    constraints : Constraints
    p : (2,) the waypoint the vehicle reaches on compass heading ``heading_in`` (radians, 0 =
        north, clockwise; ``None`` or NaN: no heading, so no turn to make)
    target : (2,) where the vehicle goes next
    max_piece_m : the longest piece the leg to the target is flown in (default: the vehicle's
        maximum leg); the turn limit is that of the leg's first piece, and it bounds the chords.
    check_target_leg : also check the leg to the target (its pieces, terrain included); without
        it only the turn onto that leg is ensured.

    ``k = 0`` when the direct leg is flyable. Otherwise the waypoints are the vertices of a
    polygonal arc (see the module notes) and every chord, the turn onto the leg to the target
    and (with ``check_target_leg``) that leg pass the motion checks, heading carried over.
    """
    cons = constraints
    p = np.asarray(p, dtype=float).reshape(2)
    target = np.asarray(target, dtype=float).reshape(2)
    if max_piece_m is None:
        max_piece_m = float(cons.max_leg_length_m)
    if np.hypot(*(target - p)) <= 0:
        return np.empty((0, 2))
    no_heading = heading_in is None or not np.isfinite(heading_in)
    h0 = np.nan if no_heading else float(heading_in)
    if not turn_needed(cons, p, h0, target, max_piece_m):
        if check_target_leg and not _target_legs_ok(cons, p[None, :], np.array([h0]), target,
                                                    max_piece_m)[0]:
            if no_heading:
                return None  # no heading: any direction is open, so a manoeuvre cannot help
        else:
            return np.empty((0, 2))

    # Sequences of chords: (way round, arc width, run-out), the shorter way round first.
    signed = (math.atan2(*(target - p)) - h0 + math.pi) % _TWO_PI - math.pi
    first = 1.0 if signed >= 0 else -1.0
    geoms = list(dict.fromkeys(chord_geometry(cons, max_piece_m, s) for s in RADIUS_SCALES))
    geoms = [(d, l) for d, l in geoms if d > 0 and l > 0]
    if not geoms:
        return None
    combos = [(side, d, l, ro) for d, l in geoms for side in (first, -first) for ro in RUN_OUTS]
    side, turn_abs, chord, run = (np.array(c, dtype=float) for c in zip(*combos))
    turn = side * turn_abs
    run = run.astype(np.int64)
    s = len(combos)
    n_arc = int(math.ceil(_TWO_PI / turn_abs.min())) + 1
    n = int(run.max()) + n_arc  # chords per sequence
    i = np.arange(n + 1)
    # heading on reaching vertex i (vertex 0 is p): straight for the run-out, then turning
    n_turned = np.clip(i[None, :] - run[:, None], 0, None)
    h_at = h0 + turn[:, None] * n_turned
    steps = chord[:, None, None] * np.stack([np.sin(h_at[:, 1:]), np.cos(h_at[:, 1:])], axis=-1)
    verts = np.concatenate([np.broadcast_to(p, (s, 1, 2)), p + np.cumsum(steps, axis=1)], axis=1)
    # the arc's last chord (chord i + 1) may turn by a fraction of the full turn
    frac = np.asarray(LAST_TURN_FRACTIONS, dtype=float)
    h_end = h_at[:, :-1, None] + turn[:, None, None] * frac[None, None, :]  # (s, n, f)
    v_end = verts[:, :-1, None, :] + chord[:, None, None, None] * np.stack(
        [np.sin(h_end), np.cos(h_end)], axis=-1)
    # the last chord turns (after the run-out), and the arc turns at most one full circle
    turns_made = n_turned[:, :-1, None] + frac[None, None, :]
    usable = ((i[None, :-1] >= run[:, None])[:, :, None]
              & (turns_made * turn_abs[:, None, None] <= _TWO_PI + turn_abs[:, None, None]))
    # the residual turn onto the leg to the target, within the limit of its first piece
    to = target - v_end
    dist = np.hypot(to[..., 0], to[..., 1])
    resid = np.abs((np.arctan2(to[..., 0], to[..., 1]) - h_end + math.pi) % _TWO_PI - math.pi)
    limit = cons.max_turn_rad(dist / n_pieces(dist, max_piece_m))
    ok = usable & (dist > 0) & (resid <= limit * (1.0 - _MARGIN))
    if not ok.any():
        return None
    # the full chords flown before each candidate's last chord must all pass
    n_full = int(np.flatnonzero(ok.any(axis=(0, 2))).max())
    if n_full:
        codes = cons.leg_codes(verts[:, :n_full].reshape(-1, 2),
                          verts[:, 1:n_full + 1].reshape(-1, 2),
                          h_at[:, :n_full].reshape(-1)).reshape(s, n_full)
        prefix = np.concatenate([np.ones((s, 1), bool), np.cumprod(codes == 0, axis=1) > 0],
                                axis=1)
        ok[:, :n_full + 1] &= prefix[:, :, None]
    cs, ck, cf = np.nonzero(ok)  # sequence, full chords before the last chord, its fraction
    if cs.size == 0:
        return None
    order = np.argsort((ck + 1) * chord[cs] + dist[cs, ck, cf], kind="stable")  # shortest first
    cs, ck, cf = cs[order], ck[order], cf[order]
    good = cons.leg_codes(verts[cs, ck], v_end[cs, ck, cf], h_at[cs, ck]) == 0
    cs, ck, cf = cs[good], ck[good], cf[good]
    if check_target_leg and cs.size:
        good = _target_legs_ok(cons, v_end[cs, ck, cf], h_end[cs, ck, cf], target, max_piece_m)
        cs, ck, cf = cs[good], ck[good], cf[good]
    if cs.size == 0:
        return None
    a, k, f = int(cs[0]), int(ck[0]), int(cf[0])
    return np.vstack([verts[a, 1:k + 1], v_end[a, k, f][None, :]])


def _target_legs_ok(cons, starts, headings, target, max_piece_m):
    """Whether the leg from each start to ``target``, in equal pieces of at most ``max_piece_m``
    and entered on ``headings`` (NaN: no turn check), passes the motion checks."""
    starts = np.asarray(starts, dtype=float).reshape(-1, 2)
    return pieces_valid(cons, starts, np.broadcast_to(target, starts.shape), max_piece_m,
                        heading_in=headings)


def pieces_valid(constraints, a, b, piece_m, heading_in=None, return_codes=False):
    """Whether each leg ``a[i] -> b[i]``, flown in equal pieces of at most ``piece_m`` and
    entered on ``heading_in[i]`` (NaN or None: no turn check), passes the motion checks (nothing
    counted); with ``return_codes`` also the reason code of each leg's first failing piece."""
    a = np.asarray(a, dtype=float).reshape(-1, 2)
    b = np.asarray(b, dtype=float).reshape(-1, 2)
    if len(a) == 0:
        empty = np.zeros(0, dtype=bool)
        return (empty, np.zeros(0, dtype=np.int64)) if return_codes else empty
    p0, p1, leg, j = split_pieces(a, b, piece_m)
    h = np.arctan2(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])[leg]  # collinear: no turn inside
    first = j == 0
    h[first] = np.nan if heading_in is None else \
        np.broadcast_to(np.asarray(heading_in, dtype=float), (len(a),))[leg[first]]
    codes = constraints.leg_codes(p0, p1, h)
    bad = np.bincount(leg, weights=(codes != 0).astype(float), minlength=len(a)) > 0
    if not return_codes:
        return ~bad
    leg_code = np.zeros(len(a), dtype=np.int64)
    failing = np.flatnonzero(codes != 0)[::-1]  # the last write wins: the first failing piece
    leg_code[leg[failing]] = codes[failing]
    return ~bad, leg_code
