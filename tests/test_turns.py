"""Turning manoeuvres (``auvmission.motion.turns``): every leg of a manoeuvre, and the leg to the target
after it, pass the motion checks with the heading carried over, for three vehicles (Sparus II,
BlueROV2 and a slow-turning vehicle), on flat water and over the synthetic site's terrain."""

import dataclasses
import math

import numpy as np
import pytest
from affine import Affine

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import Constraints, angle_diff, heading_of
from auvmission.motion.legs import incoming_headings
from auvmission.motion import turns
from auvmission.planners.base import Termination, get_planner
from auvmission.pipeline import build_problem
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

PIECE_M = 25.0
CELL_M = 5.0
CENTRE = np.array([1000.0, 1000.0])


def exact_nav(v):
    """``v`` navigating without drift: these tests are about the turn geometry alone."""
    return dataclasses.replace(v, nav_drift_pct=0.0, initial_position_error_m=0.0)


def slow_vehicle():
    """1 deg/s at 1 m/s: a 57 m turn radius, ~36 degrees the sharpest turn within tolerance."""
    return exact_nav(dataclasses.replace(load_vehicle("sparus2"), max_turn_rate_deg_s=1.0))


VEHICLES = {"sparus2": lambda: exact_nav(load_vehicle("sparus2")),
            "bluerov2": lambda: exact_nav(load_vehicle("bluerov2")),
            "slow": slow_vehicle}


def grid(depth):
    """A bathymetry of 5 m cells whose south-west corner is at (0, 0)."""
    rows = depth.shape[0]
    return Bathymetry.from_array(depth, Affine(CELL_M, 0, 0.0, 0, -CELL_M, rows * CELL_M),
                                 "EPSG:32619", values="depth")


@pytest.fixture(scope="module")
def flat():
    return grid(np.full((400, 400), 30.0))


@pytest.fixture(scope="module")
def site():
    return make_site(rows=120, cols=120, seed=0).bathymetry


def unit(h):
    return np.array([math.sin(h), math.cos(h)])


def flown(p, heading, extra, target, piece_m=PIECE_M):
    """The path the vehicle flies: a short lead-in on ``heading``, p, the manoeuvre, the leg to
    the target in pieces."""
    last = extra[-1] if len(extra) else p
    k = max(int(math.ceil(np.hypot(*(target - last)) / piece_m - 1e-9)), 1)
    pieces = last + (np.arange(1, k + 1) / k)[:, None] * (target - last)
    # the lead-in is long enough for any turn at p (a finished path's turns are checked
    # against both their legs)
    return np.vstack([p - 100.0 * unit(heading), p, extra, pieces])


def search_fails(cons, path):
    """[(leg, reason)] of the legs of ``path`` the search's checks refuse (heading carried over;
    the turn arcs are the finished path's check, not the manoeuvre's)."""
    codes = cons.leg_codes(path[:-1], path[1:], incoming_headings(path))
    return [(int(i), r) for i, r in enumerate(Constraints.reason_of(codes)) if r is not None]


