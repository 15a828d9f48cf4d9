"""Cluster-TSP: visit one spatial region of every feature-space cluster (planner ``tsp``).

The method of the paper's "Cluster-TSP" section:

1. Label every valid cell with the Gaussian-mixture cluster of its features (the problem's
   ``FeatureSpace``, 10 clusters by default; ``n_clusters`` fits a mixture of another size on the
   space's sample pool instead).
2. Split each cluster's cells into connected spatial regions (8-connectivity). Regions smaller than
   ``min_region_cells`` are dropped (default: 20 cells or 0.1 % of the valid cells, whichever is
   larger); a cluster with no region that large keeps its largest one so it can still be visited.
3. Pick representative nodes: in each kept region the cell nearest the region's centroid that the
   vehicle may occupy (its *state* constraints), plus ``points_per_region - 1`` random state-valid
   cells of the region. At most ``max_nodes_per_cluster`` nodes per cluster: the largest region,
   the region nearest the start, then regions spread out by farthest-first selection.
4. Solve a set-TSP with OR-Tools routing: the start is the depot, the route is open (a dummy end
   node reached at no cost from every node), every cluster type is one disjunction of all its
   nodes with at most one visited and a penalty for skipping it larger than the whole budget (so
   the solver first visits as many clusters as it can, then shortens the route), arc costs are
   distances in decimetres (rounded up) and a distance dimension caps the route at the budget.
   The first solution is ``PATH_CHEAPEST_ARC``, improved by ``GUIDED_LOCAL_SEARCH`` until the time
   limit (``time_limit_s``, or the termination's time limit when smaller) or the solution limit.
5. Return the route as a path whose legs are split into pieces of at most the expansion distance.
   Arc costs come from legs checked by the motion constraints: a direct leg that fails is replaced
   by a detour through a point offset sideways from its midpoint when one is safe, and forbidden
   otherwise.
6. Turns. The route arrives at each node on the heading of its last piece, and the next leg may
   need a sharper turn than the vehicle's turn rule allows (up to a reversal). Such a turn is
   flown as a manoeuvre (:func:`auvmission.motion.turns.turn_towards`: a polygonal arc of chords the turn check
   accepts, the shorter way round when it is flyable, else the other way), which lengthens the
   leg. The budget accounts for it exactly: after a solve, each arc of the route gets the length
   actually flown on it (its manoeuvre included) as its cost and the route is solved again
   (``turn_solves`` times at most), until the solver's costs are those of the route it returns
   (``result.info["turn_costs_exact"]``); then the solver's objective
   less the penalties of the clusters it skips (``result.info["objective_dm"]``; the penalties
   are ``result.info["penalty_dm"]``) is the path's
   length rounded up per arc, and the distance dimension keeps it within the budget. If the
   costs still disagree when the solves run out and the path overruns the budget, its last
   nodes are dropped (``result.info["budget_trimmed_nodes"]``). The manoeuvres are listed in
   ``result.info["turns"]`` (route leg, where, the turn they replace, the waypoints and the
   length they add).
7. The whole path is then checked again with the headings carried from leg to leg; a node whose
   legs still fail (for instance a turn no manoeuvre can fly over this terrain) is dropped and
   the route solved again (``max_repairs`` times), and as a last resort the path is cut before
   the first failing leg. Every leg that failed is listed in ``result.info["failed_legs"]`` with
   its reason and what was done about it; none is dropped silently, and the returned path is
   flyable.
8. Nodes near the route. A region's node sits near its centroid, which on a large site may lie
   far beyond the budget even where the region's cells come close to the route (and the solver
   only counts the clusters of the nodes it targets, not those the legs pass over). So when the
   path misses clusters, the state-valid cells of each missed cluster nearest the route's nodes
   and the middles of its arcs are added as nodes (their arcs checked like the others) and the
   route solved again, steps 4-7 included (``extend_rounds`` times at most,
   ``result.info["extend_rounds"]``). A round is kept only when its path passes over more
   clusters, or as many on a shorter path; otherwise the previous route is returned.
   ``result.info["nodes_xy"]`` lists the regions' nodes first
   (``result.info["n_region_nodes"]``), then the added ones.

Steps 1 to 3 pass over every cell of the raster; what they derive from the problem alone (the
space's labels, the state-valid cells, each cluster's regions) is computed by the first plan on a
problem and kept with it, so the restarts of a multistart and later plans reuse it (a mixture of
another size, ``n_clusters``, is fitted and labelled again every time).

The cluster of the start cell counts as visited. ``result.info["clusters_visited"]`` lists the
clusters whose cells the returned path passes over (sampled along the legs at the problem's
sample spacing, as M_C counts them), and ``result.info["unreached_clusters"]`` the others, with the
cause of each in ``result.info["unreached_reasons"]`` ("budget", "no_region", "no_valid_point",
"no_flyable_leg").

Geometric features give clusters that are spatially noisy (many small scattered regions, the
paper's warning: it uses encoded features only for this method). The planner still runs on them
and says so in ``result.info["note"]``.

Determinism: with a fixed seed the nodes are always the same. The routing search is single-threaded
and deterministic for a given sequence of solutions, so when the *solution limit* (``solution_limit``,
default the termination's ``max_iterations``: one iteration is one solution the search accepts)
stops the search the result is reproducible; when the *time limit* stops it the route may differ
from run to run, depending on the machine's speed.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ..core.errors import InputError, PlanningError
from ..motion.legs import angle_diff, split_pieces
from .base import Checks, Param, Planner, PlanResult, Status, register
from .start import choose_start
from ..motion.turns import pieces_valid, turn_needed, turn_towards

GEOMETRIC_NOTE = (
    "clusters of geometric features are spatially noisy (many small scattered regions); the paper "
    "uses encoded features for Cluster-TSP, so expect noisier regions and a less compact route"
)

#: Sideways offsets (fractions of the leg length) tried for a detour around a failing leg.
DETOUR_FRACTIONS = (0.25, -0.25, 0.5, -0.5)
#: Most candidate nodes (clusters x ``max_nodes_per_cluster``): every pair of them is an arc
#: checked in pieces and held in the solver's matrices, so memory grows with their square
#: (500 nodes: 250 000 arcs, several hundred MB with the pieces of their checks; the default
#: 10 clusters x 8 nodes is 80).
MAX_NODES = 500
_LABEL_CHUNK = 200_000
#: Cell centres checked against the state constraints at once (a few MB of temporaries: one
#: check over every cell of a large raster spends most of its time allocating them).
_STATE_CHUNK = 65_536


@register
class ClusterTSPPlanner(Planner):
    """Set-TSP over representative points of the feature-space clusters' spatial regions."""

    name = "tsp"
    # judged on cluster coverage (M_C), its goal, not on the reward
    checks = Checks(iterations=50, field_iterations=40, beats_transects_on="m_c")
    #: Solutions the routing search accepts per start by default (one iteration is one
    #: solution). Measured: in every solve recorded (Duxbury and a 2 m site of 1700 x 1500
    #: cells, seeds 1-3) the best route was among the first 7 solutions, and a limit of 200 gave
    #: the same waypoints as 10 000 in all six cases, in 0.8 s instead of 3.7-8.9 s per plan on
    #: Duxbury and 1.2-3.6 s instead of 20-101 s on the 2 m site; 500 keeps a margin.
    default_iterations = 500
    parameters = {
        "n_clusters": Param(None, "mixture clusters; default the feature space's own (10 by "
                                  "default)", int, low=2, high=100, optional=True),
        "min_region_cells": Param(None, "drop spatial regions smaller than this many cells; "
                                        "default max(20, 0.1 % of the valid cells)", int, low=1,
                                  optional=True),
        "max_nodes_per_cluster": Param(8, "most candidate nodes per cluster type", int, low=1,
                                       high=MAX_NODES),
        "points_per_region": Param(1, "nodes per region: the state-valid cell nearest the "
                                      "centroid, then random state-valid cells", int, low=1,
                                   high=MAX_NODES),
        "time_limit_s": Param(30.0, "routing search time limit in seconds (the termination's "
                                    "time limit applies when smaller)", float, low=0.0,
                              low_open=True),
        "solution_limit": Param(None, "stop the routing search after this many solutions; "
                                      "default the termination's iteration limit", int, low=1,
                                optional=True),
        "max_repairs": Param(3, "times a node whose legs fail the motion check is dropped and "
                                "the route solved again", int, low=0, high=100),
        "turn_solves": Param(6, "times the route is solved again with the length its turning "
                                "manoeuvres add in the costs of its arcs", int, low=0, high=100),
        "extend_rounds": Param(2, "times the node set is extended with the cells of missed "
                                  "clusters nearest the route and the route solved again", int,
                               low=0, high=10),
    }

    def _plan(self, problem, stop, rng) -> PlanResult:
        k = self.params["n_clusters"] or int(problem.space.n_clusters_)
        per = self.params["max_nodes_per_cluster"]
        if k * per > MAX_NODES:
            # checked before the cells are labelled: the arcs grow with the nodes' square
            raise InputError(
                f"tsp: {k} clusters x {per} nodes per cluster make {k * per} candidate nodes, "
                f"more than the {MAX_NODES} whose arcs (every pair) can be checked and solved; "
                f"give --param max_nodes_per_cluster={max(MAX_NODES // k, 1)} or fewer clusters")
        return _TSPRun(self, problem, stop, rng).run()

