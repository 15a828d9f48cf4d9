"""InfoRRT: the paper's RRT-based informative path planner, with the vehicle's constraints.

One iteration (paper, "RRT-based Informative Path Planner"):

The iterations run in **rounds** of up to ``batch`` (32) at once, never more than half the
tree's open nodes (so while the tree is small each aim still sees the nodes grown just before
it): a round's aims, selections, steps and leg checks are computed together, then the legs that
pass are grown in order. Within a round the aims see the rewards and the selections see the tree
as they stood at its start. ``batch=1`` runs the iterations one at a time. The default is a
measured trade: on the Duxbury sample (2500 m, sparus2, 10 000 iterations, seeds 1-8, held-out
M_K as the mean over 5 independent fits, lower is better) iterations one at a time gave 23.8 from
a free start and 24.3 from a launch with recovery and zones; rounds of 16 gave 24.6 / 24.9, of
32 24.2 / 24.4, of 64 25.1 / 25.1, against a seed-to-seed spread (standard deviation) of 1.2-2.2.

1. **Aim.** With probability ``aim_probability`` (0.8) the target is the highest-reward of
   ``n_aim`` (100) sampled locations, the reward being the farthest-first reward R_m of the
   location's feature against ALL features collected by the tree; otherwise a random location.
   Locations are drawn from a seeded pool of ``aim_pool`` (10 000) state-valid locations with
   features, drawn once per plan. The rewards are evaluated lazily
   (:class:`~.toolkit.LazyAims`): a location is brought up to date with the legs grown since
   it was last looked at only when it is the highest of its sample (a stale reward is an upper
   bound, as rewards only fall), and a run of a leg's samples whose bounding ball lies too far
   from it is skipped with one distance; the picks are those of rewards kept current with
   every leg, at a fraction of the work.
2. **Select.** Among the ``k_nearest`` (50) tree nodes spatially nearest the target that still have
   budget for a step (``cost + min_step <= budget``), take the one whose path gains most from the
   target: max over nodes of R_m(z_target; Z_path(node)). The node array is searched by numpy
   brute force (cheaper than rebuilding a k-d tree at the tree sizes reached). Path features are
   not copied per node: every node stores the whitened features of its own leg (padded to a
   fixed width by repeating a sample, which leaves a minimum unchanged) and the row of its
   ancestors' ids, and the compiled
   :func:`~auvmission.featurespace.kernels.path_min_sq` scores each distinct ancestor leg once
   per target.
3. **Steer.** Step from the node towards the target by the expansion distance, or by the
   remaining budget when that is shorter (a final step of at least ``min_step_fraction`` x the
   expansion). When the direction needs a sharper turn than the vehicle can make on the step, the
   heading is clamped to the largest allowed turn (instead of discarding the iteration).
4. **Check and grow.** The round's legs must pass ``problem.constraints.legs_valid`` with their
   nodes' incoming headings; each new node stores its cost, heading, leg features and its path
   reward.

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

Anytime: ``stop.done(iterations)`` is checked every round. All randomness comes from the given
generator: the same seed gives the same plan.
"""

from __future__ import annotations

import math

import numpy as np

from ..featurespace.kernels import path_min_sq
from ..featurespace.reward import farthest_first
from .base import (MAX_ARC_REPAIRS, Checks, Param, Planner, PlanResult, Status,
                   first_refused_arc, register)
