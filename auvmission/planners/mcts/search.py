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
from .extract import Extractor
from .rollouts import Policy, RolloutEngine, sequential_rewards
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

    def run(self, stop):
        problem, p = self.problem, self.p
        start = choose_start(problem, self.rng)
        pool = AimPool.draw(problem, p["aim_pool"], self.rng)
        if len(pool) == 0:
            pool = AimPool(start[None, :].copy(), np.zeros((1, problem.space.n_features_)))
        self.pool = pool
        self.engine = RolloutEngine(problem, self.policy, pool, self.rng, p, self.tree.eta)
        tree = self.tree
        f0 = problem.features_w(start[None, :])
        f0 = f0[np.isfinite(f0).all(axis=1)]
        tree.add(-1, start, math.nan, 0.0, 0.0, f0)
        pool.collect(f0)
        tree.backprop(0, self.score(0, self.engine.run(self._origin(0), pool.d2)[0]))
        it = 0
        while True:
            if stop.done(it):
                status = stop.status()
                break
            it += 1
            u = self.select()
            if u < 0:
                status = Status.TREE_EXHAUSTED
                break
            self.expand_and_simulate(u)
        path, info = Extractor(self).extract()
        reward = info.pop("reward")
        return PlanResult(path=path, status=status, iterations=it, reward=reward,
                          rewards=self.rewards,
                          info={"nodes": len(tree), "max_depth": max(tree.depth), **info},
                          run_state=self)

    def _origin(self, v):
        t = self.tree
        return (float(t.xy[v][0]), float(t.xy[v][1]), t.heading[v], t.cost[v])

    # ------------------------------------------------------------------ select / expand
    def _expandable(self, u):
        t = self.tree
        return (not t.closed[u] and len(t.children[u]) < self.p["max_children"]
                and self.policy.remaining(t.cost[u]) >= self.policy.min_step)

    def select(self):
        """The node to expand (UCT descent), or -1 when nothing is left to expand."""
        t = self.tree
        c_uct = self.p["c_uct"]
        u = 0
        while True:
            if t.dead[0]:
                return -1
            if self._expandable(u):
                return u
            c = t.uct_child(u, c_uct)
            if c < 0:
                t.dead[u] = True
                u = 0
                continue
            u = c

    def expand_and_simulate(self, u):
        """Expand node ``u`` by one action, simulate from the new node and back up its value.
        Returns the new node, or -1 when no candidate was valid."""
        t, p, rng, pol, pool = self.tree, self.p, self.rng, self.policy, self.pool
        x, y = t.xy[u]
        h = t.heading[u]
        length = min(pol.step, pol.remaining(t.cost[u]))
        aim = rng.random() < p["aim_probability"]
        idx = rng.integers(0, len(pool), p["n_aim"])
        uu = rng.random()
        target = pool.xy[pool.most_novel(idx)] if aim else None
        hp = pol.preferred(x, y, h, length, aim, target, uu)
        cand = pol.candidates(hp, h, length, [t.heading[c] for c in t.children[u]])
        ok = np.zeros(0, dtype=bool)
        if len(cand):
            p1s = np.column_stack([x + length * np.sin(cand), y + length * np.cos(cand)])
            feats0 = self.engine.features(t.xy[u][None, :], p1s[:1])
            d2_0 = pool.peek(feats0)
            cost0 = t.cost[u] + float(math.hypot(p1s[0, 0] - x, p1s[0, 1] - y))
            start0 = (float(p1s[0, 0]), float(p1s[0, 1]), float(cand[0]), cost0)
            rolls, ok, reasons = self.engine.run(start0, d2_0, pre=(t.xy[u], p1s, h, t.cost[u]))
            self.cons.count(reasons[:int(np.argmax(ok))] if ok.any() else reasons)
        if not ok.any():
            t.failures[u] += 1
            if t.failures[u] >= MAX_EXPAND_FAILURES:
                t.closed[u] = True
            return -1
        j = int(np.argmax(ok))
        p1 = p1s[j]
        feats = feats0 if j == 0 else self.engine.features(t.xy[u][None, :], p1[None, :])
        rr = sequential_rewards(feats, t.path_features(u))
        reward = float(rr[np.isfinite(rr)].sum())
        cost = t.cost[u] + float(math.hypot(p1[0] - x, p1[1] - y))
        v = t.add(u, p1, float(cand[j]), cost, reward, feats)
        pool.tracker.set_sq(d2_0 if j == 0 else pool.peek(feats))
        if j != 0:
            rolls = self.engine.run(self._origin(v), pool.d2)[0]
        t.backprop(v, self.score(v, rolls))
        return v

    def score(self, v, rollouts):
        """Discounted mean return of the rollouts from node ``v``; records its best continuation
        and the best whole path seen."""
        t = self.tree
        eta = t.eta
        disc, undisc = self.engine.rewards(t.xy[v], t.path_features(v), rollouts, t.depth[v])
        # the root's discounted return of each whole path, for normalise="root"
        prefix_disc = sum(eta ** t.depth[j] * t.R[j] for j in t.ancestors(v))
        t.max_return = max(t.max_return, float(prefix_disc + disc.max(initial=0.0)))
        i_best = int(np.argmax(undisc))
        if undisc[i_best] > t.best_cont[v][0]:
            t.best_cont[v] = (float(undisc[i_best]), np.asarray(rollouts[i_best], dtype=float)
                              .reshape(-1, 2))
        total = t.G[v] + float(undisc[i_best])
        if total > self.best_full[0]:
            cont = np.asarray(rollouts[i_best], dtype=float).reshape(-1, 2)
            self.best_full = (total, np.vstack([t.path(v), cont]), v)
            self.rewards.append(total)
        return float(disc.mean()) if len(rollouts) else 0.0