class _TSPRun:
    """The state of one Cluster-TSP plan: labels, nodes, arc lengths, the rounds of solves."""

    def __init__(self, planner, problem, stop, rng):
        self.p = p = planner.params
        self.problem, self.stop, self.rng = problem, stop, rng
        self.cons = cons = problem.constraints
        bathy = problem.bathymetry
        cache = _cache(problem)
        self.labels, self.n_clusters, self.regions = _labels(p, problem, rng, cache)
        valid = self.labels >= 0
        min_cells = p["min_region_cells"]
        if min_cells is None:
            min_cells = max(20, int(math.ceil(0.001 * int(np.count_nonzero(valid)))))
        self.min_cells = min_cells
        # State-valid cell centres (one vectorised check over the labelled cells).
        self.state_ok = _state_ok(problem, valid, cache)
        if problem.start is not None:
            start = np.asarray(problem.start, dtype=float).reshape(2)
        else:
            start = np.asarray(choose_start(problem, rng), dtype=float).reshape(2)
        self.start = start
        sr, sc = bathy.cell_index(start[:1], start[1:])
        start_rc = np.array([float(sr[0]), float(sc[0])])
        self.start_cluster = int(self.labels[sr[0], sc[0]]) if sr[0] >= 0 else -1
        self.nodes_xy, self.nodes_cl, self.reasons, self.regions_info = _nodes(
            p, problem, self.regions, self.state_ok, self.n_clusters, min_cells, start_rc,
            self.start_cluster, rng)
        self.piece_m = min(float(problem.expansion_m), float(cons.max_leg_length_m))
        # with a recovery point the route ends there: node 1, in no cluster
        self.end_node = None
        if getattr(problem, "recover", None) is not None:
            self.end_node = 1
            self.nodes_xy = np.vstack([problem.recover[None, :], self.nodes_xy])
            self.nodes_cl = np.concatenate([[-1], self.nodes_cl]).astype(np.int64)
        self.pts = (np.vstack([start[None, :], self.nodes_xy]) if len(self.nodes_xy)
                    else start[None, :])
        self.length_m, self.via = _arc_matrix(cons, self.pts, self.piece_m)
        # Turning manoeuvres make a route leg longer than its arc: after each solve the route's
        # arcs get the length flown (manoeuvre at the start included) and the route is solved
        # again until the solver's costs are those of the route it returns.
        self.extra_m = np.zeros_like(self.length_m)
        self.budget_dm = int(math.floor(problem.budget_m * 10.0))
        self.sol_limit = p["solution_limit"] if p["solution_limit"] is not None \
            else stop.max_iterations
        self.banned = set()
        self.failed_legs = []
        self.n_solutions = 0
        self.solver_status = None
        self.time_limits = []
        self.repairs = 0
        self.n_region_nodes = int(len(self.nodes_xy))

    # ------------------------------------------------------------------ rounds
    def run(self) -> PlanResult:
        kept, extensions = None, 0
        while True:  # one round per node set (extended with cells near the route)
            rnd = self._solve_round()
            if kept is not None and rnd["score"] <= kept["score"]:
                break  # the larger node set found nothing better: keep the previous route
            kept = rnd
            if extensions == self.p["extend_rounds"] or not self._extend(kept):
                break
            extensions += 1
        return self._result(kept, extensions)

    def _solve_round(self) -> dict:
        """Solve, repair failing nodes and refine the turn costs until the solver's costs are
        those of the route it returns (steps 4 to 7 of the module notes)."""
        p, cons, stop = self.p, self.cons, self.stop
        refinements, exact, round_objs = 0, False, []
        while True:
            time_limit = float(p["time_limit_s"])
            if stop.time_limit_s is not None:  # what is left of the termination's time
                time_limit = min(time_limit, max(stop.time_limit_s - stop.elapsed_s, 0.05))
            self.time_limits.append(time_limit)
            arc_m = self.length_m + self.extra_m
            route, n_sol, objs, self.solver_status = _solve(
                arc_m, self.nodes_cl, self.banned, self.budget_dm, time_limit, self.sol_limit,
                self.end_node)
            self.n_solutions += n_sol
            round_objs.extend(objs)
            # the solver's objective less the penalties of the clusters it skips
            route_dm = int(sum(_dm(arc_m[a, b]) for a, b in zip(route[:-1], route[1:])))
            path, leg_of_wp, flown_m, arrive_h, turns = _route_path(
                cons, self.pts, route, self.via, self.piece_m)
            ok, fails = cons.path_valid(path)
            if not ok:
                last = self.repairs >= p["max_repairs"]
                self._record_failures(route, leg_of_wp, fails, last)
                if last:
                    cut = int(fails[0][0])  # keep the waypoints before the first failing leg
                    path = path[:cut + 1]
                    route = route[:int(leg_of_wp[cut]) + 1]
                    leg_of_wp = leg_of_wp[:cut]
                    turns = [t for t in turns if t["leg"] < len(route) - 1]
                    break
                # Drop the node each failing route leg flies to and solve again; the recovery
                # point is never dropped (the route must end there, and OR-Tools has no
                # disjunction for an end depot): the node the leg comes from is.
                for leg in sorted({int(leg_of_wp[i]) for i, _ in fails}):
                    node = int(route[leg + 1])
                    if self.end_node is not None and node == self.end_node:
                        node = int(route[leg])
                        if node == 0:
                            why = next(r for i, r in fails if int(leg_of_wp[i]) == leg)
                            raise PlanningError(
                                f"tsp: the leg from the launch to the recovery point fails the "
                                f"vehicle's checks ({why}) and no other route reaches it; move "
                                "the recovery point or the launch")
                    self.banned.add(node)
                self.repairs += 1
                continue
            a_idx, b_idx = np.asarray(route[:-1], dtype=int), np.asarray(route[1:], dtype=int)
            exact = bool(np.array_equal(_dm(flown_m), _dm(arc_m[a_idx, b_idx])))
            if exact or refinements == p["turn_solves"] or stop.timed_out():
                break
            self.extra_m[a_idx, b_idx] = flown_m - self.length_m[a_idx, b_idx]
            refinements += 1
        # A route whose manoeuvres still overrun the budget loses its last nodes (before the
        # recovery point, which it keeps).
        path, route, leg_of_wp, trimmed = _trim_to_budget(path, route, leg_of_wp,
                                                          self.problem.budget_m,
                                                          self.cons, self.pts, self.via,
                                                          self.piece_m, self.end_node)
        turns = [t for t in turns if t["leg"] < len(route) - 1]
        visited = _clusters_on_path(self.problem, self.labels, path)
        return {"score": (len(visited), -_length(path)), "visited": visited, "path": path,
                "route": route, "leg_of_wp": leg_of_wp, "turns": turns, "arrive_h": arrive_h,
                "trimmed": trimmed, "exact": exact, "refinements": refinements,
                "objective": route_dm if round_objs else None,
                "penalty": round_objs[-1] - route_dm if round_objs else None,
                "solver_status": self.solver_status}

    def _record_failures(self, route, leg_of_wp, fails, last):
        for i, reason in fails:
            self.failed_legs.append(_fail_entry(self.pts, route, int(leg_of_wp[i]), reason,
                                                "truncated" if last else "dropped_node"))

    def _extend(self, kept) -> bool:
        """Add, for each cluster the route misses, its state-valid cells nearest the route's
        nodes and the middles of its arcs (step 8); False when there is nothing to add."""
        missing = [k for k in range(self.n_clusters) if k not in kept["visited"]
                   and k not in self.reasons and k != self.start_cluster]
        if (not missing or self.stop.timed_out()
                or _length(kept["path"]) >= self.problem.budget_m):
            return False
        pts = self.pts
        r_xy = pts[np.asarray(kept["route"], dtype=int)]
        anchors = np.vstack([r_xy, (r_xy[:-1] + r_xy[1:]) / 2]) if len(r_xy) > 1 else r_xy
        new_xy, new_cl = _cells_near(self.problem, self.regions, self.state_ok, missing,
                                     anchors, pts)
        if not len(new_xy):
            return False
        n_old = len(pts)
        self.pts = np.vstack([pts, new_xy])
        self.nodes_xy = self.pts[1:]
        self.nodes_cl = np.concatenate([self.nodes_cl, new_cl])
        l_new, v_new = _arc_matrix(self.cons, self.pts, self.piece_m, new_from=n_old)
        l_new[:n_old, :n_old] = self.length_m
        v_new[:n_old, :n_old] = self.via
        self.length_m, self.via = l_new, v_new
        e_new = np.zeros_like(self.length_m)
        e_new[:n_old, :n_old] = self.extra_m
        self.extra_m = e_new
        return True

    # ------------------------------------------------------------------ the result
    def _result(self, kept, extensions) -> PlanResult:
        path, route, pts = kept["path"], kept["route"], self.pts
        # Legs that were flown through a detour: report the direct leg's reason.
        for leg, (a, b) in enumerate(zip(route[:-1], route[1:])):
            if np.isfinite(self.via[a, b]).all():
                h = kept["arrive_h"][leg]
                heading = float(h) if np.isfinite(h) else None
                reason = _direct_reason(self.cons, pts[a], pts[b], self.piece_m, heading)
                self.failed_legs.append({
                    "leg": leg, "from": pts[a].round(2).tolist(), "to": pts[b].round(2).tolist(),
                    "reason": reason, "action": "detour",
                    "via": self.via[a, b].round(2).tolist()})
        visited = _clusters_on_path(self.problem, self.labels, path)
        targeted = sorted({int(self.nodes_cl[n - 1]) for n in route[1:]} - {-1})
        unreached = [k for k in range(self.n_clusters) if k not in visited]
        turns = kept["turns"]
        info = {
            "n_clusters": self.n_clusters,
            "clusters_visited": visited,
            "clusters_targeted": targeted,
            "unreached_clusters": unreached,
            "unreached_reasons": self._unreached_reasons(unreached),
            "start_cluster": self.start_cluster,
            "start": self.start.round(3).tolist(),
            "failed_legs": self.failed_legs,
            "dropped_nodes": sorted(self.banned),
            "n_nodes": int(len(self.nodes_xy)),
            "n_region_nodes": self.n_region_nodes,
            "extend_rounds": extensions,
            "nodes_xy": self.nodes_xy.round(3).tolist(),
            "nodes_cluster": [int(k) for k in self.nodes_cl],
            "route_nodes": [int(n) for n in route],
            "regions": self.regions_info,
            "min_region_cells": int(self.min_cells),
            "time_limit_s": self.time_limits[0],
            "solves": len(self.time_limits),
            "solution_limit": self.sol_limit,
            "solver_status": kept["solver_status"],
            "objective_dm": kept["objective"],
            "penalty_dm": kept["penalty"],
            "turns": turns,
            "turn_extra_m": round(float(sum(t["extra_m"] for t in turns)), 3),
            "turn_solves": kept["refinements"],
            "turn_costs_exact": kept["exact"],
            "budget_trimmed_nodes": kept["trimmed"],
        }
        if getattr(self.problem.features, "kind", None) == "geometric":
            info["note"] = GEOMETRIC_NOTE
        reward = len(visited) / self.n_clusters if self.n_clusters else 0.0
        status = Status.EXACT_SOLUTION if not unreached else Status.APPROXIMATE_SOLUTION
        kinds = None
        if self.end_node is not None and len(route) >= 2 and route[-1] == self.end_node:
            last = len(route) - 2  # the route's last leg, to the recovery point, is a transit
            kinds = ["transit" if k == last else "survey" for k in kept["leg_of_wp"]]
        return PlanResult(path=path, status=status, iterations=self.n_solutions, reward=reward,
                          rewards=[reward], info=info, leg_kinds=kinds)

    def _unreached_reasons(self, unreached) -> dict:
        """Why each unreached cluster was not visited ("no_region", "no_valid_point",
        "no_flyable_leg": no chain of safe legs leads from the start to any of its nodes;
        "budget": one does, but not within the budget together with the rest)."""
        out = {}
        if not unreached:
            return out
        reach_m = _reach_from_start(self.length_m, self.banned)
        for k in unreached:
            if k in self.reasons:
                out[k] = self.reasons[k]
                continue
            cand = np.flatnonzero(self.nodes_cl == k) + 1
            best = reach_m[cand].min() if cand.size else np.inf
            out[k] = "budget" if np.isfinite(best) else "no_flyable_leg"
        return out


