"""InfoMCTS's action policy, its rollouts and the rewards of their legs.

**Policy.** With probability ``aim_probability`` an action aims at an informative location (the
most novel of some sampled pool locations, approached with the largest allowed turn when it
needs a sharper one); else it extends in a random direction within the turn the vehicle can make.
After an obstacle the alternatives follow the preferred heading at +-15, 30, 45, 60, 90, 120,
150 and 180 degrees (those within the turn limit, and at least ``min_sibling_angle_deg`` from
the node's other children when expanding).

**Rollouts.** ``n_rollouts`` rollouts from a node follow the policy until the budget is spent or
a step hits an obstacle (``rollout_retries`` obstacles may be met, trying the alternatives). They
are checked together and speculatively: each round builds, for every rollout, the candidates of
its current step and the chain of preferred steps after the first candidate (up to
:data:`CHAIN_HORIZON` steps, doubling each round), checks every leg of every rollout in one
:meth:`~auvmission.motion.constraints.Constraints.leg_codes` call and accepts each chain up to its
first failure: the outcome equals stepping one leg at a time with the same random draws.

**Rewards.** A leg's reward is the farthest-first reward summed over its features sampled every
``reward_spacing_cells`` cells, each against the path before it and the leg's earlier samples.

The rounds' legs, their acceptance, the samples' features and the rewards are compiled
(:mod:`.kernels`); :class:`Policy` is the reference of the kernels' policy arithmetic. The
features are looked up in the problem's table of every cell's whitened features where
``features_w`` is that lookup (:func:`feature_table`; else they are asked of the problem), and
the random draws are made in the kernels from the plan's generator's state where it is numpy's
PCG64 (:func:`.kernels.bits_of`: the same numbers, in the same order, as numpy's).
"""

from __future__ import annotations

import math

import numpy as np

from ...motion.kernels import farthest_first
from ...motion.legs import TWO_PI
from ..problem import SurveyProblem
from ..toolkit import TURN_MARGIN, angle_diff, planned_max_turn, wrap
from . import kernels

#: Heading offsets (degrees) tried after the preferred heading, in this order.
ALT_OFFSETS_DEG = (15, -15, 30, -30, 45, -45, 60, -60, 90, -90, 120, -120, 150, -150, 180)
#: Preferred steps speculated per rollout in the first round of checks (doubling each round).
CHAIN_HORIZON = 8


# ---------------------------------------------------------------------- reward arithmetic
def sequential_rewards(new_w, prefix_w):
    """Farthest-first reward of each new feature, in order: the min distance to the prefix and to
    the new features before it (inf when both are empty)."""
    new_w = np.asarray(new_w, dtype=float)
    m = len(new_w)
    if m == 0:
        return np.zeros(0)
    return farthest_first(new_w, np.ones(m, dtype=bool), prefix_w, np.array([0, m]))


