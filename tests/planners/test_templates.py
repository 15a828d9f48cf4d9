"""Informative template placement (``templates``): template geometry, the budget, constraints,
placement quality against random placements, determinism and infeasibility, on the real 200 x 200
Duxbury crop with the Sparus II profile."""

import dataclasses
import math

import numpy as np
import pytest

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import InputError, PlanningError
from auvmission.terrain.features.geometric import geometric_features
from auvmission.featurespace.metrics import m_k, path_points
from auvmission.planners import templates
from auvmission.planners.base import Status, Termination, get_planner, planner_names
from auvmission.planners.problem import SurveyProblem
from auvmission.featurespace.space import FeatureSpace
from auvmission.vehicle.profile import load_vehicle

BUDGET_M = 800.0


@pytest.fixture(scope="module")
def parts(crop_path):
    bathy = Bathymetry.open(crop_path)
    fr = geometric_features(bathy)
    space = FeatureSpace(n_pool=2000, n_centres=10, n_clusters=5, random_state=0).fit(fr)
    return bathy, fr, space, load_vehicle("sparus2")


@pytest.fixture(scope="module")
def problem(parts):
    bathy, fr, space, vehicle = parts
    return SurveyProblem(bathy, fr, space, vehicle, budget_m=BUDGET_M)


def run(problem, seed=0, iterations=None, **params):
    stop = Termination(max_iterations=iterations, time_limit_s=None if iterations else 60.0)
    return get_planner("templates", **params).plan(problem, stop, seed=seed)


@pytest.fixture(scope="module")
def planned(problem):
    return run(problem, seed=0, n_candidates=400)


def lengths(wp):
    d = np.diff(np.asarray(wp), axis=0)
    return np.hypot(d[:, 0], d[:, 1])


def test_registered():
    assert "templates" in planner_names()


def test_broad_grid_is_five_equal_segments():
    c = templates.broad_grid(100.0)
    np.testing.assert_allclose(lengths(c), [100.0] * 5)
    w = templates.place(c, (10.0, 20.0), math.radians(30.0), mirror=True)
    np.testing.assert_allclose(lengths(w), [100.0] * 5)
    np.testing.assert_allclose(0.5 * (w.min(0) + w.max(0)), [10.0, 20.0], atol=1e-9)
    # the first leg runs along the bearing (compass: 0 = north, clockwise)
    d = w[1] - w[0]
    assert math.degrees(math.atan2(d[0], d[1])) == pytest.approx(30.0)
    # every corner is a right angle
    h = np.arctan2(np.diff(w, axis=0)[:, 0], np.diff(w, axis=0)[:, 1])
    turns = np.degrees(np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi))
    np.testing.assert_allclose(turns, 90.0)


def test_lawnmower_length_and_lines():
    n, spacing, total = 5, 40.0, 800.0
    line = (total - (n - 1) * spacing) / n
    c = templates.lawnmower(n, line, spacing)
    assert lengths(c).sum() == pytest.approx(total)
    np.testing.assert_allclose(lengths(c)[::2], line)
    np.testing.assert_allclose(lengths(c)[1::2], spacing)
    assert templates.max_lines(total, spacing) == 10  # 10 lines of 44 m + 9 x 40 m = 800 m


def test_split_legs_keeps_the_polyline():
    c = templates.broad_grid(150.0)
    s = templates.split_legs(c, 32.0)
    assert lengths(s).max() <= 32.0 + 1e-9
    assert len(s) == 5 * 5 + 1
    assert lengths(s).sum() == pytest.approx(lengths(c).sum())
    for corner in c:  # every corner is a waypoint
        assert np.min(np.hypot(*(s - corner).T)) < 1e-9
    # pieces stay long enough to turn on: 150 m legs in 2 pieces of 75 m instead of 5 of 30 m
    s2 = templates.split_legs(c, 32.0, min_piece_m=60.0)
    np.testing.assert_allclose(lengths(s2), 75.0)