# ---------------------------------------------------------------------- clusters and nodes
class _Cache:
    """What the plans on one problem derive from its cells alone: the cluster labels, the
    state-valid cell centres and the clusters' regions (each a pass over every cell of the
    raster), computed by the first plan and shared by the restarts of a multistart and any later
    plan on the problem. Each entry keeps what it was computed from and is computed again when
    that is no longer the problem's. Pickled empty: a problem sent to a worker travels light."""

    def __init__(self):
        self.entries = {}

    def __reduce__(self):
        return (_Cache, ())

    def get(self, name, key, build):
        got = self.entries.get(name)
        if got is not None and len(got[0]) == len(key) and all(
                a is b or (type(a) in (int, float) and a == b) for a, b in zip(got[0], key)):
            return got[1]
        value = build()
        self.entries[name] = (key, value)
        return value


def _cache(problem):
    """The problem's :class:`_Cache` (a fresh one, kept nowhere, for a problem without a
    ``__dict__``)."""
    d = getattr(problem, "__dict__", None)
    if d is None:
        return _Cache()
    got = d.get("_tsp_cache")
    if not isinstance(got, _Cache):
        got = d["_tsp_cache"] = _Cache()
    return got


def _frozen(a):
    a.flags.writeable = False  # shared by the plans on the problem: never written
    return a