# ---------------------------------------------------------------------- the policy
class Policy:
    """Preferred headings and their alternatives for one plan (step, turn limits, siblings)."""

    def __init__(self, cons, step, min_step, budget, params):
        self.cons = cons
        self.step, self.min_step = step, min_step
        self.budget = float(budget)
        self.tiny = 1e-9 * self.budget
        self.aim_probability = params["aim_probability"]
        self.min_sib = math.radians(params["min_sibling_angle_deg"])
        self.alt = np.radians(np.asarray(ALT_OFFSETS_DEG, dtype=float))
        self._turn_cache = {}

    def remaining(self, cost):
        return self.budget - cost - self.tiny

    def max_turn(self, length):
        """The sharpest turn planned on a leg of ``length`` (cached)."""
        v = self._turn_cache.get(length)
        if v is None:
            v = planned_max_turn(self.cons, length)
            if len(self._turn_cache) < 4096:
                self._turn_cache[length] = v
        return v

    def kernel_args(self) -> tuple:
        """The policy's numbers for :func:`.kernels.rollout_round`: (step, min step, budget,
        budget slack, turn limit of a whole step, turn radius, turn tolerance, 1 - turn margin,
        1.0 when the constraints' turn limit of a shorter step is
        :func:`.kernels.turn_formula` of those numbers, else 0.0). That is checked here on
        8 192 lengths up to the step (the same values, bit for bit); where it fails the kernel
        asks :meth:`max_turns` for each shorter step instead."""
        step = float(self.step)
        head = (step, float(self.min_step), float(self.budget), float(self.tiny),
                float(self.max_turn(step)))
        try:
            r = float(self.cons.min_turn_radius_m)
            tol = float(self.cons.max_turn_tolerance_rad)
            keep = 1.0 - float(TURN_MARGIN)
            lengths = np.concatenate([np.linspace(step * 1e-6, step, 4096),
                                      np.random.default_rng(0).uniform(0.0, step, 4096)])
            formula = kernels.turn_formula(lengths, r, tol, keep)
            same = (np.array_equal(formula, self.max_turns(lengths))
                    and all(planned_max_turn(self.cons, float(v)) == f
                            for v, f in zip(lengths[::128], formula[::128])))
        except (AttributeError, TypeError, ValueError, ZeroDivisionError):
            r = tol = keep = 0.0
            same = False
        return head + (r, tol, keep, 1.0 if same else 0.0)

    def max_turns(self, lengths) -> np.ndarray:
        """:meth:`max_turn` of many lengths at once (the same values)."""
        return np.asarray(planned_max_turn(self.cons, np.asarray(lengths, dtype=float)),
                          dtype=float)

    def preferred(self, x, y, h, length, aim, target, u):
        """The preferred heading from (x, y) with incoming heading h (NaN: none): towards
        ``target`` when ``aim`` (turn clamped), else a random turn ``u`` in [0, 1) of the
        allowed range (any direction without a heading)."""
        has_h = not math.isnan(h)
        mt = self.max_turn(length)
        if aim:
            hp = math.atan2(target[0] - x, target[1] - y)
            if has_h:
                dh = (hp - h + math.pi) % TWO_PI - math.pi
                if dh > mt:
                    hp = h + mt
                elif dh < -mt:
                    hp = h - mt
        elif has_h:
            hp = h + (2.0 * u - 1.0) * mt
        else:
            hp = u * TWO_PI
        return (hp + math.pi) % TWO_PI - math.pi

    def candidates(self, hp, h, length, siblings=()):
        """Preferred heading then the alternatives, within the turn limit and sibling rule."""
        cand = wrap(hp + np.concatenate([[0.0], self.alt]))
        keep = np.ones(len(cand), dtype=bool)
        if not math.isnan(h):
            keep &= angle_diff(cand, h) <= self.max_turn(length)
        if len(siblings):
            keep &= (angle_diff(cand[:, None], np.asarray(siblings)[None, :])
                     >= self.min_sib - 1e-12).all(axis=1)
        return cand[keep]


# ---------------------------------------------------------------------- rollouts
class Rollouts:
    """Waypoints of rollouts: ``wps[i, :n_wp[i]]`` for rollout ``i`` (its start not included);
    ``rollouts[i]`` is that (k, 2) array."""

    def __init__(self, wps, n_wp):
        self.wps = wps
        self.n_wp = n_wp

    @classmethod
    def of(cls, paths) -> "Rollouts":
        """Rollouts from waypoint sequences (each (k, 2) or a list of (x, y))."""
        paths = [np.asarray(w, dtype=float).reshape(-1, 2) for w in paths]
        n_wp = np.array([len(w) for w in paths], dtype=np.int64)
        wps = np.zeros((len(paths), max(int(n_wp.max(initial=0)), 1), 2))
        for i, w in enumerate(paths):
            wps[i, :len(w)] = w
        return cls(wps, n_wp)

    def __len__(self):
        return len(self.n_wp)

    def __getitem__(self, i) -> np.ndarray:
        return self.wps[i, :self.n_wp[i]]


def feature_table(problem):
    """(table, geo) for :func:`.kernels.cell_features`: the problem's whitened features of every
    cell (its last row NaN: off the raster) and the raster's transform and shape, when its
    ``features_w`` is that lookup; None otherwise (the features are then asked of the problem)."""
    try:
        if getattr(type(problem), "features_w", None) is not SurveyProblem.features_w:
            return None
        table = problem.cell_feature_table()
        if table is None:
            return None
        t = problem.features.transform
        rows, cols = problem.features.shape
        geo = (float(t.c), float(t.a), float(t.f), float(t.e), float(rows), float(cols))
    except (AttributeError, TypeError, ValueError):
        return None
    return np.ascontiguousarray(table, dtype=np.float64), geo