def check(cons, p, heading, target, extra):
    path = flown(p, heading, extra, target)
    fails = search_fails(cons, path)
    fails = [f for f in fails if f[0] > 0]  # the lead-in only carries the heading
    assert not fails, (fails, p, heading, target, extra)
    legs = np.hypot(*np.diff(path[1:], axis=0).T)
    assert legs.max() <= PIECE_M + 1e-9
    return path


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
@pytest.mark.parametrize("seed", range(4))
def test_random_headings_and_targets_on_flat_water(flat, vehicle, seed):
    cons = Constraints(flat, VEHICLES[vehicle]())
    rng = np.random.default_rng(seed)
    n_turned = 0
    for _ in range(60):
        heading = rng.uniform(-math.pi, math.pi)
        target = CENTRE + rng.uniform(5.0, 300.0) * unit(rng.uniform(-math.pi, math.pi))
        extra = turns.turn_towards(cons, CENTRE, heading, target, max_piece_m=PIECE_M)
        assert extra is not None  # open water: a manoeuvre always exists
        assert extra.shape[1:] == (2,)
        check(cons, CENTRE, heading, target, extra)
        assert (len(extra) == 0) == (not turns.turn_needed(cons, CENTRE, heading, target, PIECE_M))
        n_turned += len(extra) > 0
    assert n_turned > 10


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
@pytest.mark.parametrize("seed", range(4))
def test_random_headings_and_targets_over_terrain(site, vehicle, seed):
    cons = Constraints(site, VEHICLES[vehicle]())
    rng = np.random.default_rng(100 + seed)
    n_found = 0
    for _ in range(40):
        p = site.random_valid_xy(1, rng)[0]
        heading = rng.uniform(-math.pi, math.pi)
        target = p + rng.normal(0.0, 80.0, 2)
        extra = turns.turn_towards(cons, p, heading, target, max_piece_m=PIECE_M)
        if extra is None:  # no manoeuvre: the turn is too sharp, or the leg itself fails
            # the direct leg, entered on the heading (its turn arc included)
            fails = search_fails(cons, flown(p, heading, np.empty((0, 2)), target))
            direct_ok = not [f for f in fails if f[0] > 0]
            assert turns.turn_needed(cons, p, heading, target, PIECE_M) or not direct_ok
            continue
        n_found += 1
        check(cons, p, heading, target, extra)
    assert n_found > 5


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_reversal(flat, vehicle):
    cons = Constraints(flat, VEHICLES[vehicle]())
    heading = 0.0  # north, the target due south
    for dist in (10.0, 60.0, 250.0):
        target = CENTRE - [0.0, dist]
        assert math.degrees(float(angle_diff(heading_of(CENTRE, target), heading))) == 180.0
        extra = turns.turn_towards(cons, CENTRE, heading, target, max_piece_m=PIECE_M)
        assert extra is not None and len(extra) >= 1  # no leg starts with a reversal
        check(cons, CENTRE, heading, target, extra)


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_shorter_way_round_first(flat, vehicle):
    cons = Constraints(flat, VEHICLES[vehicle]())
    for side in (1.0, -1.0):  # a 150-degree turn to the right, then to the left
        target = CENTRE + 400.0 * unit(side * math.radians(150.0))
        extra = turns.turn_towards(cons, CENTRE, 0.0, target, max_piece_m=PIECE_M)
        assert extra is not None and len(extra) >= 1
        check(cons, CENTRE, 0.0, target, extra)
        assert np.sign(extra[0][0] - CENTRE[0]) == side  # the first chord turns that way


@pytest.mark.parametrize("vehicle", sorted(VEHICLES))
def test_target_inside_the_turning_circle(flat, vehicle):
    cons = Constraints(flat, VEHICLES[vehicle]())
    d, chord = turns.chord_geometry(cons, PIECE_M)
    radius = chord / (2.0 * math.sin(d / 2.0))  # the circle the arc's vertices lie on
    centre = CENTRE + [radius, 0.0]  # heading north, turning right
    target = centre + [-0.3 * radius, 0.2 * radius]  # ahead-right, inside the right circle
    assert np.hypot(*(target - centre)) < radius
    assert turns.turn_needed(cons, CENTRE, 0.0, target, PIECE_M)
    extra = turns.turn_towards(cons, CENTRE, 0.0, target, max_piece_m=PIECE_M)
    assert extra is not None and len(extra) >= 1
    check(cons, CENTRE, 0.0, target, extra)
    # the manoeuvre leaves the right-hand circle: some vertex lies outside it
    assert (np.hypot(*(extra - centre).T) > radius * (1 + 1e-6)).any()


def test_terrain_on_the_short_side_turns_the_other_way():
    depth = np.full((400, 400), 30.0)
    # land east of the waypoint (x from 1010 m to 1050 m, y from 980 m to 1040 m)
    depth[400 - 208:400 - 196, 202:210] = -2.0
    bathy = grid(depth)
    cons = Constraints(bathy, exact_nav(load_vehicle("sparus2")))
    assert cons.state_valid(CENTRE[None, :])[0]
    assert not cons.state_valid(np.array([[1015.0, 1000.0]]))[0]
    target = CENTRE + [3.0, -300.0]  # almost behind, slightly right: the right turn is shorter
    assert (heading_of(CENTRE, target) - 0.0) % (2 * math.pi) < math.pi  # clockwise is shorter
    extra = turns.turn_towards(cons, CENTRE, 0.0, target, max_piece_m=PIECE_M)
    assert extra is not None
    check(cons, CENTRE, 0.0, target, extra)
    assert extra[:, 0].min() < CENTRE[0] - 1.0  # it went round to the west


