"""One InfoMCTS plan: select by UCT, expand one action, simulate, back up (the per-run state).

* **Select.** From the root, descend by UCT (``c_uct`` on normalised values) to a node that can
  still be expanded: fewer than ``max_children`` children, fewer than
  :data:`MAX_EXPAND_FAILURES` failed expansions, budget for one more step. Subtrees with nothing
  left to expand are closed.
* **Expand.** One action of the policy (aiming among ``n_aim`` pool locations against the tree's
  features, or a random extension), its candidates checked at once with the node's incoming
  heading together with the first round of the new node's rollouts (betting that the preferred
  candidate is valid); the first valid candidate is the new child. None valid: the expansion is
  skipped (the paper) and counted as an iteration.
* **Simulate and back up.** The new node's rollouts' mean discounted return is its simulation
  value; the Patten backup updates Q up to the root (:mod:`.tree`).
"""

from __future__ import annotations

import math

import numpy as np

from ..base import PlanResult, Status
from ..start import choose_start, step_length_m
from ..toolkit import AimPool
from . import kernels
from .extract import Extractor
from .rollouts import Policy, RolloutEngine, Rollouts
from .tree import SearchTree

#: Expansions of a node that may find no valid candidate before the node is closed.
MAX_EXPAND_FAILURES = 2