def test_plan_uses_the_budget_inside_the_area(planned, problem):
    res = planned
    assert res.status == Status.ITERATION_LIMIT and res.iterations == 400
    assert res.length_m == pytest.approx(BUDGET_M, rel=1e-9)
    assert res.length_m <= BUDGET_M + 1e-6
    ok, failures = problem.constraints.path_valid(res.path)
    assert ok, failures
    assert problem.constraints.state_valid(path_points(res.path, 2.0)).all()
    assert lengths(res.path).max() <= problem.expansion_m + 1e-9
    assert res.info["template"]["shape"] in templates.SHAPES


def test_score_is_m_k(planned, problem):
    res = planned
    assert res.reward == pytest.approx(res.metrics["m_k"], rel=1e-9)
    z = problem.features_w(path_points(res.path, problem.sample_spacing_m))
    z = z[np.isfinite(z).all(axis=1)]
    assert m_k(z, problem.space.centres_w_) == pytest.approx(res.reward, rel=1e-9)


def test_beats_the_mean_of_random_placements(planned, problem):
    planner = get_planner("templates")
    cfg = planner._config(problem)
    corners, _ = planner._draw(problem, np.random.default_rng(123), 200, *cfg[1:])
    scores = planner._score(problem, corners)
    piece, corner = templates.piece_length_m(problem), templates.corner_leg_m(problem)
    cons = problem.constraints
    feasible = np.array([s for c, s in zip(corners, scores) if np.isfinite(s)
                         and cons.path_valid(templates.split_legs(c, piece, corner))[0]])
    assert len(feasible) > 10
    assert planned.metrics["m_k"] < feasible.mean()
    assert planned.metrics["m_k"] <= np.percentile(feasible, 25)


@pytest.mark.parametrize("shape", ["broad_grid", "lawnmower"])
def test_each_shape_alone(problem, shape):
    res = run(problem, seed=2, n_candidates=150, shapes=shape)
    assert res.info["template"]["shape"] == shape
    assert res.length_m == pytest.approx(BUDGET_M, rel=1e-9)
    assert problem.constraints.path_valid(res.path)[0]


def test_smaller_scales_stay_within_the_budget(problem):
    res = run(problem, seed=4, n_candidates=150, min_scale=0.5)
    assert 0.5 * BUDGET_M - 1e-6 <= res.length_m <= BUDGET_M + 1e-6
    assert res.length_m == pytest.approx(res.info["template"]["scale"] * BUDGET_M, rel=1e-9)


def test_iteration_limit_caps_candidates(problem):
    res = run(problem, seed=1, iterations=60)
    assert res.iterations == 60


def test_same_seed_same_plan(problem):
    a = run(problem, seed=9, n_candidates=150)
    b = run(problem, seed=9, n_candidates=150)
    np.testing.assert_array_equal(a.path, b.path)
    assert a.rewards == b.rewards


def test_tight_turns_get_longer_pieces_and_spacing(parts):
    bathy, fr, space, vehicle = parts
    # ~38 m turn radius; a tolerance wide enough for the turn arc of a 90-degree corner
    slow_turn = dataclasses.replace(vehicle, max_turn_rate_deg_s=1.5, waypoint_tolerance_m=20.0)
    prob = SurveyProblem(bathy, fr, space, slow_turn, budget_m=BUDGET_M)
    corner = templates.corner_leg_m(prob)
    assert corner > prob.expansion_m
    assert float(prob.constraints.max_turn_rad(corner)) >= math.pi / 2
    assert float(prob.constraints.max_turn_rad(0.99 * corner)) < math.pi / 2
    res = run(prob, seed=0, n_candidates=300)
    assert prob.constraints.path_valid(res.path)[0]
    assert res.length_m == pytest.approx(BUDGET_M, rel=1e-9)
    assert lengths(res.path).min() >= corner - 1e-9
    if res.info["template"]["shape"] == "lawnmower":
        assert res.info["template"]["spacing_m"] == pytest.approx(corner)


def _turns_deg(path):
    d = np.diff(path, axis=0)
    h = np.arctan2(d[:, 0], d[:, 1])
    return np.degrees(np.abs((np.diff(h) + np.pi) % (2 * np.pi) - np.pi))


