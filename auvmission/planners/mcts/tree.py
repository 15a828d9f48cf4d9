"""The InfoMCTS search tree: nodes, the Patten backup, UCT on normalised values.

Node values are sums of Mahalanobis distances discounted by ``eta ** depth``, so their scale
shrinks with depth; UCT assumes values in [0, 1]. ``normalise = "depth"`` divides a node's value
by the running maximum of the values of all nodes at its depth (siblings share a depth, so they
share a scale); ``normalise = "root"`` by the running maximum discounted return of a whole path.

Backup (Patten et al. 2018), from a new node up to the root::

    Q_v = eta**tau_v * R_v + (1 / N_v) * (r_v + sum_{c in children(v)} N_c * Q_c)

``tau_v`` the node's depth, ``R_v`` its leg's reward, ``N_v = 1 + sum N_c`` its visits and
``r_v`` its simulation value (the mean discounted return of its rollouts).

The nodes are kept in arrays (grown by doubling), the children as linked lists in insertion
order (``first_kid``, ``next_sib``), each node's leg features as rows of one feature store; the
descent and the backup are compiled (:mod:`.kernels`).
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels

#: Nodes the arrays are sized for at first (doubled when full).
INITIAL_CAPACITY = 1024

_INT_FIELDS = ("parent", "depth", "first_kid", "last_kid", "next_sib", "n_kids", "N",
               "failures", "f_lo", "f_hi")
_FLOAT_FIELDS = ("heading", "cost", "R", "r", "Q", "G", "D")
_BOOL_FIELDS = ("closed", "dead")
_LINKS = ("first_kid", "last_kid", "next_sib")  # -1: none
#: Bytes per node of the arrays (the fields above, the position, an entry of ``best_cont``).
NODE_ARRAY_BYTES = 8 * len(_INT_FIELDS) + 8 * len(_FLOAT_FIELDS) + len(_BOOL_FIELDS) + 16 + 8


class SearchTree:
    """Nodes of the search tree in arrays; node 0 is the root. ``Q`` follows the Patten backup
    (see the module docstring).

    The per-node arrays are read through properties that give the first ``len(tree)`` entries
    (views: they follow later writes, not later growth): ``parent``, ``depth``, ``xy``,
    ``heading``, ``cost``, ``R`` (leg reward), ``r`` (simulation value), ``N`` (visits), ``Q``,
    ``G`` (undiscounted reward of the path root..node), ``D`` (its discounted reward,
    ``sum eta**depth R``), ``closed``, ``dead``, ``failures``; ``children`` lists them.
    """

    def __init__(self, eta: float = 0.9, normalise: str = "depth",
                 capacity: int = INITIAL_CAPACITY):
        self.eta = float(eta)
        self.normalise = normalise
        self.n = 0
        cap = max(int(capacity), 1)
        self._a = {}
        for name in _INT_FIELDS:
            self._a[name] = np.full(cap, -1 if name in _LINKS else 0, dtype=np.int64)
        for name in _FLOAT_FIELDS:
            self._a[name] = np.zeros(cap)
        for name in _BOOL_FIELDS:
            self._a[name] = np.zeros(cap, dtype=bool)
        self._a["xy"] = np.zeros((cap, 2))
        self._store = None  # (rows, d) leg features, allocated at the first node
        self.n_feats = 0
        self.best_cont = []  # (undiscounted rollout reward, waypoints after the node)
        self._max_q = np.zeros(16)  # running max of Q per depth
        self.max_return = 0.0  # running max discounted return of a whole path
        self.eta_pow = self.eta ** np.arange(64)  # eta ** depth, as the backup computes it
        self._bind()

    def _bind(self):
        for name, arr in self._a.items():
            setattr(self, "_" + name, arr)

    def __len__(self):
        return self.n

    # ------------------------------------------------------------------ storage
    @property
    def capacity(self) -> int:
        return len(self._parent)

    def _grow(self):
        cap = 2 * self.capacity
        for name, arr in self._a.items():
            new = np.full((cap,) + arr.shape[1:], -1 if name in _LINKS else 0, dtype=arr.dtype)
            new[:self.n] = arr[:self.n]
            self._a[name] = new
        self._bind()

    def discount(self, n: int) -> np.ndarray:
        """``eta ** k`` for k = 0 .. n - 1 at least (grown on demand)."""
        if len(self.eta_pow) < n:
            self.eta_pow = self.eta ** np.arange(max(int(n), 2 * len(self.eta_pow)))
        return self.eta_pow

    def _store_rows(self, feats):
        feats = np.asarray(feats, dtype=np.float64)
        m = len(feats)
        if self._store is None:
            d = feats.shape[1] if feats.ndim == 2 else 0
            self._store = np.zeros((max(64, 16 * m), d))
        lo = self.n_feats
        if lo + m > len(self._store):
            new = np.zeros((max(2 * len(self._store), lo + m), self._store.shape[1]))
            new[:lo] = self._store[:lo]
            self._store = new
        if m:
            self._store[lo:lo + m] = feats
        self.n_feats = lo + m
        return lo, lo + m

    @property
    def store(self) -> np.ndarray:
        """The feature store (rows ``f_lo[i]:f_hi[i]`` are node ``i``'s leg features)."""
        return self._store

    def add(self, parent, xy, heading, cost, reward, feats):
        i = self.n
        if i == self.capacity:
            self._grow()
        depth = 0 if parent < 0 else int(self._depth[parent]) + 1
        self.discount(depth + 2)
        reward = float(reward)
        # a new row holds zeros (no links, no visits, open) from its allocation
        self._parent[i] = parent
        self._depth[i] = depth
        self._xy[i] = xy
        self._heading[i] = heading
        self._cost[i] = cost
        self._R[i] = reward
        if parent >= 0:
            self._G[i] = reward + float(self._G[parent])
            self._D[i] = float(self._D[parent]) + float(self.eta_pow[depth]) * reward
            last = int(self._last_kid[parent])
            if last < 0:
                self._first_kid[parent] = i
            else:
                self._next_sib[last] = i
            self._last_kid[parent] = i
            self._n_kids[parent] += 1
        else:
            self._G[i] = reward + 0.0
            self._D[i] = 0.0 + float(self.eta_pow[depth]) * reward
        self._f_lo[i], self._f_hi[i] = self._store_rows(feats)
        self.best_cont.append((-math.inf, None))
        if depth >= len(self._max_q):
            self._max_q = np.concatenate([self._max_q, np.zeros(len(self._max_q))])
        self.n = i + 1
        return i

    # ------------------------------------------------------------------ per-node views
    parent = property(lambda self: self._parent[:self.n])
    depth = property(lambda self: self._depth[:self.n])
    xy = property(lambda self: self._xy[:self.n])
    heading = property(lambda self: self._heading[:self.n])
    cost = property(lambda self: self._cost[:self.n])
    R = property(lambda self: self._R[:self.n])
    r = property(lambda self: self._r[:self.n])
    N = property(lambda self: self._N[:self.n])
    Q = property(lambda self: self._Q[:self.n])
    G = property(lambda self: self._G[:self.n])
    D = property(lambda self: self._D[:self.n])
    closed = property(lambda self: self._closed[:self.n])
    dead = property(lambda self: self._dead[:self.n])
    failures = property(lambda self: self._failures[:self.n])

    @property
    def max_q_depth(self) -> np.ndarray:
        """Running max of Q per depth (index: depth)."""
        return self._max_q[:int(self._depth[:self.n].max()) + 1] if self.n else self._max_q[:0]

    def kids(self, u) -> list:
        """Children of ``u``, in the order they were added."""
        out = []
        c = int(self._first_kid[u])
        while c >= 0:
            out.append(c)
            c = int(self._next_sib[c])
        return out

    @property
    def children(self) -> list:
        return [self.kids(u) for u in range(self.n)]

    def leg_features(self, i) -> np.ndarray:
        """The whitened features sampled on node ``i``'s leg (the root: at the start)."""
        return self._store[self._f_lo[i]:self._f_hi[i]]

    def ancestors(self, i):
        """Node ids from the root to ``i``."""
        out = []
        parent = self._parent
        while i >= 0:
            out.append(int(i))
            i = parent[i]
        return out[::-1]

    def path_features(self, i):
        return np.concatenate([self.leg_features(j) for j in self.ancestors(i)])

    def path(self, i):
        return self._xy[self.ancestors(i)]

    # ------------------------------------------------------------------ search
    def backprop(self, v, r_v):
        """Set the simulation value of the new node ``v`` and update Q up to the root."""
        kernels.backprop(v, r_v, self._parent, self._depth, self._first_kid, self._next_sib,
                         self._N, self._Q, self._R, self._r, self.eta_pow, self._max_q)

    def normalised(self, c) -> float:
        """Q of node ``c`` scaled into [0, 1] (see the module docstring)."""
        if self.normalise == "root":
            m = self.max_return
        else:
            m = float(self._max_q[self._depth[c]])
        if m <= 0.0:
            return 0.0
        return min(max(float(self._Q[c]) / m, 0.0), 1.0)

    def uct_child(self, u, c_uct):
        """The live child of ``u`` maximising UCT on :meth:`normalised` values, or -1 when none
        is live."""
        return kernels.uct_child(u, c_uct, self._first_kid, self._next_sib, self._dead,
                                 self._N, self._Q, self._depth, self._max_q, self.max_return,
                                 self.normalise == "root")

    def select(self, c_uct, max_children, budget, tiny, min_step):
        """The node to expand: the UCT descent from the root to the first node with fewer than
        ``max_children`` children, not closed and with ``budget - cost - tiny >= min_step``;
        subtrees with nothing left to expand are marked dead. -1 when the root is dead."""
        return kernels.select(self._closed, self._dead, self._n_kids, self._first_kid,
                              self._next_sib, self._cost, self._depth, self._N, self._Q,
                              self._max_q, self.max_return, self.normalise == "root", c_uct,
                              max_children, budget, tiny, min_step)

    def greedy_leaf(self):
        """Descend from the root by the highest Q (ties: more visits)."""
        u = 0
        while self._first_kid[u] >= 0:
            u = max(self.kids(u), key=lambda c: (float(self._Q[c]), int(self._N[c])))
        return u
