"""Path completion: spend the budget a tree's path leaves over on legs that cover the feature
space (beyond the paper; ``complete`` in InfoRRT, ``cover`` in InfoMCTS).

The paper's selection favours short paths, so on a site small compared with the budget the
trees' best paths stop well short of it. :func:`complete_path` continues such a path leg by leg,
greedily on M_K, the paper's measure of how well a path explains the feature space:

1. **Target.** The pool location in reach with the highest *coverage gain per metre* (the M_K
   decrease its feature would bring, :func:`coverage_gain`, over its distance, at least one
   step) sets the wanted heading. When no location would lower M_K, the location with the
   highest farthest-first reward against the path does (the Aim step, against this path only).
2. **Fan.** Legs of one step in ``n_headings`` headings around the wanted one, each within the
   turn the vehicle can make, are checked at once.
3. **Score.** Each feasible leg scores its M_K decrease plus one step's worth of the best gain
   per metre left from its end (over a short list of the pool: the highest gains and gains per
   metre).
4. **Pick.** The best scoring leg, unless near an obstacle (a heading of the fan failed, or the
   raster's edge within a step) its end is a dead end the vehicle could not leave; then the best
   one that can be left.

It stops where no leg is feasible or the budget is spent. Added legs only add features, so M_K
never rises. Completion legs keep :data:`COMPLETION_INCLINE_MARGIN` (0.8) of the incline limits
where they can (the most distinctive terrain is often the steepest, and the pre-dive replay,
with its turn arcs and finer sampling, found completion legs at the 0.9 limit beyond the
vehicle's limits on 7 of 40 seeds of a synthetic site), the constraints' own only where no leg
could (then none failed).

Measured on a 600 m synthetic site (bluerov2, 300 iterations, 3 restarts, 8 seeds) M_K fell
from 7.37 to 5.00 and every habitat class was visited on every seed (M_H 1.0, from 0.85); on the
Duxbury sample (sparus2, 2500 m, 3000 iterations) from 10.37 to 9.27. Held-out (five feature
spaces the planner never saw), on Duxbury at 2000 iterations over 4 seeds, RRT's M_K / L_B fell
from 0.66 without completion to 0.56 with it.
"""

from __future__ import annotations

import math

import numpy as np

from ..motion.legs import n_steps
from .toolkit import (AimPool, centre_distances, leg_features, objective_terms,
                      planned_max_turn, wrap)

#: Pool locations short-listed per completion leg (by gain and by gain per metre).
COMPLETION_SHORTLIST = 256
#: Share of the vehicle's incline limits the completion's legs may use (the tree's: the
#: constraints' own, 0.9). See the module notes.
COMPLETION_INCLINE_MARGIN = 0.8
_EPS = 1e-9


def completion_constraints(constraints):
    """The constraints the completion's legs must pass: ``constraints`` with the incline limits
    at :data:`COMPLETION_INCLINE_MARGIN` of the vehicle's (never looser than ``constraints``;
    rejections counted with the original's)."""
    return constraints.with_incline_margin(COMPLETION_INCLINE_MARGIN)


def coverage_gain(centre_d, pool_cd, weights=None):
    """M_K decrease if each pool location's feature joined a path whose minimum distance to
    every k-means centre is ``centre_d`` (K,): ``sum_k max(0, centre_d[k] - d(z_i, c_k))``
    (each term times ``weights[k]`` when given: the decrease of the weighted objective)."""
    gain = np.maximum(centre_d[None, :] - pool_cd, 0.0)
    return gain.sum(axis=-1) if weights is None else gain @ np.asarray(weights, dtype=float)


def complete_path(problem, path, budget, step_max, min_step, pool: AimPool, pool_cd,
                  n_headings=16, constraints=None):
    """Spend the budget ``path`` leaves over (see the module notes).

    ``pool`` holds the locations and their whitened features; ``pool_cd`` (N, K) is the distance
    of every pool feature to every k-means centre. A path of one point (a start) leaves with no
    turn limit. The legs must pass ``constraints`` (default :func:`completion_constraints` of the
    problem's), or the problem's own where none does.

    Returns ``(waypoints, centre_d)``: the path and its minimum distance to every centre, whose
    sum is the path's M_K at the problem's sample spacing.
    """
    run = _Completion(problem, path, budget, step_max, min_step, pool, pool_cd, n_headings,
                      constraints)
    return run.complete()


