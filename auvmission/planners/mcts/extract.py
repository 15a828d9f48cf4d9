"""Extracting InfoMCTS's plan from the search.

``"greedy"``: descend from the root by the highest Q (ties: more visits) to a leaf, then follow
the best rollout recorded from that leaf. ``"rollout"``: the full path (tree prefix plus
rollout) with the highest undiscounted reward seen in any rollout. A path whose rollout stopped
at an obstacle before the budget was spent is completed by :data:`COMPLETION_ROLLOUTS` rollouts
from its end that try the alternative headings at every obstacle, the most rewarding appended.
With ``cover`` the tree prefix of each may instead continue by coverage legs
(:func:`~..completion.complete_path`, completed as above should it stop at an obstacle) when
that continuation has the lower M_K and spends the budget (or the rollout's does not either).
``"best"``: both, the one with the lower M_K.
"""

from __future__ import annotations

import math

import numpy as np

from ...motion.legs import path_length
from ...featurespace.metrics import m_k, path_points
from ..completion import complete_path
from ..toolkit import pairwise_distances

#: Rollouts that complete the extracted path, and the obstacles each may meet on the way.
COMPLETION_ROLLOUTS = 8
COMPLETION_RETRIES = 50


class Extractor:
    """The plan of a finished search (``run``: its :class:`~.search.MCTSRun`)."""

    def __init__(self, run):
        self.run = run
        self.tree = run.tree
        self.engine = run.engine
        self.policy = run.policy
        self.problem = run.problem
        self.centres = np.asarray(run.problem.space.centres_w_, dtype=float)
        self.eval_spacing = float(run.problem.sample_spacing_m)
        self._pool_cd = None

    def m_k(self, path):
        """M_K of a path at the problem's sample spacing (inf without features)."""
        z = self.problem.features_w(path_points(path, self.eval_spacing))
        z = z[np.isfinite(z).all(axis=1)]
        if len(z) == 0:
            return math.inf
        if hasattr(self.problem, "objective_of"):  # with the features collected before
            return self.problem.objective_of(z)
        return m_k(z, self.centres)

    def _spent(self, path) -> bool:
        return self.policy.remaining(path_length(path)) < self.policy.min_step

    def complete(self, path, reward):
        """Extend ``path`` by the action policy until the budget is spent; returns (path,
        reward)."""
        path = np.asarray(path, dtype=float)
        d = np.diff(path, axis=0)
        cost = float(np.hypot(d[:, 0], d[:, 1]).sum())
        if self.policy.remaining(cost) < self.policy.min_step:
            return path, reward
        h = float(np.arctan2(d[-1, 0], d[-1, 1])) if len(d) else math.nan
        start = (float(path[-1, 0]), float(path[-1, 1]), h, cost)
        rolls = self.engine.run(start, self.run.pool.d2, n_roll=COMPLETION_ROLLOUTS,
                                retries=COMPLETION_RETRIES)[0]
        prefix = self.engine.path_features(path)
        _, undisc = self.engine.rewards(path[-1], prefix, rolls, len(path) - 1)
        i = int(np.argmax(undisc))
        if not len(rolls[i]):
            return path, reward
        return np.vstack([path, np.asarray(rolls[i], dtype=float)]), reward + float(undisc[i])

    def cover(self, node, path, reward):
        """The better (lower M_K) continuation of the tree path to ``node``: ``path`` (that
        prefix plus a recorded rollout, completed) or the prefix extended by coverage legs.
        Returns (path, reward, number of coverage legs: 0 when the rollout's is kept)."""
        t, pol = self.tree, self.policy
        prefix = t.path(node)
        if not self.run.p["cover"] or pol.remaining(t.cost[node]) < pol.min_step:
            return path, reward, 0
        if self._pool_cd is None:
            self._pool_cd = pairwise_distances(self.run.pool.z, self.centres)
        full, _ = complete_path(self.problem, prefix, pol.budget - pol.tiny, pol.step,
                                pol.min_step, self.run.pool, self._pool_cd)
        if len(full) <= len(prefix):
            return path, reward, 0
        n_cover = len(full) - len(prefix)
        _, undisc = self.engine.rewards(prefix[-1], int(node), [full[len(prefix):]],
                                        int(t.depth[node]))
        # stopped at an obstacle: the rollout completion may still spend the rest
        full, full_reward = self.complete(full, t.G[node] + float(undisc[0]))
        # the budget is there to be used: a continuation that ends short of it is preferred
        # only to one that ends short as well
        if (self._spent(path) and not self._spent(full)) or self.m_k(full) >= self.m_k(path):
            return path, reward, 0
        return full, full_reward, n_cover

    def extract(self):
        """(path, info) of the plan, ``info["reward"]`` its undiscounted reward."""
        t = self.tree
        leaf = t.greedy_leaf()
        cont = t.best_cont[leaf]
        greedy = t.path(leaf)
        g_reward = float(t.G[leaf])
        if cont[1] is not None and len(cont[1]):
            greedy = np.vstack([greedy, cont[1]])
            g_reward += cont[0]
        best = self.run.best_full
        have_full = best[1] is not None
        rollout = best[1] if have_full else greedy
        r_reward = best[0] if have_full else g_reward
        r_node = best[2] if have_full else leaf
        mode = self.run.p["extract"]
        info = {}
        g_cover = r_cover = 0
        if mode in ("greedy", "best"):
            greedy, g_reward, g_cover = self.cover(leaf, *self.complete(greedy, g_reward))
        if mode in ("rollout", "best"):
            rollout, r_reward, r_cover = self.cover(r_node, *self.complete(rollout, r_reward))
        if mode == "greedy":
            path, reward, chosen, cover = greedy, g_reward, "greedy", g_cover
        elif mode == "rollout":
            path, reward, chosen, cover = rollout, r_reward, "rollout", r_cover
        else:
            mk_g, mk_r = self.m_k(greedy), self.m_k(rollout)
            info.update(m_k_greedy=mk_g, m_k_rollout=mk_r)
            if mk_r < mk_g:
                path, reward, chosen, cover = rollout, r_reward, "rollout", r_cover
            else:
                path, reward, chosen, cover = greedy, g_reward, "greedy", g_cover
        info.update(extracted=chosen, reward=float(reward), cover_legs=cover)
        return np.asarray(path, dtype=float), info