def _labels(params, problem, rng, cache=None):
    """Mixture label of every valid cell (-1 elsewhere), the number of clusters and the
    clusters' regions (:func:`_cluster_regions`). The space's own labels are kept in ``cache``;
    a mixture of another size (fitted with a seed drawn from ``rng``) is fitted every time."""
    space = problem.space
    k = params["n_clusters"]
    if k is None or k == space.n_clusters_:
        def build():
            labels = _frozen(np.asarray(space.cluster_raster(problem.features)))
            n = int(space.n_clusters_)
            return labels, n, _cluster_regions(labels, n)

        cache = cache if cache is not None else _Cache()
        return cache.get("labels", (problem.features, space, getattr(space, "gmm_", None),
                                    int(space.n_clusters_)), build)
    from sklearn.mixture import GaussianMixture

    gmm = GaussianMixture(n_components=int(k), covariance_type="full", reg_covar=1e-6,
                          max_iter=200, random_state=int(rng.integers(2**31 - 1)))
    gmm.fit(space.pool_w_)
    feats = problem.features
    data = np.asarray(feats.data)
    flat = data.reshape(data.shape[0], -1)
    out = np.full(flat.shape[1], -1, dtype=np.int16)
    idx = np.flatnonzero(np.asarray(feats.valid).ravel())
    for s in range(0, idx.size, _LABEL_CHUNK):
        sel = idx[s:s + _LABEL_CHUNK]
        out[sel] = gmm.predict(space.transform(flat[:, sel].T.astype(np.float64)))
    labels = _frozen(out.reshape(data.shape[1:]))
    return labels, int(k), _cluster_regions(labels, int(k))