def test_corners_are_cut_for_a_vehicle_that_cannot_turn_90_degrees(parts):
    bathy, fr, space, vehicle = parts
    slow_turn = dataclasses.replace(vehicle, max_turn_rate_deg_s=1.0)  # 57 m radius, 3 m tolerance
    prob = SurveyProblem(bathy, fr, space, slow_turn, budget_m=BUDGET_M)
    assert math.isinf(templates.corner_leg_m(prob))
    geom = templates.corner_geometry(prob)
    assert geom.k >= 2 and geom.k * geom.theta == pytest.approx(math.pi / 2)
    # the cut corner is a polygonal arc from setback before the corner to setback after it
    cut = templates.cut_corners(templates.broad_grid(200.0), geom)
    assert len(cut) == 2 + 4 * geom.k
    assert lengths(cut).sum() == pytest.approx(1000.0 - 4 * geom.shortening_m)
    np.testing.assert_allclose(cut[1], [200.0 - geom.setback_m, 0.0], atol=1e-9)
    np.testing.assert_allclose(cut[geom.k], [200.0, geom.setback_m], atol=1e-9)
    np.testing.assert_allclose(_turns_deg(cut)[:geom.k], math.degrees(geom.theta))
    res = run(prob, seed=0, n_candidates=300)
    assert prob.constraints.path_valid(res.path)[0]
    assert res.length_m == pytest.approx(BUDGET_M, rel=1e-9)
    assert res.info["template"]["corner_turns"] == geom.k
    assert _turns_deg(res.path).max() < 90.0


def test_vehicle_that_cannot_turn_a_corner(parts):
    bathy, fr, space, vehicle = parts
    stiff = dataclasses.replace(vehicle, max_turn_rate_deg_s=1.0, waypoint_tolerance_m=0.01)
    prob = SurveyProblem(bathy, fr, space, stiff, budget_m=BUDGET_M)
    with pytest.raises(PlanningError, match="90-degree corners"):
        run(prob, seed=0, n_candidates=20)


def test_lawnmower_left_out_when_it_cannot_fit(parts):
    bathy, fr, space, vehicle = parts
    prob = SurveyProblem(bathy, fr, space, vehicle, budget_m=80.0)  # 3 x 20 m spacing fits...
    res = run(prob, seed=0, n_candidates=50, line_spacing_m=30.0)  # ...3 x 30 m does not
    assert res.info["shapes"] == ["broad_grid"]
    with pytest.raises(InputError, match="no lawnmower"):
        run(prob, seed=0, n_candidates=50, line_spacing_m=30.0, shapes="lawnmower")


def test_no_feasible_template_raises_with_counts(parts):
    bathy, fr, space, vehicle = parts
    flat_only = dataclasses.replace(vehicle, max_rise_pct=0.01, max_descent_pct=0.01)
    prob = SurveyProblem(bathy, fr, space, flat_only, budget_m=BUDGET_M)
    with pytest.raises(PlanningError, match="rejections: .*(rise|descent)"):
        run(prob, seed=0, n_candidates=100)


def test_bad_parameters(problem):
    r = problem.constraints.min_turn_radius_m
    with pytest.raises(InputError, match="turn 90 degrees"):
        run(problem, n_candidates=5, line_spacing_m=0.5 * r)
    with pytest.raises(InputError):
        run(problem, n_candidates=5, shapes="circle")
    with pytest.raises(InputError):
        run(problem, n_candidates=5, min_scale=0.0)
    with pytest.raises(InputError):
        run(problem, n_candidates=0)


def test_budget_too_small_for_the_corners(parts):
    bathy, fr, space, vehicle = parts
    slow_turn = dataclasses.replace(vehicle, max_turn_rate_deg_s=1.0)
    prob = SurveyProblem(bathy, fr, space, slow_turn, budget_m=150.0)
    with pytest.raises(PlanningError, match="too small for the vehicle's corners"):
        run(prob, seed=0, n_candidates=20)
