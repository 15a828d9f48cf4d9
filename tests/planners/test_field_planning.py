"""Every planner, over many seeds, with a launch, a recovery point and a no-go zone: the plan
starts at the launch, ends within the recovery radius, fits the budget, keeps clear of the
zone (checked with shapely on the exported file, turn arcs included) and validates clean."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from auvmission import formats
from auvmission.core.errors import PlanningError
from auvmission.motion.field import FieldGeometry, Zone
from auvmission.mission.model import Mission
from auvmission.pipeline import build_problem, run_planner
from auvmission.planners import Termination, get_planner, planner_names
from auvmission.planners.start import choose_start
from auvmission.terrain.synthetic import make_site
from auvmission.predive.validate import validate
from auvmission.vehicle.profile import load_vehicle

BUDGET_M = 900.0
SEEDS = [0, 1, 2]


def iterations(name):
    """The iterations per start the planner declares for these checks."""
    c = get_planner(name).checks
    return c.iterations if c.field_iterations is None else c.field_iterations


@pytest.fixture(scope="module")
def site():
    return make_site(rows=120, cols=120, seed=0).bathymetry


@pytest.fixture(scope="module")
def launch(site):
    x0, y0, x1, y1 = site.bounds
    return np.array([x0 + 330.0, y0 + 300.0])


@pytest.fixture(scope="module")
def zone(launch):
    """A 60 x 60 m no-go zone 60 m north-east of the launch."""
    x, y = launch + 60.0
    return Polygon([(x, y), (x + 60, y), (x + 60, y + 60), (x, y + 60)])


@pytest.fixture(scope="module")
def problem(site, launch, zone):
    v = load_vehicle("bluerov2")
    fg = FieldGeometry(crs=site.crs, zones=(Zone("test zone", zone),), buffer_m=v.zone_buffer_m)
    p = build_problem(site, v, BUDGET_M, start=tuple(launch), recover=None)
    return dataclasses.replace(p, field_geometry=fg, recover=launch.copy(), constraints=None)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", planner_names())
def test_launch_recovery_and_zone_hold(problem, zone, launch, name, seed):
    res = get_planner(name).plan(problem, Termination(max_iterations=iterations(name),
                                                      time_limit_s=30), seed=seed)
    path = res.path
    np.testing.assert_allclose(path[0], launch)
    assert np.hypot(*(path[-1] - problem.recover)) <= problem.recover_radius_m + 1e-6
    assert res.length_m <= BUDGET_M + 1e-6
    assert len(res.leg_kinds) == len(path) - 1 and res.leg_kinds[-1] == "transit"
    assert problem.constraints.path_valid(path)[0]
    # the file the vehicle loads, read back and replayed with its turn arcs
    plan = run_planner_like(problem, res)
    v = problem.vehicle
    mission = Mission.from_plan(plan, v, problem.bathymetry)
    text = formats.write_text(mission, "mavlink", v)
    reread = formats.get("mavlink").read_text(text, "dive.waypoints")
    report = validate(reread, problem.bathymetry, v, field=problem.field_geometry)
    assert report.passed, report.to_text()
    track = shapely.LineString(np.column_stack([report.profile.x, report.profile.y]))
    assert track.distance(zone) >= v.zone_buffer_m - 1e-6


@pytest.mark.parametrize("seed", [3, 4, 5])
@pytest.mark.parametrize("name", planner_names())
def test_launch_without_recovery_fits_the_budget(crop_path, name, seed):
    """A launch and no recovery point: the transit to the survey counts against the budget
    (templates once overran it by the distance from a template's centre to its first corner)."""
    import rasterio

    with rasterio.open(crop_path) as ds:
        b = ds.bounds
    launch = f"{(b.left + b.right) / 2 - 200:.1f},{(b.bottom + b.top) / 2 + 150:.1f}"
    budget = 600.0
    problem = build_problem(crop_path, "sparus2", budget, launch=launch)
    res = get_planner(name).plan(problem, Termination(max_iterations=iterations(name),
                                                      time_limit_s=30), seed=seed)
    np.testing.assert_allclose(res.path[0], problem.start)
    assert res.length_m <= budget + 1e-6
    assert problem.constraints.path_valid(res.path)[0]


def run_planner_like(problem, res):
    """The SurveyPlan ``run_planner`` makes of a result."""
    from auvmission.planners.plan import SurveyPlan

    return SurveyPlan(res.path, problem.bathymetry.crs, vehicle=problem.vehicle.name,
                      leg_kinds=res.leg_kinds, budget_m=problem.budget_m)


def test_a_zone_across_the_informative_start_forces_another_plan(site):
    v = load_vehicle("bluerov2")
    free = build_problem(site, v, 600.0)
    s0 = choose_start(free, np.random.default_rng(0))
    box = shapely.Point(*s0).buffer(40.0)
    fg = FieldGeometry(crs=site.crs, zones=(Zone("over the start", box),), buffer_m=5.0)
    blocked = dataclasses.replace(free, field_geometry=fg, constraints=None)
    s1 = choose_start(blocked, np.random.default_rng(0))
    assert np.hypot(*(s1 - s0)) > 45.0
    res = get_planner("rrt").plan(blocked, Termination(max_iterations=200), seed=0)
    assert shapely.LineString(res.path).distance(box) >= 5.0 - 1e-6


def test_launch_in_a_zone_is_refused_with_the_nearest_flyable_point(site, launch, zone):
    v = load_vehicle("bluerov2")
    inside = np.asarray(zone.centroid.coords[0])
    fg = FieldGeometry(crs=site.crs, zones=(Zone("z", zone),), buffer_m=5.0)
    p = build_problem(site, v, 600.0)
    with pytest.raises(PlanningError, match=r"inside_no_go_zone.*nearest flyable point is"):
        dataclasses.replace(p, field_geometry=fg, start=inside, constraints=None)


def test_pipeline_records_launch_recovery_and_kinds(site, launch):
    p = build_problem(site, "bluerov2", 700.0, launch=f"{launch[0]},{launch[1]}",
                      recover="launch")
    res, plan = run_planner(p, "rrt", iterations=150, restarts=1, seed=0)
    assert plan.launch == pytest.approx(list(launch)) and plan.recover == pytest.approx(
        list(launch))
    assert plan.transit_length_m > 0 and plan.survey_length_m > 0
    assert plan.survey_length_m + plan.transit_length_m == pytest.approx(plan.length_m)