def _state_ok(problem, valid, cache=None):
    """(rows, cols) bool: the ``valid`` cells whose centres are state-valid (the constraints'
    ``state_valid``, checked in chunks of :data:`_STATE_CHUNK` centres), kept in ``cache``."""
    cons = problem.constraints

    def build():
        bathy = problem.bathymetry
        out = np.zeros(valid.shape, dtype=bool)
        flat = out.ravel()
        idx = np.flatnonzero(valid)
        for s in range(0, idx.size, _STATE_CHUNK):
            sel = idx[s:s + _STATE_CHUNK]
            x, y = bathy.rc_to_xy(*np.divmod(sel, valid.shape[1]))
            flat[sel] = cons.state_valid(np.column_stack([x, y]))
        return _frozen(valid.copy()), _frozen(out)

    cache = cache if cache is not None else _Cache()
    key = (problem.bathymetry, cons, float(cons.radius(None)))
    got = cache.get("state_ok", key, build)
    if not np.array_equal(got[0], valid):  # labelled elsewhere than before
        cache.entries.pop("state_ok", None)
        got = cache.get("state_ok", key, build)
    return got[1]


class _Regions:
    """The spatial regions (8-connected) of one cluster's cells: ``n`` regions, their ``sizes``
    and centroids ``cent`` (row, col), and ``cells``, the flat indices of the cluster's cells
    grouped by region (region ``i`` is ``cells[offsets[i]:offsets[i + 1]]``, in row-major
    order within it)."""

    def __init__(self, n, sizes, cent, cells, offsets):
        self.n, self.sizes, self.cent = n, sizes, cent
        self.cells, self.offsets = cells, offsets

    def region(self, i):
        return self.cells[self.offsets[i]:self.offsets[i + 1]]


def _cluster_regions(labels, n_clusters):
    """The regions of each cluster: ``{"shape": (rows, cols), k: _Regions, or None for a
    cluster without cells}``."""
    structure = np.ones((3, 3), dtype=bool)
    small = labels.size < 2**31
    out = {"shape": labels.shape}
    cols = labels.shape[1]
    for k in range(n_clusters):
        mask = labels == k
        cells = np.flatnonzero(mask)
        if cells.size == 0:
            out[k] = None
            continue
        lab, n = ndimage.label(mask, structure=structure)
        lid = lab.ravel()[cells]
        del lab
        sizes = np.bincount(lid, minlength=n + 1)[1:]
        r, c = np.divmod(cells, cols)
        # summed in row-major order, as over the cells of the labelled raster
        cent = np.column_stack([np.bincount(lid, weights=r, minlength=n + 1)[1:],
                                np.bincount(lid, weights=c, minlength=n + 1)[1:]])
        cent /= np.maximum(sizes, 1)[:, None]
        order = np.argsort(lid, kind="stable")
        grouped = cells[order].astype(np.int32) if small else cells[order]
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        out[k] = _Regions(int(n), _frozen(sizes), _frozen(cent), _frozen(grouped),
                          _frozen(offsets))
    return out