class RolloutEngine:
    """Rollouts of the policy from a node, checked together, and their rewards.

    The rejections met are tallied by reason code in :attr:`rejected` and handed to the
    constraints by :meth:`flush_rejections`."""

    def __init__(self, problem, policy: Policy, pool, rng, params, eta, tree=None):
        self.problem, self.policy, self.pool, self.rng = problem, policy, pool, rng
        self.cons = problem.constraints
        self.n_rollouts = params["n_rollouts"]
        self.retries = params["rollout_retries"]
        self.n_aim = params["n_aim_rollout"]
        self.spacing = params["reward_spacing_cells"] * float(problem.cell_size)
        self.eta = eta
        self.tree = tree
        self.table = feature_table(problem)
        self.dim = int(problem.space.n_features_)
        self.pool_xy = np.ascontiguousarray(pool.xy, dtype=np.float64)
        self.rejected = np.zeros(kernels.N_CODES, dtype=np.int64)
        self.eta_pow = eta ** np.arange(64)
        self._legs = None
        self._alloc_legs(256)
        self._ws = {}
        self.pol_t = policy.kernel_args()
        #: The state of the draws made in the kernels (see :func:`.kernels.bits_of`), None
        #: when they are numpy's own (the caller sets it and writes it back).
        self.bits = None

    # ------------------------------------------------------------------ bookkeeping
    def _workspace(self, n_roll, k_max):
        """(targets, st, ist, waypoints, plan, short, active, still, aim, uu) for ``n_roll``
        rollouts of up to ``k_max`` steps, kept between runs (the waypoints of a run's
        :class:`Rollouts` are valid until the next run)."""
        ws = self._ws.get(n_roll)
        if ws is None or ws[0].shape[1] < k_max:
            k = max(k_max, 2 * ws[0].shape[1] if ws is not None else 32)
            ws = self._ws[n_roll] = (
                np.zeros((n_roll, k, 2)), np.zeros((n_roll, 4)),
                np.zeros((n_roll, 3), dtype=np.int64), np.zeros((n_roll, k, 2)),
                np.zeros((n_roll, 3), dtype=np.int64), np.full((n_roll, 3), np.nan),
                np.arange(n_roll, dtype=np.int64), np.empty(n_roll, dtype=np.int64),
                np.zeros((n_roll, k), dtype=bool), np.zeros((n_roll, k)),
                np.arange(n_roll, dtype=np.int64))
        *out, order = ws
        if not self.pol_t[8]:
            out[5].fill(np.nan)
        out[6][:] = order
        return out

    def _alloc_legs(self, n):
        self._legs = (np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n), np.zeros(n),
                      np.zeros(n))

    def _grow_legs(self, n, keep):
        """Room for ``n`` legs, the first ``keep`` kept."""
        old = self._legs
        self._alloc_legs(max(n, 2 * len(old[2])))
        for a, b in zip(self._legs, old):
            a[:keep] = b[:keep]

    def tally(self, codes) -> None:
        """Count the rejections among reason ``codes`` (0 = valid)."""
        for c in np.asarray(codes).tolist():
            if c:
                self.rejected[c] += 1

    def flush_rejections(self) -> None:
        """Hand the tallied rejections to the constraints' counts (and start a new tally)."""
        bad = np.flatnonzero(self.rejected)
        if bad.size:
            self.cons.count(np.repeat(bad, self.rejected[bad]).astype(np.int64))
        self.rejected[:] = 0

    def _discount(self, n):
        if self.tree is not None:
            return self.tree.discount(n)
        if len(self.eta_pow) < n:
            self.eta_pow = self.eta ** np.arange(max(int(n), 2 * len(self.eta_pow)))
        return self.eta_pow

    # ------------------------------------------------------------------ features
    def _z(self, pts) -> np.ndarray:
        """Whitened features at points (NaN rows where there are none)."""
        if self.table is not None:
            return kernels.cell_features(pts, self.table[0], self.table[1])
        return np.ascontiguousarray(self.problem.features_w(pts), dtype=np.float64)

    def _samples(self, origins, rollouts):
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 2)
        return kernels.polyline_samples(np.ascontiguousarray(o[:, 0]),
                                        np.ascontiguousarray(o[:, 1]),
                                        np.ascontiguousarray(rollouts.wps, dtype=np.float64),
                                        np.ascontiguousarray(rollouts.n_wp, dtype=np.int64),
                                        self.spacing)

    def leg_features(self, x, y, p1):
        """Whitened features sampled along the leg (x, y) -> ``p1`` every reward spacing
        (invalid ones dropped)."""
        if self.table is not None:
            return kernels.line_features(x, y, p1, self.spacing, *self.table)
        return self.features(np.array([[x, y]]), p1)

    def features(self, p0s, p1s):
        """Whitened features sampled along legs every reward spacing (invalid ones dropped)."""
        p0s = np.asarray(p0s, dtype=float).reshape(-1, 2)
        p1s = np.asarray(p1s, dtype=float).reshape(-1, 2)
        pts = self._samples(p0s, Rollouts(np.ascontiguousarray(p1s[:, None, :]),
                                             np.ones(len(p1s), dtype=np.int64)))[0]
        z = self._z(pts)
        return z[np.isfinite(z).all(axis=1)]

    def path_features(self, path):
        """Whitened features sampled along a polyline every reward spacing, its first point
        included (invalid ones dropped)."""
        path = np.asarray(path, dtype=float).reshape(-1, 2)
        if self.table is not None:
            return kernels.line_features(path[0, 0], path[0, 1], path[1:], self.spacing,
                                         *self.table, with_origin=True)
        pts = self._samples(path[:1], Rollouts(np.ascontiguousarray(path[None, 1:]),
                                               np.array([len(path) - 1], dtype=np.int64)))[0]
        z = self._z(np.concatenate([path[:1], pts]))
        return z[np.isfinite(z).all(axis=1)]

    # ------------------------------------------------------------------ rollouts
    def run(self, start, aim_d2, pre=None, n_roll=None, retries=None):
        """Rollouts from ``start`` = (x, y, heading, cost) with pool rewards ``aim_d2``. Returns
        (:class:`Rollouts`, pre_codes): the reason codes of the ``pre`` legs (0 = valid; None
        without ``pre``).

        ``pre`` = (p0, p1s, heading, cost) are extra legs checked in the first round (an
        expansion's candidates, ``cost`` flown before them); when the first of them fails the
        rollouts stop after that round (and None is returned for them).
        """
        pol, rng = self.policy, self.rng
        x0, y0, h0, c0 = start
        n_roll = self.n_rollouts if n_roll is None else int(n_roll)
        retries = self.retries if retries is None else int(retries)
        rem0 = pol.remaining(c0)
        k_max = int(math.ceil(max(rem0, 0.0) / pol.step)) + 2 * retries + 2
        aim_d2 = np.ascontiguousarray(aim_d2, dtype=np.float64)
        tgt, st, ist, wps, plan, short, active, still, aim, uu = self._workspace(n_roll, k_max)
        n_pre = 0 if pre is None else len(pre[1])
        need = n_pre + n_roll * (kernels.MAX_CANDIDATES + min(CHAIN_HORIZON, k_max))
        if need > len(self._legs[2]):
            self._alloc_legs(max(need, 2 * len(self._legs[2])))
        p0, p1, hin, along, lh = self._legs
        if pre is None:
            pre = (_NO_POINT, _NO_ENDS, math.nan, 0.0)
        if self.bits is not None:  # the draws made in the kernel, numpy's stream
            kernels.rollout_drawn(self.bits, float(pol.aim_probability), len(self.pool),
                                  self.n_aim, n_roll, k_max, aim, uu, aim_d2, self.pool_xy,
                                  float(x0), float(y0), float(h0), float(c0), retries, tgt, st,
                                  ist, pre[1], float(pre[2]), float(pre[3]), float(pre[0][0]),
                                  float(pre[0][1]), p0, p1, hin, along)
        else:
            aim = rng.random((n_roll, k_max)) < pol.aim_probability
            idx = rng.integers(0, len(self.pool), (n_roll, k_max, self.n_aim))
            uu = rng.random((n_roll, k_max))
            kernels.rollout_begin(idx, aim_d2, self.pool_xy, float(x0), float(y0), float(h0),
                                  float(c0), retries, tgt, st, ist, pre[1], float(pre[2]),
                                  float(pre[3]), float(pre[0][0]), float(pre[0][1]), p0, p1,
                                  hin, along)
        n_act = n_roll if rem0 >= pol.min_step else 0
        pol_t, alt = self.pol_t, pol.alt
        pre_codes = None
        horizon = CHAIN_HORIZON
        while n_act or n_pre:
            need = n_pre + n_act * (kernels.MAX_CANDIDATES + min(horizon, k_max))
            if need > len(self._legs[2]):
                self._grow_legs(need, n_pre)
                p0, p1, hin, along, lh = self._legs
            while True:
                n_new, n_need = kernels.rollout_round(
                    active, n_act, st, ist, aim, uu, tgt, k_max, horizon, pol_t, alt, short,
                    n_pre, p0, p1, hin, along, lh, plan)
                if not n_need:
                    break
                rows = np.flatnonzero(~np.isnan(short[:, 2]))  # a shorter last step
                short[rows, 0] = short[rows, 2]
                short[rows, 1] = pol.max_turns(short[rows, 2])
            n = n_pre + n_new
            if n == 0:
                break
            codes = self.cons.leg_codes(p0[:n], p1[:n], hin[:n], along_m=along[:n],
                                        reserve=True)
            codes = np.ascontiguousarray(codes, dtype=np.int8)
            if n_pre:
                pre_codes = codes[:n_pre].copy()
                n_pre = 0
                if pre_codes[0] != 0:
                    return None, pre_codes
            n_act = kernels.rollout_accept(active, n_act, st, ist, wps, plan, codes, p1, lh,
                                           k_max, pol_t, self.rejected, still)
            active, still = still, active
            horizon *= 2
        return Rollouts(wps, ist[:, 0].copy()), pre_codes

    # ------------------------------------------------------------------ rewards
    def rewards(self, origin, prefix, rollouts, tau):
        """(discounted, undiscounted) reward of each rollout from ``origin`` after a path with
        features ``prefix`` ((p, d) features, or a tree node: the features on its path); the
        rollout's k-th leg (k = 0, 1, ...) is discounted by ``eta ** (tau + 1 + k)``."""
        if not isinstance(rollouts, Rollouts):
            rollouts = Rollouts.of(rollouts)
        n_roll = len(rollouts)
        if n_roll == 0 or not rollouts.n_wp.any():
            return np.zeros(n_roll), np.zeros(n_roll)
        o = np.asarray(origin, dtype=np.float64).reshape(1, 2)
        n_wp = rollouts.n_wp
        eta_pow = self._discount(int(tau) + 2 + int(n_wp.max()))
        store, parent, f_lo, f_hi, node = self._prefix(prefix)
        if self.table is not None:
            return kernels.rollout_rewards(o[0, 0], o[0, 1], rollouts.wps, n_wp, self.spacing,
                                           *self.table, store, parent, f_lo, f_hi, node,
                                           eta_pow, int(tau))
        # each rollout's samples are contiguous: one group each
        pts, counts, bounds = self._samples(np.repeat(o, n_roll, axis=0), rollouts)
        z = self._z(pts)
        good = np.isfinite(z).all(axis=1)
        per_sample = kernels.path_farthest(z, good, bounds, store, parent, f_lo, f_hi, node)
        return kernels.rollout_returns(per_sample, counts, n_wp, eta_pow, int(tau))

    def node_rewards(self, v, rollouts):
        """:meth:`rewards` of rollouts from tree node ``v`` after its path."""
        t = self.tree
        tau = int(t._depth[v])
        if self.table is None:
            return self.rewards(t._xy[v], int(v), rollouts, tau)
        eta_pow = t.eta_pow
        if len(eta_pow) < tau + 2 + rollouts.wps.shape[1]:
            eta_pow = t.discount(tau + 2 + rollouts.wps.shape[1])
        return kernels.rollout_rewards(t._xy[v, 0], t._xy[v, 1], rollouts.wps, rollouts.n_wp,
                                       self.spacing, *self.table, t._store, t._parent, t._f_lo,
                                       t._f_hi, v, eta_pow, tau)

    def _prefix(self, prefix):
        """(store, parent, f_lo, f_hi, node) of a prefix: a tree node, or features (p, d)."""
        if isinstance(prefix, (int, np.integer)):
            t = self.tree
            return t._store, t._parent, t._f_lo, t._f_hi, int(prefix)
        prefix = np.ascontiguousarray(np.asarray(prefix, dtype=np.float64)
                                      .reshape(-1, self.dim))
        return (prefix, np.array([-1], dtype=np.int64), np.array([0], dtype=np.int64),
                np.array([len(prefix)], dtype=np.int64), 0)


_NO_POINT = np.zeros(2)
_NO_ENDS = np.zeros((0, 2))
