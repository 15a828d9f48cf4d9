"""Cluster-TSP planner (``tsp``): real OR-Tools solves on a synthetic site, no mocks.

Determinism: OR-Tools' guided local search stopped by a *time limit* may return different routes
on machines of different speed, so the determinism test stops the search with a solution limit
(reached long before its generous time limit) and compares two runs.
"""

import itertools
import math

import numpy as np
import pytest

from auvmission.motion.constraints import REASONS
from auvmission.core.errors import InputError
from auvmission.terrain.features.geometric import geometric_features
from auvmission.planners import cluster_tsp
from auvmission.planners.base import Status
from auvmission.planners.base import Termination, get_planner
from auvmission.planners.problem import SurveyProblem
from auvmission.featurespace.space import FeatureSpace
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

N_CLUSTERS = 5
UNREACHED_REASONS = {"budget", "no_region", "no_valid_point", "no_flyable_leg"}
ACTIONS = {"detour", "dropped_node", "truncated"}


@pytest.fixture(scope="module")
def site():
    s = make_site(rows=120, cols=120, seed=0)
    fr = geometric_features(s.bathymetry)
    space = FeatureSpace(n_pool=3000, n_centres=10, n_clusters=N_CLUSTERS, random_state=0).fit(fr)
    return s, fr, space


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle("sparus2")


def make_problem(site, vehicle, budget_m, **kw):
    s, fr, space = site
    return SurveyProblem(s.bathymetry, fr, space, vehicle, budget_m=budget_m, habitat=s.habitat, **kw)


def plan(problem, seed=0, **params):
    params.setdefault("time_limit_s", 3)
    stop = Termination(max_iterations=200, time_limit_s=10)
    return get_planner("tsp", **params).plan(problem, stop, seed=seed)


@pytest.fixture(scope="module")
def full(site, vehicle):
    prob = make_problem(site, vehicle, 3000)
    return prob, plan(prob, seed=0)


def test_visits_every_cluster_with_adequate_budget(full):
    prob, res = full
    assert res.metrics["m_c"] == 1.0
    assert res.status == Status.EXACT_SOLUTION
    assert res.info["clusters_visited"] == list(range(N_CLUSTERS))
    assert res.info["unreached_clusters"] == []
    assert res.length_m <= prob.budget_m
    ok, fails = prob.constraints.path_valid(res.path)
    assert ok, fails
    # the paper's warning about geometric features
    assert "noisy" in res.info["note"]


def test_route_starts_at_start_and_legs_are_split(full):
    prob, res = full
    np.testing.assert_allclose(res.path[0], res.info["start"], atol=1e-3)
    legs = np.hypot(*np.diff(res.path, axis=0).T)
    assert legs.max() <= min(prob.expansion_m, prob.vehicle.max_leg_length_m) + 1e-6
    # every targeted node is a waypoint of the path
    nodes = np.asarray(res.info["nodes_xy"])
    for n in res.info["route_nodes"][1:]:
        assert np.min(np.hypot(*(res.path - nodes[n - 1]).T)) < 1e-6


def test_nodes_are_state_valid_and_in_their_cluster(site, full):
    _, fr, space = site
    prob, res = full
    nodes = np.asarray(res.info["nodes_xy"])
    assert len(nodes) == res.info["n_nodes"] > 0
    assert prob.constraints.state_valid(nodes).all()
    labels = space.labels(fr.sample(nodes[:, 0], nodes[:, 1]))
    np.testing.assert_array_equal(labels, res.info["nodes_cluster"])
    n_region = res.info["n_region_nodes"]
    counts = np.bincount(res.info["nodes_cluster"][:n_region], minlength=N_CLUSTERS)
    assert counts.max() <= 8  # the regions' nodes; cells near the route may be added after them
    assert counts[res.info["start_cluster"]] == 0  # the start's cluster is visited already


def test_detoured_legs_are_reported_with_reasons(full):
    prob, res = full
    for f in res.info["failed_legs"]:
        assert f["reason"] in REASONS
        assert f["action"] in ACTIONS
        if f["action"] == "detour":
            a, b, m = (np.asarray(f[k]) for k in ("from", "to", "via"))
            assert not prob.constraints.path_valid(np.array([a, b]))[0] or f["reason"] == "turn"
            assert prob.constraints.path_valid(np.array([a, m, b]))[0]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_respects_budget_and_constraints_over_seeds(site, vehicle, seed):
    prob = make_problem(site, vehicle, 1500)
    res = plan(prob, seed=seed)
    assert res.length_m <= prob.budget_m + 1e-6
    ok, fails = prob.constraints.path_valid(res.path)
    assert ok, fails
    assert res.metrics["m_c"] == pytest.approx(len(res.info["clusters_visited"]) / N_CLUSTERS)


def test_small_budget_reports_unreached_clusters(site, vehicle):
    prob = make_problem(site, vehicle, 100)
    res = plan(prob, seed=0)
    assert res.length_m <= 100
    assert res.status == Status.APPROXIMATE_SOLUTION
    unreached = res.info["unreached_clusters"]
    assert unreached
    assert set(unreached).isdisjoint(res.info["clusters_visited"])
    assert sorted(unreached + res.info["clusters_visited"]) == list(range(N_CLUSTERS))
    assert set(res.info["unreached_reasons"]) == set(unreached)
    assert set(res.info["unreached_reasons"].values()) <= UNREACHED_REASONS
    assert res.metrics["m_c"] < 1.0
    assert prob.constraints.path_valid(res.path)[0]