def _nodes(p, problem, regions, state_ok, n_clusters, min_cells, start_rc, start_cluster, rng):
    """The candidate nodes of every cluster's regions (steps 2 and 3 of the module notes)."""
    per_region = int(p["points_per_region"])
    n_regions_max = max(1, int(math.ceil(p["max_nodes_per_cluster"] / per_region)))
    ok_flat = state_ok.ravel()
    cols = regions["shape"][1]
    xy_all, cl_all, reasons, info = [], [], {}, {}
    for k in range(n_clusters):
        reg = regions[k]
        if reg is None:
            reasons[k] = "no_region"
            info[k] = {"cells": 0, "regions": 0, "kept": 0, "nodes": 0}
            continue
        n, sizes, cent = reg.n, reg.sizes, reg.cent
        n_ok = np.add.reduceat(ok_flat[reg.cells].astype(np.int64), reg.offsets[:-1])
        keep = (sizes >= min_cells) & (n_ok > 0)
        if not keep.any():
            if n_ok.max() == 0:
                reasons[k] = "no_valid_point"
                info[k] = {"cells": int(reg.cells.size), "regions": int(n), "kept": 0,
                           "nodes": 0}
                continue
            keep = np.zeros(n, dtype=bool)
            keep[np.argmax(np.where(n_ok > 0, sizes, -1))] = True  # largest usable region
        info[k] = {"cells": int(reg.cells.size), "regions": int(n), "kept": int(keep.sum())}
        if k == start_cluster:
            info[k]["nodes"] = 0  # visited at the start
            continue
        ids = np.flatnonzero(keep)
        chosen = _select_regions(ids, sizes, cent, start_rc, n_regions_max)
        count = 0
        for rid in chosen:
            cells = reg.region(rid)
            rs, cs = np.divmod(cells[ok_flat[cells]].astype(np.int64), cols)
            d2 = (rs - cent[rid, 0]) ** 2 + (cs - cent[rid, 1]) ** 2
            pick = [int(np.argmin(d2))]
            if per_region > 1 and rs.size > 1:
                others = np.setdiff1d(np.arange(rs.size), pick)
                extra = rng.choice(others, size=min(per_region - 1, others.size), replace=False)
                pick.extend(int(i) for i in np.sort(extra))
            for i in pick:
                if count >= p["max_nodes_per_cluster"]:
                    break
                x, y = problem.bathymetry.rc_to_xy(rs[i], cs[i])
                xy_all.append((float(x), float(y)))
                cl_all.append(k)
                count += 1
        info[k]["nodes"] = count
    nodes_xy = np.asarray(xy_all, dtype=float).reshape(-1, 2)
    return nodes_xy, np.asarray(cl_all, dtype=np.int64), reasons, info


# ---------------------------------------------------------------------- helpers
def _cells_near(problem, regions, state_ok, clusters, anchors, existing):
    """For each cluster in ``clusters``, its state-valid cells nearest each anchor point (one per
    anchor, duplicates and cells already in ``existing`` left out).

    Returns (xy (m, 2), cluster (m,))."""
    bathy = problem.bathymetry
    ok_flat = state_ok.ravel()
    cols = regions["shape"][1]
    xy, cl = [], []
    for k in clusters:
        reg = regions[k]
        if reg is None:
            continue
        flat = np.sort(reg.cells[ok_flat[reg.cells]]).astype(np.int64)  # row-major
        if flat.size == 0:
            continue
        x, y = bathy.rc_to_xy(*np.divmod(flat, cols))
        cells = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
        idx = np.unique([int(np.argmin(np.hypot(*(cells - a).T))) for a in anchors])
        cand = cells[idx]
        dup = np.array([np.min(np.hypot(*(existing - q).T)) < 1e-6 for q in cand], dtype=bool)
        cand = cand[~dup]
        xy.append(cand)
        cl.extend([int(k)] * len(cand))
    if not xy:
        return np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    return np.vstack(xy), np.asarray(cl, dtype=np.int64)


def _select_regions(ids, sizes, cent, start_rc, m):
    """Up to ``m`` region ids (0-based): the largest, the one nearest the start, then spread out
    (farthest-first on centroids, mildly favouring large regions)."""
    order = ids[np.argsort(-sizes[ids], kind="stable")]
    if len(order) <= m:
        return [int(i) for i in order]
    chosen = [int(order[0])]
    near = int(ids[np.argmin(np.hypot(*(cent[ids] - start_rc).T))])
    if near not in chosen and m > 1:
        chosen.append(near)
    weight = (sizes[ids] / sizes[ids].max()) ** 0.25
    dmin = np.min(np.hypot(cent[ids][:, None, 0] - cent[chosen][None, :, 0],
                           cent[ids][:, None, 1] - cent[chosen][None, :, 1]), axis=1)
    while len(chosen) < m:
        j = int(np.argmax(dmin * weight))
        if dmin[j] <= 0:
            break
        chosen.append(int(ids[j]))
        dmin = np.minimum(dmin, np.hypot(*(cent[ids] - cent[ids[j]]).T))
    return chosen


def _arc_matrix(cons, pts, piece_m, new_from=None):
    """Flyable length (m) of every arc i -> j (inf when none is found) and the detour point of
    arcs that are not flown directly (NaN for direct ones); the constraints count why direct arcs
    failed.
    With ``new_from`` only the arcs to or from the points from that index on are computed (the
    others are left inf / NaN)."""
    n = len(pts)
    ii, jj = np.nonzero(~np.eye(n, dtype=bool))
    if new_from is not None:
        sel = (ii >= new_from) | (jj >= new_from)
        ii, jj = ii[sel], jj[sel]
    a, b = pts[ii], pts[jj]
    direct = np.hypot(*(b - a).T)
    ok, codes = pieces_valid(cons, a, b, piece_m, return_codes=True)
    cons.count(codes)  # direct legs between nodes that failed
    length = np.full((n, n), np.inf)
    length[np.arange(n), np.arange(n)] = 0.0
    length[ii[ok], jj[ok]] = direct[ok]
    via = np.full((n, n, 2), np.nan)
    bad = np.flatnonzero(~ok)
    if bad.size:
        d = b[bad] - a[bad]
        normal = np.column_stack([-d[:, 1], d[:, 0]])
        mid = (a[bad] + b[bad]) / 2
        best = np.full(bad.size, np.inf)
        best_m = np.full((bad.size, 2), np.nan)
        for f in DETOUR_FRACTIONS:
            m = mid + f * normal
            s_ok = cons.state_valid(m)
            first = pieces_valid(cons, a[bad], m, piece_m)
            h = np.arctan2(m[:, 0] - a[bad][:, 0], m[:, 1] - a[bad][:, 1])
            second = pieces_valid(cons, m, b[bad], piece_m, heading_in=h)
            good = s_ok & first & second
            cost = np.hypot(*(m - a[bad]).T) + np.hypot(*(b[bad] - m).T)
            better = good & (cost < best)
            best[better] = cost[better]
            best_m[better] = m[better]
        found = np.isfinite(best)
        length[ii[bad[found]], jj[bad[found]]] = best[found]
        via[ii[bad[found]], jj[bad[found]]] = best_m[found]
    return length, via