class MCTSRun:
    """The state of one plan: the tree, the aim pool, the policy, the rollouts, the best path."""

    def __init__(self, problem, params, rng):
        self.problem, self.p, self.rng = problem, params, rng
        self.cons = problem.constraints
        self.budget = float(problem.budget_m)
        step = step_length_m(problem)
        self.policy = Policy(self.cons, step, min(step, params["min_step_fraction"] * step),
                             self.budget, params)
        self.tree = SearchTree(eta=params["eta"], normalise=params["normalise"])
        self.best_full = (-math.inf, None, 0)  # (undiscounted reward, waypoints, tree node)
        self.rewards = []
        n_alt = len(self.policy.alt) + 1
        # an expansion's candidate headings and their ends, written by the kernels
        self._cand, self._ends = np.zeros(n_alt), np.zeros((n_alt, 2))

    def run(self, stop):
        problem, p = self.problem, self.p
        start = choose_start(problem, self.rng)
        pool = AimPool.draw(problem, p["aim_pool"], self.rng)
        if len(pool) == 0:
            pool = AimPool(start[None, :].copy(), np.zeros((1, problem.space.n_features_)))
        self.pool = pool
        tree = self.tree
        self.engine = engine = RolloutEngine(problem, self.policy, pool, self.rng, p, tree.eta,
                                             tree=tree)
        if engine.table is not None:  # the search's draws made in the kernels
            engine.bits = kernels.bits_of(self.rng)
        try:
            f0 = problem.features_w(start[None, :])
            f0 = f0[np.isfinite(f0).all(axis=1)]
            tree.add(-1, start, math.nan, 0.0, 0.0, f0)
            pool.collect(f0)
            self.simulate(0, engine.run(self._origin(0), pool.d2)[0])
            it = 0
            pol = self.policy
            c_uct, max_children = float(p["c_uct"]), int(p["max_children"])
            budget, tiny, min_step = float(pol.budget), float(pol.tiny), float(pol.min_step)
            while True:
                if stop.done(it):
                    status = stop.status()
                    break
                it += 1
                u = tree.select(c_uct, max_children, budget, tiny, min_step)
                if u < 0:
                    status = Status.TREE_EXHAUSTED
                    break
                self.expand_and_simulate(u)
            path, info = Extractor(self).extract()
        finally:
            engine.flush_rejections()
            kernels.store_bits(self.rng, engine.bits)
            engine.bits = None
        reward = info.pop("reward")
        return PlanResult(path=path, status=status, iterations=it, reward=reward,
                          rewards=self.rewards,
                          info={"nodes": len(tree), "max_depth": int(tree.depth.max()), **info},
                          run_state=self)

    def _origin(self, v):
        t = self.tree
        return (float(t._xy[v, 0]), float(t._xy[v, 1]), float(t._heading[v]),
                float(t._cost[v]))

    # ------------------------------------------------------------------ select / expand
    def select(self):
        """The node to expand (UCT descent), or -1 when nothing is left to expand."""
        pol = self.policy
        return self.tree.select(self.p["c_uct"], self.p["max_children"], pol.budget, pol.tiny,
                                pol.min_step)

    def expand_and_simulate(self, u):
        """Expand node ``u`` by one action, simulate from the new node and back up its value.
        Returns the new node, or -1 when no candidate was valid."""
        t, p, rng, pol, pool, engine = (self.tree, self.p, self.rng, self.policy, self.pool,
                                        self.engine)
        x, y, h, cost_u = self._origin(u)
        length = min(pol.step, pol.remaining(cost_u))
        mt = pol.max_turn(length)
        if engine.bits is not None:  # the draws, the candidates and the first leg's features
            n_c, feats0 = kernels.expansion_drawn(
                engine.bits, p["aim_probability"], len(pool), p["n_aim"], x, y, h, length, mt,
                pool.d2, engine.pool_xy, pol.alt, t._heading, t._first_kid, t._next_sib, u,
                pol.min_sib, engine.spacing, *engine.table, self._cand, self._ends)
            cand, p1s = self._cand[:n_c], self._ends[:n_c]
        else:
            aim = rng.random() < p["aim_probability"]
            idx = rng.integers(0, len(pool), p["n_aim"])
            uu = rng.random()
            if engine.table is not None:
                n_c, feats0 = kernels.expansion_front(
                    x, y, h, length, mt, aim, idx, uu, pool.d2, engine.pool_xy, pol.alt,
                    t._heading, t._first_kid, t._next_sib, u, pol.min_sib, engine.spacing,
                    *engine.table, self._cand, self._ends)
                cand, p1s = self._cand[:n_c], self._ends[:n_c]
            else:
                target = pool.xy[pool.most_novel(idx)] if aim else None
                hp = pol.preferred(x, y, h, length, aim, target, uu)
                sib = t._heading[t.kids(u)] if t._n_kids[u] else _NO_SIBLINGS
                cand, p1s = kernels.expansion_candidates(hp, h, mt, pol.alt, sib, pol.min_sib,
                                                         x, y, length)
                feats0 = engine.leg_features(x, y, p1s[:1]) if len(cand) else None
        codes = _NO_CODES
        if len(cand):
            xy_u = t._xy[u]
            d2_0 = pool.peek(feats0)
            cost0 = cost_u + float(math.hypot(p1s[0, 0] - x, p1s[0, 1] - y))
            start0 = (float(p1s[0, 0]), float(p1s[0, 1]), float(cand[0]), cost0)
            rolls, codes = engine.run(start0, d2_0, pre=(xy_u, p1s, h, cost_u))
            ok = codes == 0
            j = int(ok.argmax())
            if j or not ok[0]:
                engine.tally(codes if not ok[j] else codes[:j])
        if not len(codes) or not ok[j]:
            t._failures[u] += 1
            if t._failures[u] >= MAX_EXPAND_FAILURES:
                t._closed[u] = True
            return -1
        p1 = p1s[j]
        feats = feats0 if j == 0 else engine.leg_features(x, y, p1s[j:j + 1])
        reward = kernels.leg_reward(feats, t._store, t._parent, t._f_lo, t._f_hi, u)
        cost = cost_u + float(math.hypot(p1[0] - x, p1[1] - y))
        v = t.add(u, p1, float(cand[j]), cost, reward, feats)
        pool.tracker.set_sq(d2_0 if j == 0 else pool.peek(feats))
        if j != 0:
            rolls = engine.run(self._origin(v), pool.d2)[0]
        self.simulate(v, rolls)
        return v

    def simulate(self, v, rollouts: Rollouts) -> None:
        """The simulation value of the new node ``v`` from its rollouts (:meth:`score`), backed
        up; one compiled call where the features are the table's."""
        engine, t = self.engine, self.tree
        if engine.table is None or not kernels.AVAILABLE:
            t.backprop(v, self.score(v, rollouts))
            return
        tau = int(t._depth[v])
        eta_pow = t.discount(tau + 2 + rollouts.wps.shape[1])
        disc, undisc, i_best, t.max_return = kernels.score_node(
            t._xy[v, 0], t._xy[v, 1], rollouts.wps, rollouts.n_wp, engine.spacing,
            *engine.table, t._store, t._parent, t._f_lo, t._f_hi, v, eta_pow, tau, t._D[v],
            t.max_return, t._depth, t._first_kid, t._next_sib, t._N, t._Q, t._R, t._r, t._max_q)
        self._record(v, rollouts, i_best, float(undisc[i_best]))

    def score(self, v, rollouts: Rollouts):
        """Discounted mean return of the rollouts from node ``v``; records its best continuation
        and the best whole path seen."""
        t = self.tree
        disc, undisc = self.engine.node_rewards(v, rollouts)
        # the root's discounted return of each whole path, for normalise="root"
        t.max_return = max(t.max_return, float(t._D[v] + disc.max(initial=0.0)))
        i_best = int(np.argmax(undisc))
        self._record(v, rollouts, i_best, float(undisc[i_best]))
        return float(disc.mean()) if len(rollouts) else 0.0

    def _record(self, v, rollouts, i_best, best):
        """Keep node ``v``'s best continuation (rollout ``i_best``, undiscounted return
        ``best``) and the best whole path seen."""
        t = self.tree
        if best > t.best_cont[v][0]:
            t.best_cont[v] = (best, rollouts[i_best].copy())
        total = float(t._G[v]) + best
        if total > self.best_full[0]:
            self.best_full = (total, np.vstack([t.path(v), rollouts[i_best]]), v)
            self.rewards.append(total)


_NO_SIBLINGS = np.zeros(0)
_NO_CODES = np.zeros(0, dtype=np.int8)