from .completion import complete_path, completion_constraints
from .start import choose_start, step_length_m
from .toolkit import (
    AimPool,
    LazyAims,
    centre_distances,
    leg_features,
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
        # nodes that can still take a step, compacted for the nearest-node search
        self.open_xy = np.zeros((cap, 2))
        self.open_id = np.zeros(cap, dtype=np.int64)
        self.n_open = 0

    def _grow(self):
        cap = 2 * len(self.cost)
        for name in ("xy", "cost", "heading", "parent", "depth", "reward", "anc", "leg",
                     "open_xy", "open_id", "mk"):
            old = getattr(self, name)
            new = np.zeros((cap,) + old.shape[1:], dtype=old.dtype)
            new[: len(old)] = old
            setattr(self, name, new)

    def add(self, xy, cost, heading, parent, reward, leg, is_open, mk):
        """Add one node (the root: ``parent`` -1); its index."""
        return int(self.add_many(np.reshape(xy, (1, 2)), np.array([cost]), np.array([heading]),
                                 np.array([parent]), np.array([reward]), leg[None],
                                 np.array([is_open]), np.reshape(mk, (1, -1)))[0])

    def add_many(self, xy, cost, heading, parent, reward, leg, is_open, mk):
        """Add nodes whose parents are in the tree already (or -1 for the root): their
        indices. ``leg`` (n, leg_max, d) each node's leg features, padded."""
        m = len(cost)
        while self.n + m > len(self.cost):
            self._grow()
        i = np.arange(self.n, self.n + m)
        self.xy[i] = xy
        self.cost[i] = cost
        self.heading[i] = heading
        self.parent[i] = parent
        self.reward[i] = reward
        root = parent < 0
        p = np.where(root, 0, parent)
        self.depth[i] = np.where(root, 0, self.depth[p] + 1)
        self.anc[i] = np.where(root[:, None], 0, self.anc[p])
        self.anc[i[~root], self.depth[i[~root]]] = i[~root]
        self.mk[i] = mk
        self.leg[i] = leg
        o = i[np.asarray(is_open, dtype=bool)]
        self.open_xy[self.n_open:self.n_open + len(o)] = self.xy[o]
        self.open_id[self.n_open:self.n_open + len(o)] = o
        self.n_open += len(o)
        self.n += m
        return i

    def path(self, i):
        return self.xy[self.anc[i, : self.depth[i] + 1]].copy()

    def best_gain(self, ids, tz):
        """For each target ``tz[b]`` and each node in ``ids[b]`` ((B, k) ids, (B, d) targets):
        the squared distance from the target to the nearest feature on the node's path (the
        paper's gain, up to a monotone map); the candidates' paths share ancestors, so each
        distinct leg is scored once per target (:func:`~auvmission.featurespace.kernels.path_min_sq`)."""
        n = self.n
        return path_min_sq(tz, ids, self.anc[:n], self.depth[:n], self.leg[:n])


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
        "batch": Param(32, "iterations aimed, selected, steered and checked together (at most "
                           "half the tree's open nodes); 1: one at a time", int, low=1,
                       high=4096),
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
        pool and the aims' copy of the features collected, and the gather of the nearest nodes'
        path features for a round's targets."""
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
        # the aims' copy of every collected feature (LazyAims: doubling, the old one held
        # while it grows) and a bounding ball per run of samples
        aims = 8.0 * 3 * n * leg_max * (dim + (dim + 2) / 2.0)
        b = p["batch"]
        # a round's distinct ancestor legs, their features and their distances to its targets
        gather = 8.0 * min(b * p["k_nearest"] * depth_max, n) * leg_max * (dim + 2 * b)
        return node * held + pool + gather + aims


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
        self.aims.collect(z0)
        return tree

    def run(self, stop) -> PlanResult:
        self.stop = stop
        start = choose_start(self.problem, self.rng, n_candidates=self.p["start_candidates"])
        self.pool = AimPool.draw(self.problem, self.p["aim_pool"], self.rng)
        self.aims = LazyAims(self.pool)
        self.tree = self._root(start)
        it = 0
        status = None
        while status is None:
            if stop.done(it):
                status = stop.status()
                break
            b = self._round_size(it)
            it += b
            if not self._round(b):
                status = Status.TREE_EXHAUSTED
        path, info = self._extract()
        info.update(nodes=self.tree.n, grown=self.grown, start=start.tolist(),
                    expansion_m=self.step_max, aim_pool=len(self.pool))
        return PlanResult(path=path, status=status, iterations=it,
                          reward=info.pop("path_reward"), rewards=self.rewards, info=info)

    # ------------------------------------------------------------------ one round
    def _round_size(self, it) -> int:
        """Iterations in the next round: up to ``batch``, and at most half the open nodes
        (while the tree is small each aim still sees the nodes grown just before it), never
        past the iteration limit."""
        b = max(1, min(int(self.p["batch"]), self.tree.n_open // 2))
        for cap in (self.stop.max_iterations, self.stop.iteration_cap):
            if cap is not None:
                b = min(b, int(cap) - it)
        return max(1, b)

    def _round(self, b) -> bool:
        """``b`` iterations at once: aim, select, steer and check vectorised over the round,
        then grow the legs that pass, in order; False when nothing is left to expand."""
        if len(self.pool) == 0 or self.tree.n_open == 0:
            return False
        t = self._aim(b)
        nodes = self._select(t)
        p1, bearing, ok = self._steer(nodes, self.pool.xy[t])
        if ok.any():
            self._grow(nodes[ok], p1[ok], bearing[ok])
        return True

    def _aim(self, b) -> np.ndarray:
        """Indices of the ``b`` pool locations aimed at: each the most novel of ``n_aim``
        sampled ones with probability ``aim_probability``, else a random one (the pool's
        rewards as they stood at the start of the round)."""
        n = len(self.pool)
        rng = self.rng
        aimed = rng.random(b) < self.p["aim_probability"]
        t = rng.integers(0, n, b)
        na = int(aimed.sum())
        if na:
            t[aimed] = self.aims.most_novel(rng.integers(0, n, (na, self.p["n_aim"])))
        return t

    def _select(self, t) -> np.ndarray:
        """For each target: of the ``k_nearest`` open nodes nearest it, the one whose path
        gains most."""
        tree, pool = self.tree, self.pool
        tx, tz = pool.xy[t], pool.z[t]
        k = self.p["k_nearest"]
        m = tree.n_open
        oxy = tree.open_xy[:m]
        d2 = (oxy[None, :, 0] - tx[:, None, 0]) ** 2 + (oxy[None, :, 1] - tx[:, None, 1]) ** 2
        if m > k:
            near = np.argpartition(d2, k - 1, axis=1)[:, :k]
            near.sort(axis=1)
        else:
            near = np.broadcast_to(np.arange(m), (len(t), m))
        ids = tree.open_id[near]
        gain = tree.best_gain(ids, tz)
        # the target's distance to earlier dives caps it (inf when there were none)
        gain = np.minimum(gain, pool.prior_sq[t][:, None])
        if self.p["select"] != "gain":
            gain = tree.reward[ids] + np.sqrt(np.maximum(gain, 0.0))
            if self.p["select"] == "rate":
                gain = gain / (tree.depth[ids] + 1.0)
        return ids[np.arange(len(t)), np.argmax(gain, axis=1)]

    def _steer(self, nodes, targets):
        """The legs from ``nodes`` towards ``targets`` (one expansion, or the budget left, the
        turn clamped to the vehicle's), checked together: ``(ends, bearings, passed)``."""
        tree = self.tree
        p0 = tree.xy[nodes]
        d = targets - p0
        cost = tree.cost[nodes]
        step = np.minimum(self.step_max, self.budget - cost)
        live = ((d * d).sum(axis=1) > _EPS) & (step >= self.min_step - _EPS)
        h = tree.heading[nodes]
        want = np.arctan2(d[:, 0], d[:, 1])
        limit = planned_max_turn(self.c, step)
        turn = (want - h + math.pi) % (2 * math.pi) - math.pi
        bearing = np.where(np.isnan(h) | (np.abs(turn) <= limit), want,
                           h + np.clip(turn, -limit, limit))
        p1 = p0 + step[:, None] * np.column_stack([np.sin(bearing), np.cos(bearing)])
        ok = np.zeros(len(nodes), dtype=bool)
        i = np.flatnonzero(live)
        if i.size:
            ok[i] = self.c.legs_valid(p0[i], p1[i], h[i], along_m=cost[i])
        return p1, bearing, ok

    def _grow(self, nodes, p1s, bearings):
        """Add the nodes reached by the legs, each with its leg's features and increment (the
        pool's rewards then drop to the new features, all legs of the round at once)."""
        tree, problem = self.tree, self.problem
        p0s = tree.xy[nodes]
        z, counts = leg_features(problem, p0s, p1s, self.spacing)
        # a leg without features keeps its parent's last one (collected already)
        empty = counts == 0
        if empty.any():
            fill = tree.leg[nodes[empty], -1]
            at = np.cumsum(counts)[empty]
            z = np.insert(z, at, fill, axis=0)
            counts = np.where(empty, 1, counts)
        starts = np.concatenate([[0], np.cumsum(counts)])
        leg_of = np.repeat(np.arange(len(nodes)), counts)
        # each sample's distance to its parent's path, then the leg's most novel sample
        n = tree.n
        near_sq = path_min_sq(z, nodes[leg_of][:, None], tree.anc[:n], tree.depth[:n],
                              tree.leg[:n])[:, 0]
        if self.prior_w is not None and len(self.prior_w):  # earlier dives count as the path
            near_sq = np.minimum(near_sq, farthest_first(z, self.prior_w) ** 2)
        inc = np.sqrt(np.maximum(np.maximum.reduceat(near_sq, starts[:-1]), 0.0))
        step = np.hypot(*(p1s - p0s).T)
        cost = tree.cost[nodes] + step
        reward = tree.reward[nodes] + inc
        pad = starts[:-1, None] + np.minimum(np.arange(self.leg_max)[None, :], counts[:, None] - 1)
        d2c = ((z[:, None, :] - self.centres[None, :, :]) ** 2).sum(-1)  # (samples, K)
        mk = np.minimum(tree.mk[nodes], np.sqrt(np.minimum.reduceat(d2c, starts[:-1], axis=0)))
        tree.add_many(p1s, cost, bearings, nodes, reward, z[pad],
                      self.budget - cost >= self.min_step - _EPS, mk)
        self.grown += len(nodes)
        for r in reward:  # the best path reward so far, after each improvement
            if r > self.best_reward:
                self.best_reward = float(r)
                self.rewards.append(float(r))
        self.aims.collect(z[~empty[leg_of]], np.where(empty, 0, counts))

    # ------------------------------------------------------------------ the returned path
    def _complete(self, path, pool_cd, strict):
        """The tree path completed to the budget (:func:`~.completion.complete_path`), with the
        turn arcs flown at its corners checked: where one is refused (in the tree's part or the
        completion's), the path is cut before that leg and completed again from there (one leg
        further back when the completion turns the same way again; at most
        :data:`~.base.MAX_ARC_REPAIRS` times), so that the path ranked is one the vehicle can
        fly rather than one the final check (:func:`~.base.fly_the_turn_arcs`) would cut short.
        ``(waypoints, centre distances)``."""
        for _ in range(MAX_ARC_REPAIRS):
            full, cd = complete_path(self.problem, path, self.budget, self.step_max,
                                     self.min_step, self.pool, pool_cd, constraints=strict)
            bad = first_refused_arc(self.problem, full)
            if bad is None:
                break
            cut = full[:bad + 1]
            if len(cut) == len(path):  # the completion made the refused turn again
                cut = full[:bad]
            if len(cut) < 2:
                break
            path = cut
        return full, cd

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
                full, cd = self._complete(path, pool_cd, strict)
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