def _reach_from_start(length_m, banned):
    """Shortest flyable distance (m) from the start (node 0) to every node over the safe arcs."""
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import dijkstra

    w = np.where(np.isfinite(length_m), length_m, 0.0)  # zero = no arc
    for b in banned:
        w[:, b] = 0.0
        w[b, :] = 0.0
    return dijkstra(csr_matrix(w), directed=True, indices=0)


def _solve(length_m, nodes_cl, banned, budget_dm, time_limit_s, solution_limit, end_node=None):
    """Set-TSP from node 0 over nodes 1..n (one disjunction per cluster type; nodes of cluster
    -1 are in none): open (a dummy end reached at no cost from every node) or, with
    ``end_node``, ending there (OR-Tools' fixed end depot; its last arc counts)."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    n = length_m.shape[0]  # depot + candidate nodes
    # What goes into OR-Tools is checked first: a bad index there is a CHECK failure that
    # aborts the process (SIGABRT), which nothing in Python can catch.
    if end_node is not None and not 0 < int(end_node) < n:
        raise PlanningError(f"tsp: the recovery node {end_node} is not one of the {n - 1} nodes")
    if end_node is not None and int(end_node) in banned:
        raise PlanningError("tsp: the recovery point was dropped from the route; no route ends "
                            "there (move the recovery point)")
    if len(nodes_cl) != n - 1 or any(not 0 < int(b) < n for b in banned):
        raise PlanningError(f"tsp: {len(nodes_cl)} node clusters or a dropped node outside the "
                            f"{n - 1} nodes")
    size = n if end_node is not None else n + 1
    end = end_node if end_node is not None else n
    big = budget_dm + 1  # infeasible within the distance dimension
    cost = np.full((size, size), big, dtype=np.int64)
    dm = _dm(np.where(np.isfinite(length_m), length_m, 0.0))
    cost[:n, :n] = np.where(np.isfinite(length_m) & (dm <= budget_dm), dm, big)
    for b in banned:
        cost[:, b] = big
        cost[b, :] = big
    if end_node is None:
        cost[:, end] = 0  # the route ends anywhere
        cost[end, :] = 0
    cost[:, 0] = big  # never back to the start
    np.fill_diagonal(cost, 0)

    manager = pywrapcp.RoutingIndexManager(size, 1, [0], [end])
    routing = pywrapcp.RoutingModel(manager)

    def index(node):
        """The routing index of a node that may be skipped (never the start or the end)."""
        i = int(manager.NodeToIndex(int(node)))
        if node in (0, end) or i < 0:
            raise PlanningError(f"tsp: node {node} (the start or the end of the route) cannot be "
                                "optional")
        return i

    transit = routing.RegisterTransitMatrix(cost.tolist())  # indexed by node, no Python callback
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    routing.AddDimension(transit, 0, budget_dm, True, "distance")
    penalty = 2 * budget_dm + 1  # skipping a cluster costs more than any route within budget
    for k in np.unique(nodes_cl[nodes_cl >= 0]):
        members = [int(i) + 1 for i in np.flatnonzero(nodes_cl == k) if int(i) + 1 not in banned]
        if end_node is not None and int(end_node) in members:
            # the route ends there: that cluster is always visited, its other nodes are optional
            for m in members:
                if m != int(end_node):
                    routing.AddDisjunction([index(m)], 0, 1)
            continue
        if members:
            routing.AddDisjunction([index(m) for m in members], penalty, 1)
    for b in banned:  # a banned node may still be skipped without a penalty
        routing.AddDisjunction([index(b)], 0, 1)

    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(int(time_limit_s * 1000), 1))
    if solution_limit is not None:
        params.solution_limit = int(solution_limit)
    params.log_search = False
    solution = routing.SolveWithParameters(params)
    status = int(routing.status())
    # the solutions the search accepted (as a solution callback counts them) and the objective
    # of the best, the one returned (no callback into Python on every solution)
    n_sol = int(routing.solver().Solutions())
    objs = [int(solution.ObjectiveValue())] if solution is not None else []
    route = [0]
    if solution is not None:
        index = solution.Value(routing.NextVar(routing.Start(0)))
        while not routing.IsEnd(index):
            route.append(manager.IndexToNode(index))
            index = solution.Value(routing.NextVar(index))
        if end_node is not None:
            route.append(int(end_node))
    return route, n_sol, objs, status


def _route_path(cons, pts, route, via, piece_m):
    """Waypoints of a route: each leg through its detour point, a turning manoeuvre
    (:func:`turns.turn_towards`) where a stop needs a sharper turn than the motion checks allow,
    every straight leg split into pieces.

    Returns (path (m, 2), the route leg of each path leg (m - 1,), the length flown on each route
    leg, the heading on arriving at each route leg's start (NaN at the start), the manoeuvres).
    A stop where no manoeuvre works keeps its direct leg, which the path check then reports."""
    wps = [pts[route[0]][None, :]]
    leg_of = []
    arrive = np.full(max(len(route) - 1, 0), np.nan)
    manoeuvres = []
    heading = np.nan
    for leg, (a, b) in enumerate(zip(route[:-1], route[1:])):
        arrive[leg] = heading
        stops = [pts[a]]
        if np.isfinite(via[a, b]).all():
            stops.append(via[a, b])
        stops.append(pts[b])
        for s0, s1 in zip(stops[:-1], stops[1:]):
            legs = [s0]
            if turn_needed(cons, s0, heading, s1, piece_m):
                extra = turn_towards(cons, s0, heading, s1, max_piece_m=piece_m)
                if extra is not None and len(extra):
                    legs.extend(extra)
                    added = _length(np.vstack([s0, extra, s1])) - float(np.hypot(*(s1 - s0)))
                    turn = float(angle_diff(math.atan2(*(s1 - s0)), heading))
                    manoeuvres.append({
                        "leg": leg, "at": s0.round(2).tolist(),
                        "turn_deg": round(math.degrees(turn), 2),
                        "waypoints": int(len(extra)), "extra_m": round(added, 3),
                    })
            for q in legs[1:]:
                wps.append(q[None, :])
                leg_of.append(leg)
            _, p1, _, _ = split_pieces(np.asarray(legs[-1])[None, :], s1[None, :], piece_m)
            wps.append(p1)
            leg_of.extend([leg] * len(p1))
            prev = np.vstack([np.asarray(legs[-1])[None, :], p1])[-2]
            heading = math.atan2(*(s1 - prev))
    path = np.vstack(wps)
    leg_of = np.asarray(leg_of, dtype=np.int64)
    flown = np.bincount(leg_of, weights=np.hypot(*np.diff(path, axis=0).T),
                        minlength=len(arrive)) if len(leg_of) else np.zeros(len(arrive))
    return path, leg_of, flown, arrive, manoeuvres


def _trim_to_budget(path, route, leg_of_wp, budget_m, cons=None, pts=None, via=None,
                    piece_m=None, end_node=None):
    """Drop the route's last nodes (and their legs) until the path is within ``budget_m``; with
    ``end_node`` (the recovery point) the nodes before it, the route flown again to it.

    Returns (path, route, leg_of_wp, the dropped nodes, last first)."""
    trimmed = []
    leg_of_wp = np.asarray(leg_of_wp, dtype=np.int64)[:max(len(path) - 1, 0)]
    if end_node is not None:
        # the route is flown again to the recovery point after each drop: a new way, checked
        # again (a drop may leave a leg the checks refuse)
        def refused(path):
            return bool(trimmed) and not cons.path_valid(path)[0]

        while len(route) > 2 and (_length(path) > budget_m + 1e-9 or refused(path)):
            trimmed.append(int(route[-2]))
            route = route[:-2] + route[-1:]
            path, leg_of_wp, _, _, _ = _route_path(cons, pts, route, via, piece_m)
        if trimmed:
            ok, fails = cons.path_valid(path)
            if not ok:  # keep what is flyable; the plan's way back is then laid as any other's
                cut = int(fails[0][0])  # as the repairs' last resort: the legs before it
                leg_of_wp = np.asarray(leg_of_wp)
                route = route[:int(leg_of_wp[cut]) + 1]
                path = path[:cut + 1]
                leg_of_wp = leg_of_wp[:cut]
        return path, route, leg_of_wp, trimmed
    while len(route) > 1 and _length(path) > budget_m + 1e-9:
        keep = np.flatnonzero(leg_of_wp < len(route) - 2)
        trimmed.append(int(route[-1]))
        route = route[:-1]
        path = path[:(int(keep.max()) + 2) if keep.size else 1]
        leg_of_wp = leg_of_wp[:len(path) - 1]
    return path, route, leg_of_wp, trimmed


def _length(path) -> float:
    path = np.asarray(path, dtype=float)
    return float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) > 1 else 0.0


def _dm(length_m):
    """Lengths (m) as the solver's arc costs: decimetres, rounded up."""
    with np.errstate(invalid="ignore", over="ignore"):
        return np.ceil(np.asarray(length_m, dtype=float) * 10.0 - 1e-6)


def _direct_reason(cons, a, b, piece_m, heading):
    """Reason the direct leg a -> b (in pieces, entered with ``heading``) fails, or None."""
    p0, p1, _, j = split_pieces(a[None, :], b[None, :], piece_m)
    h = heading
    for q0, q1 in zip(p0, p1):
        r = cons.leg_reason(q0, q1, h, count=False)
        if r is not None:
            return r
        h = float(np.arctan2(*(q1 - q0)))
    return None


def _fail_entry(pts, route, leg, reason, action):
    a, b = route[leg], route[leg + 1]
    return {"leg": leg, "from": pts[a].round(2).tolist(), "to": pts[b].round(2).tolist(),
            "reason": reason, "action": action}


def _clusters_on_path(problem, labels, path):
    """Clusters of the cells the path passes over, sampled every ``sample_spacing_m``."""
    if len(path) == 0:
        return []
    pts = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        pts.append(problem.leg_points(a, b))
    pts = np.vstack(pts)
    r, c = problem.bathymetry.cell_index(pts[:, 0], pts[:, 1])
    ok = r >= 0
    lab = labels[r[ok], c[ok]]
    return sorted(int(k) for k in np.unique(lab[lab >= 0]))
