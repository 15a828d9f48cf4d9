"""A planned path passes the validator: every planner, both shipped vehicles, on synthetic sites
of 0.5 m and 2 m cells (the resolutions where a turn arc or a baseline of one cell against two
could let a rise or a descent through), with a launch, a recovery point and a no-go zone beside
the launch; the plan goes through the real export gate (the file the vehicle loads, read back
and replayed with its turn arcs) and must come out with no validator error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from shapely.geometry import Point

from auvmission.errors import PlanningError, ValidationFailed
from auvmission.export import export_plan
from auvmission.field import FieldGeometry, Zone
from auvmission.pipeline import build_problem, run_planner
from auvmission.planners import get_planner, planner_names
from auvmission.planners.start import choose_start
from auvmission.synthetic import make_site
from auvmission.vehicle import load_vehicle

SITES = {"0.5 m": (300, 0.5, 3), "2 m": (150, 2.0, 1)}  # cells per side, cell size, seed
_LAUNCH = {}  # (site, vehicle) -> a launch the vehicle can leave
EXT = {"cola2": "xml", "mavlink": "waypoints", "csv": "csv"}


@pytest.fixture(scope="module", params=sorted(SITES))
def site(request):
    n, cell, seed = SITES[request.param]
    return request.param, make_site(rows=n, cols=n, cell_size_m=cell, seed=seed).bathymetry


@pytest.mark.parametrize("vehicle", ["sparus2", "bluerov2"])
@pytest.mark.parametrize("name", planner_names())
def test_the_export_gate_passes_the_planners_own_plans(site, vehicle, name, tmp_path):
    label, bathy = site
    v = load_vehicle(vehicle)
    x0, y0, x1, y1 = bathy.bounds
    budget = 1.5 * min(x1 - x0, y1 - y0)
    if (label, vehicle) not in _LAUNCH:
        free = build_problem(bathy, v, budget, seed=7)
        _LAUNCH[label, vehicle] = choose_start(free, np.random.default_rng(7))
    launch = _LAUNCH[label, vehicle]
    # a no-go zone 20 % of the site away from the launch, towards the site's centre
    centre = np.array([(x0 + x1) / 2, (y0 + y1) / 2])
    towards = (centre - launch) / max(np.hypot(*(centre - launch)), 1e-9)
    zone = Point(*(launch + towards * 0.2 * (x1 - x0))).buffer(0.05 * (x1 - x0))
    problem = build_problem(bathy, v, budget, start=tuple(launch), recover="launch", seed=7)
    fg = FieldGeometry(crs=bathy.crs, zones=(Zone("beside", zone),), buffer_m=v.zone_buffer_m)
    # the constraints (and the router) are rebuilt with the zone
    problem = dataclasses.replace(problem, field_geometry=fg, constraints=None)
    c = get_planner(name).checks
    its = c.iterations if c.field_iterations is None else c.field_iterations
    try:
        _, plan = run_planner(problem, name, iterations=its, restarts=1, seed=7)
    except PlanningError as exc:
        pytest.skip(f"{name} found no plan here ({exc}); nothing to validate")
    out = tmp_path / f"dive.{EXT[v.default_format]}"
    try:
        result = export_plan(plan, v, bathy, out)
    except ValidationFailed as exc:
        pytest.fail(f"{name} planned for {vehicle} on the {label} site what its own export "
                    f"refuses:\n{exc.report.to_text()}")
    assert result.written and out.exists() and not result.report.errors
