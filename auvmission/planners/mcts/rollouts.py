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
:meth:`~auvmission.motion.constraints.Constraints.legs_valid` call and accepts each chain up to its
first failure: the outcome equals stepping one leg at a time with the same random draws.

**Rewards.** A leg's reward is the farthest-first reward summed over its features sampled every
``reward_spacing_cells`` cells, each against the path before it and the leg's earlier samples.
"""

from __future__ import annotations

import math

import numpy as np

from ...motion.kernels import farthest_first
from ...motion.legs import TWO_PI, sample_legs
from ..toolkit import angle_diff, planned_max_turn, wrap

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
class RolloutEngine:
    """Rollouts of the policy from a node, checked together, and their rewards."""

    def __init__(self, problem, policy: Policy, pool, rng, params, eta):
        self.problem, self.policy, self.pool, self.rng = problem, policy, pool, rng
        self.cons = problem.constraints
        self.n_rollouts = params["n_rollouts"]
        self.retries = params["rollout_retries"]
        self.n_aim = params["n_aim_rollout"]
        self.spacing = params["reward_spacing_cells"] * float(problem.cell_size)
        self.eta = eta

    def features(self, p0s, p1s):
        """Whitened features sampled along legs every reward spacing (invalid ones dropped)."""
        pts, _ = sample_legs(p0s, p1s, self.spacing)
        z = self.problem.features_w(pts)
        return z[np.isfinite(z).all(axis=1)]

    def run(self, start, aim_d2, pre=None, n_roll=None, retries=None):
        """Rollouts from ``start`` = (x, y, heading, cost) with pool rewards ``aim_d2``. Returns
        (rollouts: one list of waypoints each, pre_ok, pre_reasons).

        ``pre`` = (p0, p1s, heading, cost) are extra legs checked in the first round (an
        expansion's candidates, ``cost`` flown before them); when the first of them fails the
        rollouts stop after that round.
        """
        pol, rng = self.policy, self.rng
        x0, y0, h0, c0 = start
        n_roll = self.n_rollouts if n_roll is None else int(n_roll)
        retries = self.retries if retries is None else int(retries)
        rem0 = pol.remaining(c0)
        k_max = int(math.ceil(max(rem0, 0.0) / pol.step)) + 2 * retries + 2
        aim = rng.random((n_roll, k_max)) < pol.aim_probability
        idx = rng.integers(0, len(self.pool), (n_roll, k_max, self.n_aim))
        uu = rng.random((n_roll, k_max))
        best = np.argmax(aim_d2[idx], axis=2)
        targets = self.pool.xy[np.take_along_axis(idx, best[..., None], axis=2)[..., 0]]
        draws = (aim.tolist(), uu.tolist(), targets.tolist())
        # per rollout: [x, y, heading, cost, step, retry mode, retries left, waypoints]
        state = [[x0, y0, h0, c0, 0, False, retries, []] for _ in range(n_roll)]
        active = list(range(n_roll)) if rem0 >= pol.min_step else []
        pre_ok = pre_reasons = None
        horizon = CHAIN_HORIZON
        while active or pre is not None:
            p0s, p1s, hs, costs, plans = self._round(active, state, draws, k_max, horizon, pre)
            if not p0s:
                break
            ok, reasons = self.cons.legs_valid(np.asarray(p0s), np.asarray(p1s),
                                               np.asarray(hs, dtype=float),
                                               return_reasons=True, count=False,
                                               along_m=np.asarray(costs, dtype=float))
            if pre is not None:
                n_pre = len(pre[1])
                pre_ok, pre_reasons = ok[:n_pre], reasons[:n_pre]
                ok, reasons = ok[n_pre:], reasons[n_pre:]
                pre = None
                if not pre_ok[0]:
                    return None, pre_ok, pre_reasons
            active = self._accept(active, state, plans, ok, reasons, k_max)
            horizon *= 2
        return [s[7] for s in state], pre_ok, pre_reasons

    def _round(self, active, state, draws, k_max, horizon, pre):
        """The legs of one round of checks (their starts, ends, incoming headings and the
        distances flown before them): ``pre``'s, then each active rollout's candidates for its
        current step and the chain of preferred steps after the first."""
        pol = self.policy
        aim, uu, targets = draws
        p0s, p1s, hs, costs = [], [], [], []
        off = 0
        if pre is not None:
            pre_p1s = np.atleast_2d(np.asarray(pre[1], dtype=float))
            off = len(pre_p1s)
            p0s.extend([tuple(pre[0])] * off)
            p1s.extend(map(tuple, pre_p1s))
            hs.extend([pre[2]] * off)
            costs.extend([pre[3]] * off)
        plans = {}
        step, min_step = pol.step, pol.min_step
        for i in active:
            x, y, h, cost, k, retry, _, _ = state[i]
            length = min(step, pol.remaining(cost))
            a_i, u_i, t_i = aim[i], uu[i], targets[i]
            hp = pol.preferred(x, y, h, length, a_i[k], t_i[k], u_i[k])
            cand = pol.candidates(hp, h, length)[1:].tolist() if retry else [hp]
            first = len(p0s) - off
            ends = []
            for c in cand:
                e = (x + length * math.sin(c), y + length * math.cos(c))
                ends.append(e)
                p0s.append((x, y))
                p1s.append(e)
                hs.append(h)
                costs.append(cost)
            chain = []
            if cand:
                cx, cy = ends[0]
                ch = cand[0]
                ccost = cost + math.hypot(cx - x, cy - y)
                kk = k + 1
                k_stop = min(k_max, k + horizon)
                while kk < k_stop:
                    rem = pol.remaining(ccost)
                    if rem < min_step:
                        break
                    ln = step if step < rem else rem
                    hn = pol.preferred(cx, cy, ch, ln, a_i[kk], t_i[kk], u_i[kk])
                    nx, ny = cx + ln * math.sin(hn), cy + ln * math.cos(hn)
                    p0s.append((cx, cy))
                    p1s.append((nx, ny))
                    hs.append(ch)
                    costs.append(ccost)
                    chain.append((nx, ny, hn))
                    ccost += math.hypot(nx - cx, ny - cy)
                    cx, cy, ch = nx, ny, hn
                    kk += 1
            plans[i] = (first, ends, cand, chain)
        return p0s, p1s, hs, costs, plans

    def _accept(self, active, state, plans, ok, reasons, k_max):
        """Advance each rollout by its checked legs up to the first failure; the rollouts that
        go on to the next round."""
        pol, count = self.policy, self.cons.count
        still = []
        for i in active:
            first, ends, cand, chain = plans[i]
            st = state[i]
            n_c = len(cand)
            okc = ok[first:first + n_c]
            if n_c == 0 or not okc.any():
                count(reasons[first:first + n_c])
                if not st[5] and st[6] > 0:  # an obstacle: try the alternatives next round
                    st[5] = True
                    st[6] -= 1
                    still.append(i)
                continue  # else the rollout ends here
            j = int(np.argmax(okc))
            count(reasons[first:first + j])
            _advance(st, ends[j], float(cand[j]))
            st[5] = False
            if j == 0 and chain:
                okch = ok[first + n_c:first + n_c + len(chain)]
                n_ok = len(chain) if okch.all() else int(np.argmin(okch))
                count(reasons[first + n_c:first + n_c + min(n_ok + 1, len(chain))])
                for nx, ny, hn in chain[:n_ok]:
                    _advance(st, (nx, ny), hn)
                if n_ok < len(chain):  # the chain hit an obstacle
                    if st[6] > 0:
                        st[5] = True
                        st[6] -= 1
                    else:
                        continue
            if pol.remaining(st[3]) >= pol.min_step and st[4] < k_max:
                still.append(i)
        return still

    def rewards(self, origin, prefix, rollouts, tau):
        """(discounted, undiscounted) reward of each rollout from ``origin`` after a path with
        features ``prefix``; the rollout's k-th leg (k = 0, 1, ...) is discounted by
        ``eta ** (tau + 1 + k)``."""
        legs0, legs1, owner, kidx = [], [], [], []
        for i, wps in enumerate(rollouts):
            prev = origin
            for k, q in enumerate(wps):
                legs0.append(prev)
                legs1.append(q)
                owner.append(i)
                kidx.append(k)
                prev = q
        n_roll = len(rollouts)
        if not legs0:
            return np.zeros(n_roll), np.zeros(n_roll)
        pts, counts = sample_legs(np.asarray(legs0, dtype=float), np.asarray(legs1, dtype=float),
                                  self.spacing)
        z = self.problem.features_w(pts)
        good = np.isfinite(z).all(axis=1)
        leg_of = np.repeat(np.arange(len(counts)), counts)
        owner = np.asarray(owner)
        kidx = np.asarray(kidx)
        zs = np.where(good[:, None], z, 0.0)
        # each rollout's samples are contiguous: one group each
        bounds = np.searchsorted(owner[leg_of], np.arange(n_roll + 1))
        per_sample = farthest_first(zs, good, prefix, bounds)
        per_sample[~np.isfinite(per_sample)] = 0.0
        leg_reward = np.bincount(leg_of, weights=per_sample, minlength=len(counts))
        w = self.eta ** (tau + 1 + kidx)
        disc = np.bincount(owner, weights=w * leg_reward, minlength=n_roll)
        undisc = np.bincount(owner, weights=leg_reward, minlength=n_roll)
        return disc, undisc


def _advance(st, p1, heading):
    x, y = st[0], st[1]
    st[3] += math.hypot(p1[0] - x, p1[1] - y)
    st[0], st[1], st[2] = float(p1[0]), float(p1[1]), heading
    st[4] += 1
    st[7].append((float(p1[0]), float(p1[1])))
