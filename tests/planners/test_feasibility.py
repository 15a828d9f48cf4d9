"""What refuses a plan before any search (:mod:`auvmission.planners.feasibility`), and how a
failing search says why: a recovery point beyond the budget, a launch boxed in by a zone, a
launch on land or in water too shallow, each refused at once with its numbers and the fix; a
search in which nothing passes stops early with the constraint that blocked most; and the
property that the precheck never refuses a problem the planner can plan (seeded random field
dives on a small synthetic site, each also planned by InfoRRT with the precheck left out).
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections import Counter

import numpy as np
import pytest
from click.testing import CliRunner
from shapely.geometry import MultiPoint, Point

from auvmission.cli.main import cli
from auvmission.core.errors import AuvMissionError, PlanningError
from auvmission.featurespace.space import FeatureSpace
from auvmission.motion.field import FieldGeometry, Zone, field_geometry
from auvmission.planners import base, get_planner
from auvmission.planners.base import Termination, fmt_counts, plan_multistart, why_no_plan
from auvmission.planners.feasibility import grid_way_m, precheck, refusal
from auvmission.planners.problem import SurveyProblem
from auvmission.terrain.bathymetry import Bathymetry
from auvmission.terrain.features.geometric import geometric_features
from auvmission.terrain.synthetic import make_site
from auvmission.vehicle.profile import load_vehicle

CROP = "tests/data/duxbury_hull_5m_200x200.tif"
#: draws of the property test, and the iterations InfoRRT gets on each (one start)
PROPERTY_DRAWS = 40
PROPERTY_ITERATIONS = 100


def _site(rows, cols, cell, seed=4):
    bathy = make_site(rows=rows, cols=cols, cell_size_m=cell, seed=seed).bathymetry
    feats = geometric_features(bathy)
    return bathy, feats, FeatureSpace(random_state=0).fit(feats)


@pytest.fixture(scope="module")
def small():
    """A 200 m synthetic site of 2 m cells."""
    return _site(100, 100, 2.0)


def _flyable(problem, x, y):
    q = problem.nearest_flyable(np.array([x, y], dtype=float))
    assert q is not None
    return q


# ---------------------------------------------------------------------- the recovery point
def test_a_recovery_point_beyond_the_budget_is_refused_before_any_search():
    bathy, feats, space = _site(60, 160, 20.0)  # 3.2 km by 1.2 km
    v = load_vehicle("sparus2")
    x0, y0, x1, y1 = bathy.bounds
    free = SurveyProblem(bathy, feats, space, v, 300.0)
    launch = _flyable(free, x0 + 200.0, 0.5 * (y0 + y1))
    problem = SurveyProblem(bathy, feats, space, v, 300.0, start=launch)
    # the straight line needs no router: the recovery point is set on the problem as it stands
    problem.recover = launch + np.array([2600.0, 0.0])
    problem.recover_radius_m = float(v.waypoint_tolerance_m)
    with pytest.raises(PlanningError) as got:
        plan_multistart(get_planner("rrt"), problem, Termination(max_iterations=10_000))
    msg = str(got.value)
    assert "\n" not in msg
    for words in ("2.6 km from the launch", "2600 m", "300 m budget", "recovery_position",
                  "raise --budget to at least ~", "--recover"):
        assert words in msg, msg
    need = int(re.search(r"at least ~(\d+) m", msg).group(1))
    assert 2600 <= need <= 1.2 * 2600, msg
    assert not problem.constraints.rejections, "a leg was checked: a search ran"


def test_the_way_back_a_search_cannot_afford_stops_it_early(small):
    """A budget above the checked way to the recovery point but below what a search keeps in
    hand for it: the precheck lets it through (another planner may fly it), the search refuses
    every leg, stops after EARLY_STOP_ITERATIONS, runs no other restart and says what to do."""
    bathy, feats, space = small
    v = load_vehicle("bluerov2")
    x0, y0, x1, y1 = bathy.bounds
    free = SurveyProblem(bathy, feats, space, v, 200.0, expansion_m=20.0)
    launch = _flyable(free, x0 + 20.0, y0 + 20.0)
    recover = _flyable(free, x0 + 20.0, y1 - 25.0)
    probe = SurveyProblem(bathy, feats, space, v, 400.0, expansion_m=20.0, start=launch,
                          recover=recover)
    way = grid_way_m(probe, launch)
    assert math.isfinite(way) and way > 100.0
    budget = 1.04 * way
    problem = SurveyProblem(bathy, feats, space, v, budget, expansion_m=20.0, start=launch,
                            recover=recover)
    assert refusal(problem, get_planner("rrt").reach_from_launch_m(problem)) is None
    with pytest.raises(PlanningError) as got:
        plan_multistart(get_planner("rrt"), problem, Termination(max_iterations=10_000),
                        restarts=3)
    msg = str(got.value)
    assert "\n" not in msg and "rejections: none" not in msg
    for words in ("rrt: found no feasible plan", "left no way back to the recovery point",
                  "recovery_position", "raise --budget to at least ~",
                  f"stopped after {base.EARLY_STOP_ITERATIONS * 2} of 10000 iterations",
                  "the other 2 restarts were not run"):
        assert words in msg, msg
    need = int(re.search(r"at least ~(\d+) m", msg).group(1))
    assert need > budget, msg


# ---------------------------------------------------------------------- the launch
def _ring_file(path, bathy, centre, r_in, r_out, name="harbour wall"):
    ring = Point(centre).buffer(r_out).difference(Point(centre).buffer(r_in))

    def lonlat(coords):
        xy = np.asarray(coords, dtype=float)
        lon, lat = bathy.xy_to_lonlat(xy[:, 0], xy[:, 1])
        return [[float(a), float(b)] for a, b in zip(lon, lat)]

    geom = {"type": "Polygon", "coordinates": [lonlat(ring.exterior.coords)]
            + [lonlat(h.coords) for h in ring.interiors]}
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"name": name}, "geometry": geom}]}))
    return path


def test_a_launch_boxed_in_by_a_zone_ring_is_refused_naming_the_zone(small, tmp_path):
    bathy, feats, space = small
    v = load_vehicle("bluerov2")
    x0, y0, x1, y1 = bathy.bounds
    free = SurveyProblem(bathy, feats, space, v, 200.0, expansion_m=30.0)
    launch = _flyable(free, 0.5 * (x0 + x1), 0.5 * (y0 + y1))
    # room for the launch itself (buffer, clearance, position uncertainty), not for a leg
    r_in = v.zone_buffer_m + v.waypoint_tolerance_m + v.initial_position_error_m + 8.0
    path = _ring_file(tmp_path / "ring.geojson", bathy, launch, r_in, r_in + 12.0)
    fg = field_geometry(bathy.crs, avoid=[path], buffer_m=v.zone_buffer_m)
    problem = SurveyProblem(bathy, feats, space, v, 200.0, expansion_m=30.0, start=launch,
                            field_geometry=fg)
    with pytest.raises(PlanningError) as got:
        plan_multistart(get_planner("rrt"), problem, Termination(max_iterations=10_000))
    msg = str(got.value)
    for words in ("the launch is boxed in", "short of the 30 m the planner's first leg must reach",
                  "'harbour wall'", "inside_no_go_zone", "--avoid", "--avoid-buffer"):
        assert words in msg, msg
    assert not problem.constraints.rejections
    # with room for a leg inside the ring the same launch passes, and plans
    wide = _ring_file(tmp_path / "wide.geojson", bathy, launch, r_in + 45.0, r_in + 57.0)
    roomy = SurveyProblem(bathy, feats, space, v, 200.0, expansion_m=30.0, start=launch,
                          field_geometry=field_geometry(bathy.crs, avoid=[wide],
                                                        buffer_m=v.zone_buffer_m))
    res = plan_multistart(get_planner("rrt"), roomy, Termination(max_iterations=100),
                          restarts=1)
    assert len(res.path) >= 2
    # a transect from the launch is a line of the whole budget: the wide ring leaves no room
    # for 200 m, which is said before any line is drawn
    before = dict(roomy.constraints.rejections)
    with pytest.raises(PlanningError, match=r"boxed in.*short of the 200 m") as got:
        plan_multistart(get_planner("transect"), roomy, Termination(max_iterations=1),
                        restarts=1)
    assert "'harbour wall'" in str(got.value)
    assert dict(roomy.constraints.rejections) == before  # no line was checked
    # a recovery point outside the tight ring is cut off from the launch, whatever the
    # planner's first leg
    problem.recover = _flyable(free, launch[0] + r_in + 30.0, launch[1])
    problem.recover_radius_m = float(v.waypoint_tolerance_m)
    with pytest.raises(PlanningError, match=r"cut off from it \(recovery_position\).*"
                                            r"'harbour wall'"):
        precheck(problem, 0.0)


@pytest.fixture(scope="module")
def island(small):
    """The small site with a hole of nodata (an island) and a shoal 1 m deep."""
    bathy, _, _ = small
    depth = bathy.depth.copy()
    rr, cc = np.mgrid[: bathy.rows, : bathy.cols]
    depth[(rr - 30) ** 2 + (cc - 30) ** 2 < 64] = np.nan
    depth[(rr - 70) ** 2 + (cc - 70) ** 2 < 64] = 1.0
    b = Bathymetry(depth=depth, transform=bathy.transform, crs=bathy.crs)
    feats = geometric_features(b)
    return b, feats, FeatureSpace(random_state=0).fit(feats)


@pytest.mark.parametrize("cell, rule, words", [
    ((30, 30), "seafloor_unknown", "into open water"),
    ((70, 70), "shallower_than_operating", "at least 3 m deep"),
])
def test_a_launch_on_land_or_too_shallow_is_refused(island, cell, rule, words):
    bathy, feats, space = island
    problem = SurveyProblem(bathy, feats, space, load_vehicle("bluerov2"), 200.0)
    x, y = bathy.rc_to_xy(*cell)
    problem.start = np.array([float(x), float(y)])  # as a problem built elsewhere may hold it
    with pytest.raises(PlanningError) as got:
        plan_multistart(get_planner("rrt"), problem, Termination(max_iterations=100))
    msg = str(got.value)
    assert "not a safe place to start" in msg and f"({rule})" in msg and words in msg, msg
    # and the problem itself refuses such a launch when it is built with one
    with pytest.raises(PlanningError, match=rule):
        SurveyProblem(bathy, feats, space, load_vehicle("bluerov2"), 200.0,
                      start=problem.start)


def test_a_feasible_problem_passes_once_and_is_remembered(small):
    bathy, feats, space = small
    v = load_vehicle("sparus2")
    free = SurveyProblem(bathy, feats, space, v, 200.0)
    launch = _flyable(free, *np.mean(np.reshape(bathy.bounds, (2, 2)), axis=0))
    problem = SurveyProblem(bathy, feats, space, v, 200.0, start=launch, recover=launch)
    precheck(problem, 10.0)
    key, verdict = problem.__dict__["_precheck"]
    assert verdict is None
    precheck(problem, 10.0)
    assert problem.__dict__["_precheck"][0] is key  # the verdict kept, not made again


def test_no_message_says_rejections_none(small):
    assert "none" not in fmt_counts(Counter())
    bathy, feats, space = small
    problem = SurveyProblem(bathy, feats, space, load_vehicle("bluerov2"), 200.0)
    why, fix = why_no_plan(problem, Counter())
    assert "rejections: none" not in why and fix
    why, fix = why_no_plan(problem, Counter({"rise_too_steep": 8, "turn": 2}))
    assert "most legs the checks refused (8 of 10)" in why and "climbed more steeply" in why
    assert "rejections: rise_too_steep 8, turn 2" in why and "--expansion" in fix


# ---------------------------------------------------------------------- the property
def _draw(bathy, feats, space, vehicle, rng):
    """A random field dive on the site, or None: a budget of a few expansions, a launch
    anywhere flyable, a no-go ring around it (sometimes with a gap) or a random convex zone
    near it or neither, and no recovery point, the launch, or a point up to a budget away."""
    cell = bathy.cell_size
    for _ in range(25):
        e = float(rng.uniform(8, 20) * cell)
        budget = float(rng.uniform(3, 10) * e)
        launch = bathy.random_valid_xy(1, rng)[0]
        zones = []
        kind = rng.random()
        room = vehicle.zone_buffer_m + vehicle.waypoint_tolerance_m + \
            vehicle.initial_position_error_m
        if kind < 0.45:
            r_in = room + rng.uniform(0.25, 1.25) * e
            w = rng.uniform(2, 8) * cell
            ring = Point(launch).buffer(r_in + w).difference(Point(launch).buffer(r_in))
            if rng.random() < 0.25:
                a = rng.uniform(0, 2 * math.pi)
                gap = launch + (r_in + w / 2) * np.array([math.cos(a), math.sin(a)])
                ring = ring.difference(Point(gap).buffer(rng.uniform(1, 4) * cell))
            zones.append(Zone("ring", ring))
        elif kind < 0.7:
            a = rng.uniform(0, 2 * math.pi)
            c = launch + rng.uniform(0.1, 0.5) * budget * np.array([math.cos(a), math.sin(a)])
            k = int(rng.integers(3, 9))
            ang = rng.uniform(0, 2 * math.pi, k)
            rad = rng.uniform(0.05, 0.3) * budget * rng.uniform(0.3, 1, k)
            corners = c + rad[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
            zones.append(Zone("blob", MultiPoint(corners).convex_hull))
        u = rng.random()
        recover = None if u < 0.35 else launch.copy()
        if u >= 0.55:
            a = rng.uniform(0, 2 * math.pi)
            recover = launch + rng.uniform(0.05, 1.0) * budget * np.array([math.cos(a),
                                                                           math.sin(a)])
        fg = FieldGeometry(crs=bathy.crs, zones=tuple(zones),
                           buffer_m=vehicle.zone_buffer_m) if zones else None
        try:
            return SurveyProblem(bathy, feats, space, vehicle, budget, expansion_m=e,
                                 start=launch, recover=recover, field_geometry=fg)
        except AuvMissionError:
            continue  # the problem itself refuses the draw: drawn again
    return None


def test_the_precheck_never_refuses_a_problem_the_planner_can_plan(small, monkeypatch):
    bathy, feats, space = small
    still = dataclasses.replace(load_vehicle("bluerov2"), nav_drift_pct=0.0,
                                initial_position_error_m=0.0)
    vehicles = (load_vehicle("sparus2"), load_vehicle("bluerov2"), still)
    # the search alone, as if there were no precheck
    monkeypatch.setattr(base, "precheck", lambda *a, **k: None)
    seen = Counter()
    wrong = []
    for seed in range(PROPERTY_DRAWS):
        rng = np.random.default_rng(seed)
        problem = _draw(bathy, feats, space, vehicles[seed % len(vehicles)], rng)
        if problem is None:
            seen["no draw"] += 1
            continue
        planner = get_planner("rrt", n_rerank=1)
        why = refusal(problem, planner.reach_from_launch_m(problem))
        try:
            planner.plan(problem, Termination(max_iterations=PROPERTY_ITERATIONS), seed=seed)
            found = True
        except PlanningError:
            found = False
        seen[("refused" if why else "passed", "plan" if found else "no plan")] += 1
        if why and found:
            wrong.append(f"seed {seed}: refused ({why}) but InfoRRT planned it")
    assert not wrong, "\n".join(wrong)
    # neither side vacuous
    assert seen[("refused", "no plan")] >= 5 and seen[("passed", "plan")] >= 10, seen


# ---------------------------------------------------------------------- the command
def test_a_failing_plan_is_one_line_naming_what_blocked_it(tmp_path):
    x0, y0, x1, y1 = Bathymetry.open(CROP).bounds
    out = tmp_path / "p.geojson"
    args = ("plan", CROP, "--vehicle", "sparus2", "--budget", 720,
            "--launch", f"{x0 + 200:.1f},{y0 + 500:.1f}",
            "--recover", f"{x0 + 900:.1f},{y0 + 500:.1f}", "-o", out)
    res = CliRunner().invoke(cli, [str(a) for a in args])
    assert res.exit_code == 2, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit)
    err = res.stderr.rsplit("\r", 1)[-1].strip()
    assert err.startswith("error: ") and len(err.splitlines()) == 1, res.stderr
    assert "Traceback" not in res.output and "rejections: none" not in res.output
    for words in ("found no feasible plan", "recovery_position", "700 m away",
                  "raise --budget to at least ~", "stopped after", "not run"):
        assert words in err, err
    assert not out.exists()