def test_deterministic_with_solution_limit(site, vehicle):
    prob = make_problem(site, vehicle, 2000)
    a = plan(prob, seed=5, solution_limit=60, time_limit_s=30)
    b = plan(prob, seed=5, solution_limit=60, time_limit_s=30)
    assert a.info["solution_limit"] == 60
    np.testing.assert_array_equal(a.path, b.path)
    assert a.info["route_nodes"] == b.info["route_nodes"]


def test_given_start_is_the_depot(site, vehicle, full):
    prob0, res0 = full
    start = np.asarray(res0.info["nodes_xy"][0])
    prob = make_problem(site, vehicle, 3000, start=start)
    res = plan(prob, seed=0)
    np.testing.assert_allclose(res.path[0], start)
    assert res.info["start_cluster"] == res0.info["nodes_cluster"][0]


def test_objective_matches_route_length(full):
    prob, res = full
    # a real OR-Tools search ran: it found solutions and the route cost (decimetres, rounded up
    # per arc) is the returned path's length
    assert res.iterations >= 1
    assert res.info["solver_status"] == 1  # ROUTING_SUCCESS
    n_arcs = len(res.info["route_nodes"]) - 1
    assert res.length_m * 10 <= res.info["objective_dm"] <= res.length_m * 10 + n_arcs + 1


def test_set_tsp_solve_is_optimal_on_a_small_instance():
    # six nodes on a line, two per cluster type, start at 0: brute force the best open route
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [-30.0, 0.0], [25.0, 0.0], [-5.0, 0.0],
                    [40.0, 0.0], [-12.0, 0.0]])
    cl = np.array([0, 0, 1, 1, 2, 2])
    length = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    route, n_sol, objs, status = cluster_tsp._solve(length, cl, set(), 10_000, 5, 500)
    best = math.inf
    for choice in itertools.product(*[np.flatnonzero(cl == k) + 1 for k in range(3)]):
        for perm in itertools.permutations(choice):
            r = [0, *perm]
            best = min(best, sum(length[i, j] for i, j in zip(r[:-1], r[1:])))
    got = sum(length[i, j] for i, j in zip(route[:-1], route[1:]))
    assert sorted(cl[np.array(route[1:]) - 1]) == [0, 1, 2]
    assert got == pytest.approx(best)


def test_budget_dimension_skips_far_cluster():
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 0.0], [500.0, 0.0]])
    cl = np.array([0, 1, 2])
    length = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    route, *_ = cluster_tsp._solve(length, cl, set(), 1000, 2, 200)  # 100 m in decimetres
    assert route == [0, 1, 2]


def test_other_number_of_clusters(site, vehicle):
    prob = make_problem(site, vehicle, 3000)
    res = plan(prob, seed=0, n_clusters=3)
    assert res.info["n_clusters"] == 3
    assert res.info["clusters_visited"] == [0, 1, 2]
    assert prob.constraints.path_valid(res.path)[0]


def test_cells_near_the_route_reach_more_clusters(site, vehicle):
    # the regions' nodes alone leave clusters out at this budget; the cells of the missed
    # clusters nearest the route are added as nodes and the route solved again, never worse
    prob = make_problem(site, vehicle, 150)
    base = plan(prob, seed=0, extend_rounds=0)
    ext = plan(prob, seed=0)
    assert base.info["n_nodes"] == base.info["n_region_nodes"]
    assert base.info["extend_rounds"] == 0
    assert base.info["unreached_clusters"]
    assert ext.info["n_nodes"] > ext.info["n_region_nodes"]
    assert len(ext.info["clusters_visited"]) > len(base.info["clusters_visited"])
    for res in (base, ext):
        assert res.length_m <= prob.budget_m + 1e-6
        assert prob.constraints.path_valid(res.path)[0]
    _, fr, space = site
    nodes = np.asarray(ext.info["nodes_xy"])
    assert prob.constraints.state_valid(nodes).all()
    np.testing.assert_array_equal(space.labels(fr.sample(nodes[:, 0], nodes[:, 1])),
                                  ext.info["nodes_cluster"])
    for n in ext.info["route_nodes"][1:]:  # every targeted node, added ones too, is flown to
        assert np.min(np.hypot(*(ext.path - nodes[n - 1]).T)) < 1e-6
    n_arcs = len(ext.info["route_nodes"]) - 1
    assert ext.length_m * 10 <= ext.info["objective_dm"] <= ext.length_m * 10 + n_arcs + 1


@pytest.mark.parametrize("params", [
    {"max_nodes_per_cluster": 0}, {"points_per_region": 1.5}, {"time_limit_s": 0},
    {"n_clusters": 1}, {"min_region_cells": -3}, {"solution_limit": 0}, {"extend_rounds": -1},
])
def test_bad_parameters(site, vehicle, params):
    prob = make_problem(site, vehicle, 1000)
    with pytest.raises(InputError, match="tsp: "):
        plan(prob, **params)


def test_unknown_parameter():
    with pytest.raises(InputError, match="no parameter"):
        get_planner("tsp", clusters=4)
