"""InfoRRT: the paper's RRT-based informative path planner, with the vehicle's constraints.

One iteration (paper, "RRT-based Informative Path Planner"):

1. **Aim.** With probability ``aim_probability`` (0.8) the target is the highest-reward of
   ``n_aim`` (100) sampled locations, the reward being the farthest-first reward R_m of the
   location's feature against ALL features collected by the tree; otherwise a random location.
   Locations are drawn from a seeded pool of ``aim_pool`` (10 000) state-valid locations with
   features, drawn once per plan. The pool's rewards are kept current incrementally: each new leg
   lowers them with one (pool x leg samples) distance block, so an aim costs a lookup instead of a
   (100 x every tree feature) distance computation.
2. **Select.** Among the ``k_nearest`` (50) tree nodes spatially nearest the target that still have
   budget for a step (``cost + min_step <= budget``), take the one whose path gains most from the
   target: max over nodes of R_m(z_target; Z_path(node)). The node array is searched by numpy
   brute force (cheaper than rebuilding a k-d tree at the tree sizes reached: 10 000 nodes take
   ~0.1 ms). Path features are not copied per node: every node stores the whitened features of
   its own leg (padded to a fixed width by repeating a sample, which leaves a minimum unchanged)
   and the row of its ancestors' ids, so the path features of the 50 candidates are one gather
   over the unique ancestors.
3. **Steer.** Step from the node towards the target by the expansion distance, or by the
   remaining budget when that is shorter (a final step of at least ``min_step_fraction`` x the
   expansion). When the direction needs a sharper turn than the vehicle can make on the step, the
   heading is clamped to the largest allowed turn (instead of discarding the iteration).
4. **Check and grow.** The leg must pass ``problem.constraints.motion_valid`` with the node's
   incoming heading; the new node stores its cost, heading, leg features and its path reward.

   (``select="gain"``, the paper's rule and the default; ``"value"`` adds the node's path
   reward, which grows one long chain; ``"rate"`` divides that by the legs of the path.)

Path reward (the planner's objective): the sum over the path's legs of each leg's incremental
reward, where a leg's increment is the farthest-first reward of the most novel feature sampled on
it against the features of the path before it (``max_i R_m(z_i; Z_path(parent))``; the paper's
Grow step scores the new node's feature the same way). Return rule: the ``n_rerank`` (8) nodes
with the highest path reward and the ``n_rerank`` nodes with the lowest M_K (each node tracks its
path's minimum distance to every k-means centre, K numbers inherited from the parent) are the
candidates; each is completed (below) and the one with the lowest M_K (lower is better) is
returned. With ``complete=False`` the candidates are ranked by the M_K of their tree paths
(``problem.evaluate``). The path never exceeds the budget (``cost + step <= budget``).

Completion (``complete=True``, beyond the paper): the paper's selection favours nodes with short
paths (their few features leave every target a high reward), so on a site small compared with the
budget the tree's paths stop well short of it (on a 600 m synthetic site with a 2000 m budget and
a few hundred iterations, two to six of the 25 legs). Each candidate is extended while budget
remains by :func:`~.completion.complete_path` (greedy on M_K; see :mod:`.completion`). Ranking the
*completed* candidates matters because the completion then decides most of the path. Chasing the
worst-explained centre alone, as an earlier version did, wasted legs on centres no cell of the
site lies near (k-means centres of a spread-out cluster): their distance cannot be lowered.

Anytime: ``stop.done(iterations)`` is checked every iteration. All randomness comes from the given
generator: the same seed gives the same plan.
"""

from __future__ import annotations

import math

import numpy as np

from ..featurespace.reward import farthest_first
from .base import Checks, Param, Planner, PlanResult, Status, register
from .completion import complete_path, completion_constraints
from .start import choose_start, step_length_m
from .toolkit import (
    AimPool,
    centre_distances,
    clamp_turn,
    objective_terms,
    pairwise_distances,
    planned_max_turn,
)

_EPS = 1e-9