def test_impossible_turn_is_none():
    depth = np.full((400, 400), -2.0)
    depth[:, 199:201] = 30.0  # a 10 m wide channel running north-south, x from 995 m to 1005 m
    cons = Constraints(grid(depth), exact_nav(load_vehicle("sparus2")))
    assert cons.state_valid(CENTRE[None, :])[0]
    target = CENTRE - [0.0, 200.0]  # due south, heading north: no room to turn
    assert turns.turn_towards(cons, CENTRE, 0.0, target, max_piece_m=PIECE_M) is None
    # with no heading, no turn: the leg is flown as it is
    out = turns.turn_towards(cons, CENTRE, None, target, max_piece_m=PIECE_M)
    assert out is not None and out.shape == (0, 2)


def test_chord_geometry_passes_the_turn_check():
    for make in VEHICLES.values():
        v = make()
        cons = Constraints(grid(np.full((40, 40), 30.0)), v)
        for cap in (5.0, PIECE_M, None):
            for scale in turns.RADIUS_SCALES:
                d, chord = turns.chord_geometry(cons, cap, scale)
                assert 0 < d <= min(math.pi / 2, cons.max_turn_tolerance_rad)
                assert d <= float(cons.max_turn_rad(chord))
                assert chord <= min(cap or math.inf, v.max_leg_length_m)


def test_cluster_tsp_flies_its_turns():
    # the tsp planner uses the manoeuvres: its path is flyable and its cost counts them
    s = make_site(rows=120, cols=120, seed=0)
    problem = build_problem(s.bathymetry, "sparus2", 1500.0, habitat=s.habitat)
    res = get_planner("tsp", time_limit_s=3).plan(problem, Termination(max_iterations=200,
                                                                       time_limit_s=10), seed=1)
    assert problem.constraints.path_valid(res.path)[0]
    assert res.length_m <= problem.budget_m
    info = res.info
    assert info["turns"], "expected at least one manoeuvre on this route"
    for t in info["turns"]:
        assert np.min(np.hypot(*(res.path - t["at"]).T)) < 1e-2
        assert t["waypoints"] >= 1 and t["extra_m"] >= 0
    assert info["turn_extra_m"] == pytest.approx(sum(t["extra_m"] for t in info["turns"]), abs=1e-2)
    assert info["turn_costs_exact"]
    n_arcs = len(info["route_nodes"]) - 1
    if not info["unreached_clusters"]:
        assert res.length_m * 10 <= info["objective_dm"] <= res.length_m * 10 + n_arcs + 1


def test_cluster_tsp_trims_a_route_its_turns_overrun():
    from auvmission.planners import cluster_tsp

    # route 0 -> 1 -> 2 -> 3, each leg in two pieces of 10 m (60 m), over a 45 m budget
    path = np.column_stack([np.arange(7) * 10.0, np.zeros(7)])
    leg_of = np.array([0, 0, 1, 1, 2, 2])
    out, route, leg_out, trimmed = cluster_tsp._trim_to_budget(path, [0, 1, 2, 3], leg_of, 45.0)
    assert route == [0, 1, 2] and trimmed == [3]
    np.testing.assert_array_equal(out, path[:5])
    np.testing.assert_array_equal(leg_out, leg_of[:4])
    out, route, _, trimmed = cluster_tsp._trim_to_budget(path, [0, 1, 2, 3], leg_of, 5.0)
    assert route == [0] and trimmed == [3, 2, 1] and len(out) == 1
    out, route, _, trimmed = cluster_tsp._trim_to_budget(path, [0, 1, 2, 3], leg_of, 60.0)
    assert route == [0, 1, 2, 3] and trimmed == [] and len(out) == 7