class _Completion:
    """The state of one completion: the path so far, its centre distances and pool rewards."""

    def __init__(self, problem, path, budget, step_max, min_step, pool, pool_cd, n_headings,
                 constraints):
        self.problem = problem
        self.strict = (completion_constraints(problem.constraints) if constraints is None
                       else constraints)
        self.any = problem.constraints
        self.path = [np.asarray(q, dtype=float) for q in np.atleast_2d(path)]
        self.budget, self.step_max, self.min_step = float(budget), float(step_max), min_step
        self.pool, self.pool_cd = pool, pool_cd
        self.centres, self.floor, self.weights = objective_terms(problem)
        self.spacing = float(problem.sample_spacing_m)
        wp = np.asarray(self.path)
        if len(wp) == 1:
            z = problem.features_w(wp)
            z = z[np.isfinite(z).all(axis=1)]
        else:
            z, _ = leg_features(problem, wp[:-1], wp[1:], self.spacing)
            z0 = problem.features_w(wp[:1])
            z = np.vstack([z0[np.isfinite(z0).all(axis=1)], z])
        self.z0 = z
        self.cost = float(np.hypot(*np.diff(wp, axis=0).T).sum()) if len(wp) > 1 else 0.0
        alt = np.arange(1, n_headings) * (2 * math.pi / n_headings)
        half = alt[: len(alt) // 2 + 1]
        self.alt = np.concatenate([[0.0], np.ravel(np.column_stack([half, -half]))])
        self.near = float(problem.cell_size)
        self.n_short = min(COMPLETION_SHORTLIST, len(pool))
        x0, y0, x1, y1 = problem.bathymetry.bounds
        self.lo, self.hi = np.array([x0, y0]), np.array([x1, y1])

    def complete(self):
        if len(self.z0) == 0 or len(self.pool) == 0:
            return np.asarray(self.path), np.full(len(self.centres), np.inf)
        self.centre_d = np.minimum(self.floor, centre_distances(self.z0, self.centres))
        # the pool's farthest-first rewards against this path, computed only when a leg needs
        # them (no location lowers M_K): the features are kept until then
        self._reward = None
        self._uncounted = [self.z0]
        while self.budget - self.cost >= self.min_step - _EPS:
            if not self._one_leg():
                break
        return np.asarray(self.path), self.centre_d

    # ------------------------------------------------------------------ one leg
    def _one_leg(self) -> bool:
        p0 = self.path[-1]
        h = math.atan2(*(self.path[-1] - self.path[-2])) if len(self.path) >= 2 else None
        left = self.budget - self.cost
        step = min(self.step_max, left)
        want, gain, rate, scoring = self._target(p0, left, step)
        ends, tried = self._fan(p0, h, want, step)
        ok = self.strict.motion_valid_many(p0, ends, heading_in=h, along_m=self.cost)
        if not ok.any() and self.any is not self.strict:  # no leg with headroom
            ok = self.any.motion_valid_many(p0, ends, heading_in=h, along_m=self.cost)
        if not ok.any():
            return False
        cand = np.flatnonzero(ok)
        score, leg_z = self._score(p0, ends[cand], step, gain, rate, scoring)
        order = cand[np.argsort(-np.round(score, 12), kind="stable")]
        j = self._pick(order, ends, tried, ok, cand, step)
        lz = leg_z[int(np.flatnonzero(cand == j)[0])]
        if len(lz):
            self._uncounted.append(lz)
            np.minimum(self.centre_d, centre_distances(lz, self.centres), out=self.centre_d)
        p1 = ends[j]
        self.cost += float(math.hypot(*(p1 - p0)))
        self.path.append(p1)
        return True

    def reward(self) -> AimPool:
        """The pool with its farthest-first rewards against the path so far (and against the
        features collected before)."""
        if self._reward is None:
            self._reward = AimPool(self.pool.xy, self.pool.z)
            prior_sq = getattr(self.pool, "prior_sq", None)
            if prior_sq is not None:
                self._reward.tracker.set_sq(prior_sq.copy())
        for z in self._uncounted:
            for s in range(0, len(z), 256):
                self._reward.collect(z[s:s + 256])
        self._uncounted = []
        return self._reward

    def _target(self, p0, left, step):
        """The wanted heading from ``p0``, the pool's gains and gains per metre, and whether any
        location would lower M_K (else the heading is towards the most novel location)."""
        pool = self.pool
        dist = np.hypot(*(pool.xy - p0).T)
        reach = (dist <= left) & (dist > self.near)
        if not reach.any():
            reach = dist > self.near
        gain = np.where(reach, coverage_gain(self.centre_d, self.pool_cd, self.weights), 0.0)
        rate = gain / np.maximum(dist, step)
        t = int(np.argmax(rate))
        scoring = rate[t] > _EPS
        if not scoring:
            t = int(np.argmax(np.where(reach, self.reward().d2, -1.0)))
        want = math.atan2(pool.xy[t, 0] - p0[0], pool.xy[t, 1] - p0[1])
        return want, gain, rate, scoring

    def _fan(self, p0, h, want, step):
        """Leg ends of the headings nearest ``want`` first, each within the turn allowed."""
        max_turn = planned_max_turn(self.strict, step)
        tried = []
        for a in self.alt:
            b = want + a
            if h is not None:
                turn = wrap(b - h)
                if abs(turn) > max_turn:
                    b = h + math.copysign(max_turn, turn)
            tried.append(wrap(b))
        tried = np.unique(np.round(np.asarray(tried), 9))
        tried = tried[np.argsort(np.abs(wrap(tried - want)), kind="stable")]
        return p0[None, :] + step * np.column_stack([np.sin(tried), np.cos(tried)]), tried

    def _score(self, p0, ends, step, gain, rate, scoring):
        """Score of each feasible leg (see the module notes) and its features."""
        n = len(ends)
        pts, _ = _leg_points(p0, ends, step, self.spacing)
        zc = self.problem.features_w(pts.reshape(-1, 2)).reshape(n, pts.shape[1], -1)
        good = np.isfinite(zc).all(axis=2)
        leg_z = [zc[i][good[i]] for i in range(n)]
        if not scoring:
            return np.zeros(n), leg_z
        # centre distances after each leg (samples without features count as far away)
        dc = np.sqrt(((np.where(good[..., None], zc, 0.0)[:, :, None, :]
                       - self.centres[None, None, :, :]) ** 2).sum(-1))
        dc = np.where(good[..., None], dc, np.inf).min(axis=1)
        cd = np.minimum(self.centre_d[None, :], dc)  # (n, K)
        score = (self.centre_d[None, :] - cd) @ self.weights
        # plus one step's worth of the best gain per metre from the leg's end, over a short
        # list: the highest gains and the highest gains per metre
        k = self.n_short
        short = np.unique(np.concatenate([np.argpartition(-gain, k - 1)[:k],
                                          np.argpartition(-rate, k - 1)[:k]]))
        short = short[gain[short] > 0.0]
        if short.size:
            pxy = self.pool.xy[short]
            g = np.maximum(cd[:, None, :] - self.pool_cd[short][None, :, :], 0.0) @ self.weights
            dd = np.hypot(pxy[None, :, 0] - ends[:, None, 0], pxy[None, :, 1] - ends[:, None, 1])
            score = score + step * (g / np.maximum(dd, step)).max(axis=1)
        return score, leg_z

    def _pick(self, order, ends, tried, ok, cand, step):
        """The best leg; near obstacles (a heading of the fan failed, or the raster's edge
        within a step) the best one whose end the vehicle can leave."""
        j = int(order[0])
        left_after = self.budget - self.cost - step
        near_edge = bool((np.minimum(ends[cand] - self.lo, self.hi - ends[cand])
                          < self.step_max).any())
        if left_after >= self.min_step - _EPS and (near_edge or not ok.all()):
            for i in order:
                ends2, _ = self._fan(ends[i], float(tried[i]), float(tried[i]),
                                     min(self.step_max, left_after))
                if self.any.motion_valid_many(ends[i], ends2, heading_in=float(tried[i]),
                                              along_m=self.cost + step).any():
                    return int(i)
        return j


def _leg_points(p0, ends, step, spacing):
    """(n, m, 2) points along legs of one length ``step`` from ``p0`` (start excluded)."""
    m = int(n_steps(step, spacing))
    frac = np.arange(1, m + 1) / m
    return p0[None, None, :] + frac[None, :, None] * (ends - p0)[:, None, :], m