class _Tree:
    """Node storage in growable numpy arrays."""

    def __init__(self, cap, depth_max, leg_max, dim, k):
        self.n = 0
        self.depth_max = depth_max
        self.xy = np.zeros((cap, 2))
        self.cost = np.zeros(cap)
        self.heading = np.full(cap, np.nan)
        self.parent = np.full(cap, -1, dtype=np.int64)
        self.depth = np.zeros(cap, dtype=np.int64)
        self.reward = np.zeros(cap)
        self.mk = np.zeros((cap, k))  # the path's min distance to each k-means centre
        self.anc = np.zeros((cap, depth_max), dtype=np.int64)  # padding: the root (0)
        self.leg = np.zeros((cap, leg_max, dim))
        self.leg_sq = np.zeros((cap, leg_max))  # |z|^2 of each leg sample
        self.mark = np.zeros(cap, dtype=bool)  # scratch for the distinct ancestors of a query
        self.slot = np.zeros(cap, dtype=np.int64)
        # nodes that can still take a step, compacted for the nearest-node search
        self.open_xy = np.zeros((cap, 2))
        self.open_id = np.zeros(cap, dtype=np.int64)
        self.n_open = 0

    def _grow(self):
        cap = 2 * len(self.cost)
        for name in ("xy", "cost", "heading", "parent", "depth", "reward", "anc", "leg",
                     "open_xy", "open_id", "mark", "slot", "leg_sq", "mk"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def add(self, xy, cost, heading, parent, reward, leg, is_open, mk):
        if self.n == len(self.cost):
            self._grow()
        i = self.n
        self.xy[i] = xy
        self.cost[i] = cost
        self.heading[i] = heading
        self.parent[i] = parent
        self.reward[i] = reward
        if parent < 0:
            self.depth[i] = 0
            self.anc[i] = 0
        else:
            self.depth[i] = self.depth[parent] + 1
            self.anc[i] = self.anc[parent]
            self.anc[i, self.depth[i]] = i
        self.mk[i] = mk
        self.leg[i] = leg
        self.leg_sq[i] = np.einsum("ij,ij->i", leg, leg)
        if is_open:
            self.open_xy[self.n_open] = xy
            self.open_id[self.n_open] = i
            self.n_open += 1
        self.n += 1
        return i

    def path_features(self, i):
        return self.leg[self.anc[i, : self.depth[i] + 1]].reshape(-1, self.leg.shape[-1])

    def path(self, i):
        return self.xy[self.anc[i, : self.depth[i] + 1]].copy()

    def best_gain(self, ids, tz):
        """For each node in ``ids``: the squared distance, less the constant |tz|^2, from
        ``tz`` to its path's nearest feature (the paper's gain, up to a monotone map). The
        candidates' paths share ancestors: each distinct leg is scored once."""
        anc = self.anc[ids, : int(self.depth[ids].max()) + 1]
        mark = self.mark[: self.n]
        mark[anc] = True
        u = np.flatnonzero(mark)
        mark[u] = False
        self.slot[u] = np.arange(len(u))
        leg_d2 = (self.leg_sq[u] - 2.0 * (self.leg[u] @ tz)).min(axis=1)
        return leg_d2[self.slot[anc]].min(axis=1)


def _pad(z, width):
    """(m, d) -> (width, d) by repeating the last row (a min/max over rows is unchanged)."""
    m = len(z)
    if m >= width:
        return z[:width]
    return np.concatenate([z, np.repeat(z[-1:], width - m, axis=0)])


@register
class InfoRRT(Planner):
    """Informative RRT (RIG-tree style) over the feature space; see the module docstring."""

    name = "rrt"
    checks = Checks(iterations=300, quality_iterations=1500, habitat_iterations=300)
    parameters = {
        "aim_probability": Param(0.8, "probability of aiming at the most informative sampled "
                                      "location", float, low=0.0, high=1.0),
        "n_aim": Param(100, "locations sampled per aim", int, low=1, high=100_000),
        "k_nearest": Param(50, "nearest tree nodes considered for expansion", int, low=1),
        "aim_pool": Param(10_000, "seeded pool of valid locations the targets are drawn from",
                          int, low=1, high=1_000_000),
        "n_rerank": Param(8, "tree paths by path reward, and by their M_K, completed and "
                             "ranked by M_K", int, low=1, high=1000),
        "min_step_fraction": Param(0.25, "shortest final step, as a fraction of the expansion "
                                         "distance", float, low=0.0, high=1.0, low_open=True),
        "start_candidates": Param(200, "candidate starts scored for the informative start",
                                  int, low=1, high=100_000),
        "complete": Param(True, "extend the candidate paths by coverage legs (greedy on M_K) "
                                "while budget remains, before ranking them (never raises M_K)",
                          bool),
        "select": Param("gain", "node choice among the nearest: 'gain' (R_m of the target "
                                "against the node's path only, the paper's), 'value' (path "
                                "reward + gain) or 'rate' (that per leg)", str,
                        choices=("gain", "value", "rate")),
    }

    def _plan(self, problem, stop, rng) -> PlanResult:
        return _RRTRun(problem, self.params, rng).run(stop)

    def memory_estimate(self, problem, iterations: int) -> float:
        """The tree's arrays (:class:`_Tree`: one node per iteration at most, each holding its
        ancestors' ids, its leg's padded features and its K centre distances; the capacity
        doubles from at most 65 536, and while it doubles the old arrays are held too), the aim
        pool with its distance block against one leg, and the gather of the nearest nodes'
        path features."""
        p = self.params
        step = step_length_m(problem)
        leg_max = int(math.ceil(step / float(problem.sample_spacing_m))) + 2
        depth_max = int(float(problem.budget_m) // step) + 3
        dim = int(problem.space.n_features_)
        k = len(problem.space.centres_w_)
        node = 8.0 * (11 + k + depth_max + leg_max * (dim + 1)) + 1
        n = int(iterations) + 1
        cap0 = cap = max(16, min(n, 1 << 16))
        while cap < n:
            cap *= 2
        held = cap + (cap // 2 if cap > cap0 else 0)
        pool = 8.0 * p["aim_pool"] * (4 + dim + k + leg_max)
        gather = 16.0 * min(p["k_nearest"] * depth_max, n) * leg_max * dim
        return node * held + pool + gather


class _RRTRun:
    """The state of one InfoRRT plan: the tree, the aim pool and the settings derived from the
    problem."""

    def __init__(self, problem, params, rng):
        self.problem, self.p, self.rng = problem, params, rng
        self.c = problem.constraints
        self.budget = float(problem.budget_m)
        self.step_max = step_length_m(problem)
        self.min_step = min(self.step_max, params["min_step_fraction"] * self.step_max)
        spacing = float(problem.sample_spacing_m)
        self.spacing = spacing
        self.leg_max = int(math.ceil(self.step_max / spacing)) + 2
        self.centres, self.floor, self.weights = objective_terms(problem)
        self.prior_w = problem.collected_w if hasattr(problem, "collected_w") else None
        self.best_reward = 0.0
        self.rewards = []
        self.grown = 0

    # ------------------------------------------------------------------ set-up
    def _root(self, start):
        """The tree with its root at ``start`` (the feature there, or a neighbour's at the
        features' edge)."""
        problem = self.problem
        dim = problem.space.n_features_
        z0 = problem.features_w(start)
        if not np.isfinite(z0).all():
            cs = problem.cell_size
            ring = start + cs * np.array([[1, 0], [-1, 0], [0, 1], [0, -1],
                                          [1, 1], [1, -1], [-1, 1], [-1, -1]], dtype=float)
            zr = problem.features_w(ring)
            zr = zr[np.isfinite(zr).all(axis=1)]
            z0 = zr[:1] if len(zr) else np.zeros((1, dim))
        cap = 1024
        if self.stop.max_iterations is not None:
            cap = max(16, min(int(self.stop.max_iterations) + 1, 1 << 16))
        # every step but a path's last is a full expansion, so a path has at most this many legs
        depth_max = int(self.budget // self.step_max) + 3
        tree = _Tree(cap, depth_max, self.leg_max, dim, len(self.centres))
        tree.add(start, 0.0, np.nan, -1, 0.0, _pad(z0, self.leg_max),
                 self.budget >= self.min_step - _EPS,
                 np.minimum(self.floor, centre_distances(z0, self.centres)))
        self.pool.collect(z0)
        return tree

    def run(self, stop) -> PlanResult:
        self.stop = stop
        start = choose_start(self.problem, self.rng, n_candidates=self.p["start_candidates"])
        self.pool = AimPool.draw(self.problem, self.p["aim_pool"], self.rng)
        self.tree = self._root(start)
        it = 0
        status = None
        while status is None:
            if stop.done(it):
                status = stop.status()
                break
            it += 1
            if not self._iterate():
                status = Status.TREE_EXHAUSTED
        path, info = self._extract()
        info.update(nodes=self.tree.n, grown=self.grown, start=start.tolist(),
                    expansion_m=self.step_max, aim_pool=len(self.pool))
        return PlanResult(path=path, status=status, iterations=it,
                          reward=info.pop("path_reward"), rewards=self.rewards, info=info)

    # ------------------------------------------------------------------ one iteration
    def _iterate(self) -> bool:
        """Aim, select, steer, check and grow; False when nothing is left to expand."""
        if len(self.pool) == 0 or self.tree.n_open == 0:
            return False
        t = self._aim()
        node = self._select(t)
        leg = self._steer(node, self.pool.xy[t])
        if leg is not None:
            self._grow(node, *leg)
        return True

    def _aim(self) -> int:
        """Index of the pool location aimed at: the most novel of ``n_aim`` sampled ones with
        probability ``aim_probability``, else a random one."""
        n = len(self.pool)
        if self.rng.random() < self.p["aim_probability"]:
            return self.pool.most_novel(self.rng.integers(0, n, self.p["n_aim"]))
        return int(self.rng.integers(0, n))

    def _select(self, t) -> int:
        """Of the ``k_nearest`` open nodes nearest the target, the one whose path gains most."""
        tree, pool = self.tree, self.pool
        tx, tz = pool.xy[t], pool.z[t]
        k = self.p["k_nearest"]
        m = tree.n_open
        oxy = tree.open_xy[:m]
        d2 = (oxy[:, 0] - tx[0]) ** 2 + (oxy[:, 1] - tx[1]) ** 2
        if m > k:
            near = np.argpartition(d2, k - 1)[:k]
            near.sort()
        else:
            near = np.arange(m)
        ids = tree.open_id[near]
        gain = tree.best_gain(ids, tz)
        if np.isfinite(pool.prior_sq[t]):  # the target's distance to earlier dives caps it
            gain = np.minimum(gain, pool.prior_sq[t] - pool.tracker.candidates_sq[t])
        if self.p["select"] != "gain":
            tz_sq = self.pool.tracker.candidates_sq[t]
            gain = tree.reward[ids] + np.sqrt(np.maximum(gain + tz_sq, 0.0))
            if self.p["select"] == "rate":
                gain = gain / (tree.depth[ids] + 1.0)
        return int(ids[int(np.argmax(gain))])

    def _steer(self, node, target):
        """The leg from ``node`` towards ``target`` (one expansion, or the budget left, the turn
        clamped to the vehicle's), if it passes the motion checks: ``(p1, bearing)`` or None."""
        tree = self.tree
        p0 = tree.xy[node]
        dx, dy = target[0] - p0[0], target[1] - p0[1]
        if dx * dx + dy * dy <= _EPS:
            return None
        step = min(self.step_max, self.budget - tree.cost[node])
        if step < self.min_step - _EPS:
            return None
        h = float(tree.heading[node])
        bearing = clamp_turn(math.atan2(dx, dy), h, planned_max_turn(self.c, step))
        p1 = p0 + step * np.array([math.sin(bearing), math.cos(bearing)])
        if not self.c.motion_valid(p0, p1, heading_in=(h if np.isfinite(h) else None),
                                   along_m=float(tree.cost[node])):
            return None
        return p1, bearing

    def _grow(self, node, p1, bearing):
        """Add the node reached by the leg, with its leg's features and increment."""
        tree, problem = self.tree, self.problem
        p0 = tree.xy[node]
        lz = problem.leg_features_w(p0, p1)
        if len(lz) == 0:
            lz = tree.leg[node, -1:]
        pf = tree.path_features(node)
        dd = (np.einsum("ij,ij->i", lz, lz)[:, None] + np.einsum("ij,ij->i", pf, pf)[None, :]
              - 2.0 * (lz @ pf.T))
        near_sq = dd.min(axis=1)
        if self.prior_w is not None and len(self.prior_w):  # earlier dives count as the path
            near_sq = np.minimum(near_sq, farthest_first(lz, self.prior_w) ** 2)
        inc = float(np.sqrt(max(float(near_sq.max()), 0.0)))
        cost = float(tree.cost[node] + math.hypot(p1[0] - p0[0], p1[1] - p0[1]))
        reward = float(tree.reward[node] + inc)
        tree.add(p1, cost, bearing, node, reward, _pad(lz, self.leg_max),
                 self.budget - cost >= self.min_step - _EPS,
                 np.minimum(tree.mk[node], centre_distances(lz, self.centres)))
        self.pool.collect(lz)
        self.grown += 1
        if reward > self.best_reward:
            self.best_reward = reward
            self.rewards.append(reward)

    # ------------------------------------------------------------------ the returned path
    def _extract(self):
        """The return rule: the top paths by reward and by the M_K each node tracks, each
        completed, ranked by M_K (sum of the completion's centre distances, which samples the
        path at the problem's sample spacing as problem.evaluate does)."""
        tree, p = self.tree, self.p
        n_nodes = tree.n
        n_top = min(p["n_rerank"], n_nodes)
        by_reward = np.argsort(-tree.reward[:n_nodes], kind="stable")[:n_top]
        by_mk = np.argsort(tree.mk[:n_nodes] @ self.weights, kind="stable")[:n_top]
        order = list(dict.fromkeys([int(i) for i in by_reward] + [int(i) for i in by_mk]))
        best_path, best_mk, best_node, completed = None, np.inf, 0, 0
        if p["complete"]:
            pool_cd = pairwise_distances(self.pool.z, self.centres)
            strict = completion_constraints(self.c)
        for i in order:
            path = tree.path(i)
            if len(path) < 2:
                continue
            legs = 0
            if p["complete"]:
                full, cd = complete_path(self.problem, path, self.budget, self.step_max,
                                         self.min_step, self.pool, pool_cd, constraints=strict)
                legs = len(full) - len(path)
                path, mk = full, float(cd @ self.weights)
            else:
                ev = self.problem.evaluate(path)
                mk = ev.get("objective", ev["m_k"])
            if mk < best_mk or best_path is None:
                best_path, best_mk, best_node, completed = path, mk, i, legs
        if best_path is None:
            best_path = tree.path(0)
        return best_path, {"path_reward": float(tree.reward[best_node]),
                           "completion_legs": completed, "candidates": len(order),
                           "m_k_ranked": float(best_mk)}
