"""The InfoMCTS search tree: nodes, the Patten backup, UCT on normalised values.

Node values are sums of Mahalanobis distances discounted by ``eta ** depth``, so their scale
shrinks with depth; UCT assumes values in [0, 1]. ``normalise = "depth"`` divides a node's value
by the running maximum of the values of all nodes at its depth (siblings share a depth, so they
share a scale); ``normalise = "root"`` by the running maximum discounted return of a whole path.

Backup (Patten et al. 2018), from a new node up to the root::

    Q_v = eta**tau_v * R_v + (1 / N_v) * (r_v + sum_{c in children(v)} N_c * Q_c)

``tau_v`` the node's depth, ``R_v`` its leg's reward, ``N_v = 1 + sum N_c`` its visits and
``r_v`` its simulation value (the mean discounted return of its rollouts).
"""

from __future__ import annotations

import math

import numpy as np


class SearchTree:
    """Nodes of the search tree in Python lists (the tree is small; the work is in numpy).

    Node 0 is the root. ``Q`` follows the Patten backup (see the module docstring).
    """

    def __init__(self, eta: float = 0.9, normalise: str = "depth"):
        self.eta = float(eta)
        self.normalise = normalise
        self.parent, self.depth, self.children = [], [], []
        self.xy, self.heading, self.cost = [], [], []
        self.R, self.r, self.N, self.Q = [], [], [], []
        self.G = []  # undiscounted reward of the path root..node
        self.feats = []  # whitened features sampled on the node's leg
        self.closed, self.dead, self.failures = [], [], []
        self.best_cont = []  # (undiscounted rollout reward, waypoints after the node)
        self.max_q_depth = []  # running max of Q per depth
        self.max_return = 0.0  # running max discounted return of a whole path

    def __len__(self):
        return len(self.parent)

    def add(self, parent, xy, heading, cost, reward, feats):
        i = len(self.parent)
        depth = 0 if parent < 0 else self.depth[parent] + 1
        self.parent.append(parent)
        self.depth.append(depth)
        self.children.append([])
        self.xy.append(np.asarray(xy, dtype=float))
        self.heading.append(float(heading))
        self.cost.append(float(cost))
        self.R.append(float(reward))
        self.r.append(0.0)
        self.N.append(0)
        self.Q.append(0.0)
        self.G.append(float(reward) + (self.G[parent] if parent >= 0 else 0.0))
        self.feats.append(feats)
        self.closed.append(False)
        self.dead.append(False)
        self.failures.append(0)
        self.best_cont.append((-math.inf, None))
        if parent >= 0:
            self.children[parent].append(i)
        while len(self.max_q_depth) <= depth:
            self.max_q_depth.append(0.0)
        return i

    def ancestors(self, i):
        """Node ids from the root to ``i``."""
        out = []
        while i >= 0:
            out.append(i)
            i = self.parent[i]
        return out[::-1]

    def path_features(self, i):
        return np.vstack([self.feats[j] for j in self.ancestors(i)])

    def path(self, i):
        return np.vstack([self.xy[j] for j in self.ancestors(i)])

    def backprop(self, v, r_v):
        """Set the simulation value of the new node ``v`` and update Q up to the root."""
        self.r[v] = float(r_v)
        u = v
        while u >= 0:
            self.N[u] += 1
            s = self.r[u]
            for c in self.children[u]:
                s += self.N[c] * self.Q[c]
            q = self.eta ** self.depth[u] * self.R[u] + s / self.N[u]
            self.Q[u] = q
            d = self.depth[u]
            if q > self.max_q_depth[d]:
                self.max_q_depth[d] = q
            u = self.parent[u]

    def normalised(self, c) -> float:
        """Q of node ``c`` scaled into [0, 1] (see the module docstring)."""
        if self.normalise == "root":
            m = self.max_return
        else:
            m = self.max_q_depth[self.depth[c]]
        if m <= 0.0:
            return 0.0
        return min(max(self.Q[c] / m, 0.0), 1.0)

    def uct_child(self, u, c_uct):
        """The live child of ``u`` maximising UCT, or -1 when none is live (the value is
        :meth:`normalised`, written out: this runs for every level of every selection)."""
        best, best_v = -1, -math.inf
        log_n = math.log(max(self.N[u], 1))
        dead, N, Q = self.dead, self.N, self.Q
        if self.normalise == "root":
            m = self.max_return
        else:  # siblings share a depth
            kids = self.children[u]
            m = self.max_q_depth[self.depth[kids[0]]] if kids else 0.0
        for c in self.children[u]:
            if dead[c]:
                continue
            q = 0.0 if m <= 0.0 else min(max(Q[c] / m, 0.0), 1.0)
            v = q + c_uct * math.sqrt(log_n / N[c])
            if v > best_v:
                best, best_v = c, v
        return best

    def greedy_leaf(self):
        """Descend from the root by the highest Q (ties: more visits)."""
        u = 0
        while self.children[u]:
            u = max(self.children[u], key=lambda c: (self.Q[c], self.N[c]))
        return u
