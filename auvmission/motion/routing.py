"""Transits: the checked way from the launch to a survey, and from anywhere back to recovery.

A :class:`Router` lays a coarse grid of nodes over the flyable water (every ``spacing_m``,
default half an expansion but at least two cells; nodes that pass the plain state checks) and
checks, with the problem's constraints, every directed leg between neighbouring nodes (the 16
nearest directions, up to two grid steps; no turn check, the distance flown taken as the whole
budget, so never less cautious than any real leg). Dijkstra over the legs that pass gives every
node its flyable distance *from* the launch and *to* the recovery point. From those:

* :meth:`Router.to_go` estimates the flyable distance from any point back to recovery (the
  nearest nodes it can see, plus their distance, times :data:`TO_GO_SLACK` for the turns): the
  constraints refuse legs after which the rest of the budget would not cover it
  (``"recovery_position"``);
* :meth:`Router.way_back` builds the real transit from a point to recovery: the chain of nodes,
  straightened where a checked leg can skip nodes, sharp corners flown as checked turning
  manoeuvres (:func:`auvmission.motion.turns.turn_towards`), pieces of at most the expansion distance, the whole
  checked with the heading and the distance flown;
* :meth:`Router.way_from_launch` the transit from the launch to a point (templates).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from .legs import incoming_headings, path_length, split_pieces
from .turns import turn_needed, turn_towards

#: The estimate of the way back is the node distance times this (turns, the connecting leg).
TO_GO_SLACK = 1.1
#: Grid steps (dx, dy) of the directed legs between nodes: 8 neighbours and 8 knight moves.
_STEPS = np.array([(1, 0), (1, 1), (0, 1), (-1, 1), (-1, 0), (-1, -1), (0, -1), (1, -1),
                   (2, 1), (1, 2), (-1, 2), (-2, 1), (-2, -1), (-1, -2), (1, -2), (2, -1)])
#: Nodes tried when joining a point to the grid.
_JOIN_NODES = 12


class Router:
    """The node grid, its checked legs and the distances from ``source`` and to ``goal``."""

    def __init__(self, problem, goal=None, source=None, spacing_m=None):
        self.problem = problem
        self.cons = cons = problem.constraints
        b = problem.bathymetry
        cell = float(b.cell_size)
        self.piece_m = min(float(problem.expansion_m), float(cons.max_leg_length_m))
        self.spacing = float(spacing_m or max(2.0 * cell, 0.5 * self.piece_m))
        x0, y0, x1, y1 = b.bounds
        gx = np.arange(x0 + 0.5 * self.spacing, x1, self.spacing)
        gy = np.arange(y0 + 0.5 * self.spacing, y1, self.spacing)
        xx, yy = np.meshgrid(gx, gy)
        pts = np.column_stack([xx.ravel(), yy.ravel()])
        ok = cons.state_valid(pts)
        self.nodes = pts[ok]
        self.ij = np.rint((self.nodes - [gx[0], gy[0]]) / self.spacing).astype(np.int64)
        self.goal = None if goal is None else np.asarray(goal, dtype=float).reshape(2)
        self.source = None if source is None else np.asarray(source, dtype=float).reshape(2)
        extra = [p for p in (self.source, self.goal) if p is not None]
        self._n_grid = len(self.nodes)
        if extra:
            self.nodes = np.vstack([self.nodes] + [p[None, :] for p in extra])
        self.tree = cKDTree(self.nodes)
        self._graph = self._legs()
        n = len(self.nodes)
        self.source_id = self._n_grid if self.source is not None else None
        self.goal_id = n - 1 if self.goal is not None else None
        self.dist_from = self.dist_to = None
        self._pred_from = self._pred_to = None
        if self.source is not None:
            self.dist_from, self._pred_from = dijkstra(self._graph, indices=self.source_id,
                                                       return_predecessors=True)
        if self.goal is not None:
            self.dist_to, self._pred_to = dijkstra(self._graph.T.tocsr(), indices=self.goal_id,
                                                   return_predecessors=True)

    # ------------------------------------------------------------------ the graph
    def _legs(self):
        """Directed legs between neighbouring nodes (and from/to the launch and recovery
        points, to the nodes within two grid steps) that pass the constraints."""
        n_grid = self._n_grid
        a, b = [np.empty(0, dtype=np.int64)], [np.empty(0, dtype=np.int64)]
        if n_grid:
            # the node at each grid position (-1: none), with a margin of two steps
            ij = self.ij + 2
            grid = np.full(tuple(ij.max(axis=0) + 3), -1, dtype=np.int64)
            grid[ij[:, 0], ij[:, 1]] = np.arange(n_grid)
            nb = grid[ij[:, None, 0] + _STEPS[None, :, 0], ij[:, None, 1] + _STEPS[None, :, 1]]
            k, s = np.nonzero(nb >= 0)  # node by node, each in the order of _STEPS
            a.append(k)
            b.append(nb[k, s])
        for p_id in range(n_grid, len(self.nodes)):
            near = np.asarray(self.tree.query_ball_point(self.nodes[p_id], 2.3 * self.spacing),
                              dtype=np.int64)
            near = near[near < n_grid]
            # each near node both ways, in the order the query gave them
            a.append(np.column_stack([np.full(len(near), p_id), near]).ravel())
            b.append(np.column_stack([near, np.full(len(near), p_id)]).ravel())
        a = np.concatenate(a).astype(np.int64)
        b = np.concatenate(b).astype(np.int64)
        if not len(a):
            return csr_matrix((len(self.nodes), len(self.nodes)))
        ok = self.cons.leg_codes(self.nodes[a], self.nodes[b]) == 0
        w = np.hypot(*(self.nodes[b[ok]] - self.nodes[a[ok]]).T)
        return csr_matrix((w, (a[ok], b[ok])), shape=(len(self.nodes), len(self.nodes)))

    # ------------------------------------------------------------------ estimates
    def _join(self, xy, to_goal: bool, k=_JOIN_NODES):
        """Nodes near ``xy`` with a checked straight leg between them and ``xy`` (towards the
        node for the way back, from it for the way out): (node ids, leg lengths)."""
        xy = np.asarray(xy, dtype=float).reshape(2)
        d, idx = self.tree.query(xy, k=min(k, len(self.nodes)))
        d, idx = np.atleast_1d(d), np.atleast_1d(idx)
        keep = np.isfinite(d)
        d, idx = d[keep], idx[keep]
        if not len(idx):
            return idx, d
        ends = self.nodes[idx]
        if to_goal:
            ok = self.cons.leg_codes(np.broadcast_to(xy, ends.shape), ends) == 0
        else:
            ok = self.cons.leg_codes(ends, np.broadcast_to(xy, ends.shape)) == 0
        ok |= d < 1e-9
        return idx[ok], d[ok]

    def to_go(self, xy) -> np.ndarray:
        """Estimated flyable distance (m) from each point (n, 2) to recovery (inf where no
        checked way is known): the nearest nodes' distance to recovery plus the straight
        distance to them, times :data:`TO_GO_SLACK` (the leg to the node is not checked here:
        :meth:`way_back` checks everything)."""
        return self._estimate(xy, self.dist_to)

    def _estimate(self, xy, dist) -> np.ndarray:
        """Through the nearest nodes: their ``dist`` plus the straight distance to them."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if dist is None or not len(self.nodes):
            return np.full(len(xy), np.inf)
        d, idx = self.tree.query(xy, k=min(4, len(self.nodes)))
        d = d.reshape(len(xy), -1)
        idx = idx.reshape(len(xy), -1)
        tot = np.where(np.isfinite(d), d + dist[np.minimum(idx, len(self.nodes) - 1)],
                       np.inf).min(axis=1)
        return tot * TO_GO_SLACK

    # ------------------------------------------------------------------ transits
    def _chain(self, start_id, pred, toward_root: bool):
        """Node ids from ``start_id`` along the predecessor tree to its root."""
        out = [int(start_id)]
        while pred[out[-1]] >= 0:
            out.append(int(pred[out[-1]]))
        return out if toward_root else out[::-1]

    def _straighten(self, pts):
        """Drop chain points a checked straight leg can skip (greedy, from the start)."""
        out = [pts[0]]
        i = 0
        while i < len(pts) - 1:
            j = len(pts) - 1
            while j > i + 1:
                if np.hypot(*(pts[j] - pts[i])) <= self.cons.max_leg_length_m and \
                        self.cons.leg_codes(pts[i][None, :], pts[j][None, :])[0] == 0:
                    break
                j -= 1
            out.append(pts[j])
            i = j
        return np.asarray(out)

    def _fly(self, pts, heading, along):
        """The corners of ``pts`` made flyable (turning manoeuvres where needed, entered on
        ``heading``), every leg in pieces of at most the expansion; checked with the distance
        flown from ``along``. The waypoints after ``pts[0]``, or None."""
        out = [np.asarray(pts[0], dtype=float)]
        h = np.nan if heading is None else heading
        for q in pts[1:]:
            p = out[-1]
            if np.hypot(*(q - p)) < 1e-9:
                continue
            if turn_needed(self.cons, p, h, q, self.piece_m):
                extra = turn_towards(self.cons, p, h, q, max_piece_m=self.piece_m)
                if extra is None:
                    return None
                out.extend(extra)
            _, p1, _, _ = split_pieces(out[-1][None, :], q[None, :], self.piece_m)
            out.extend(p1)
            h = math.atan2(*(out[-1] - out[-2]))
        path = np.asarray(out)
        if len(path) < 2:
            return path[1:]
        h_in = incoming_headings(path)
        h_in[0] = np.nan if heading is None else heading
        flown = along + np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(path, axis=0).T))[:-1]])
        # the whole way as it is flown, turn arcs included (a finished path's check)
        if (self.cons.leg_codes(path[:-1], path[1:], h_in, along_m=flown, arcs=True) != 0).any():
            return None
        return path[1:]

    def way_back(self, xy, heading=None, along=0.0, budget_left=math.inf):
        """The checked transit from ``xy`` (reached on ``heading`` after ``along`` metres) to the
        recovery point within ``budget_left`` metres: waypoints after ``xy`` (the last is the
        recovery point), or None when none is found."""
        if self.dist_to is None:
            return None
        xy = np.asarray(xy, dtype=float).reshape(2)
        if np.hypot(*(xy - self.goal)) < 1e-9:
            return np.empty((0, 2))
        ids, d = self._join(xy, to_goal=True)
        order = np.argsort(d + self.dist_to[ids]) if len(ids) else []
        for i in order[:4]:
            if not np.isfinite(self.dist_to[ids[i]]):
                break
            chain = self._chain(ids[i], self._pred_to, toward_root=True)
            pts = np.vstack([xy[None, :], self.nodes[chain]])
            flown = self._fly(self._straighten(pts), heading, along)
            if flown is not None and path_length(np.vstack([xy, flown])) <= budget_left + 1e-6:
                return flown
        return None

    def way_from_launch(self, xy, heading_at_end=None):
        """The checked transit from the launch to ``xy`` (waypoints from the launch to ``xy``,
        both included), or None."""
        if self.dist_from is None:
            return None
        xy = np.asarray(xy, dtype=float).reshape(2)
        ids, d = self._join(xy, to_goal=False)
        order = np.argsort(d + self.dist_from[ids]) if len(ids) else []
        for i in order[:4]:
            if not np.isfinite(self.dist_from[ids[i]]):
                break
            chain = self._chain(ids[i], self._pred_from, toward_root=False)
            pts = np.vstack([self.nodes[chain], xy[None, :]])
            flown = self._fly(self._straighten(pts), None, 0.0)
            if flown is not None:
                return np.vstack([pts[:1], flown])
        return None

    def from_launch(self, xy) -> np.ndarray:
        """Estimated flyable distance from the launch to each point (inf where unknown)."""
        return self._estimate(xy, self.dist_from)
