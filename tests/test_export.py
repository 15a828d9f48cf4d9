"""Every mission that export writes, from any planner, for any vehicle, validates clean."""

from __future__ import annotations

import json

import numpy as np
import pytest
from lxml import etree
from pymavlink import mavwp

from auvmission import formats
from auvmission.core.errors import OutputExistsError, ValidationFailed
from auvmission.predive.export import export_plan
from auvmission.pipeline import build_problem, run_planner
from auvmission.planners import planner_names
from auvmission.planners.plan import SurveyPlan
from auvmission.terrain.synthetic import make_site
from auvmission.mission.model import Mission
from auvmission.predive.validate import validate, validate_file
from auvmission.vehicle.profile import load_vehicle

ITER = {"rrt": 250, "mcts": 30, "templates": 60, "transect": 1, "tsp": 30}
TARGETS = {"sparus2": ["dive.xml"], "bluerov2": ["dive.waypoints", "dive.plan"],
           "generic": ["dive.csv"]}


@pytest.fixture(scope="module")
def site():
    return make_site(rows=120, cols=120, seed=3)


@pytest.fixture(scope="module")
def problems(site, crop_path):
    # Each vehicle gets its own plan: its drift radius, turn radius and limits shape the plan,
    # and a plan made for one vehicle need not be safe for another (the validator says so).
    return {(where, vehicle): build_problem(src, vehicle, budget)
            for where, src, budget in [("synthetic", site.bathymetry, 600.0),
                                       ("duxbury", crop_path, 700.0)]
            for vehicle in TARGETS}


@pytest.mark.parametrize("vehicle", list(TARGETS))
@pytest.mark.parametrize("where", ["synthetic", "duxbury"])
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("name", planner_names())
def test_exported_missions_validate_clean(problems, where, vehicle, name, seed, tmp_path):
    problem = problems[(where, vehicle)]
    _, plan = run_planner(problem, name, iterations=ITER.get(name, 50), time_limit=20,
                          restarts=1, seed=seed, params={}, progress=False)
    v = load_vehicle(vehicle)
    for fname in TARGETS[vehicle]:
        out = tmp_path / f"{vehicle}_{fname}"
        res = export_plan(plan, v, problem.bathymetry, out)
        assert res.report.passed, res.report.to_text()
        # and the written file, read back from disk, passes the pre-dive check too
        rep = validate_file(out, problem.bathymetry, v)
        assert rep.passed, rep.to_text()
        assert rep.totals["min_altitude_m"] >= v.min_safe_altitude_m - 1e-6


def test_plan_for_one_vehicle_is_checked_against_another(problems):
    """A sparus2 plan exported for a vehicle with a larger drift radius is judged by that one."""
    problem = problems[("duxbury", "sparus2")]
    generic = load_vehicle("generic")
    sparus = load_vehicle("sparus2")
    assert generic.nav_drift_pct > sparus.nav_drift_pct
    _, plan = run_planner(problem, "mcts", iterations=30, time_limit=20, restarts=1, seed=5,
                          params={}, progress=False)
    own = validate(Mission.from_plan(plan, sparus, problem.bathymetry), problem.bathymetry, sparus)
    other = validate(Mission.from_plan(plan, generic, problem.bathymetry), problem.bathymetry,
                     generic)
    assert own.passed
    assert other.totals["max_drift_radius_m"] > own.totals["max_drift_radius_m"]


def _manual_plan(problem, pts):
    b = problem.bathymetry
    x0, y0, _, _ = b.bounds
    wp = np.array([[x0 + px, y0 + py] for px, py in pts])
    return SurveyPlan(wp, b.crs_string, budget_m=5000, vehicle="sparus2",
                      bathymetry_sha256=b.sha256)


def test_failing_mission_is_not_written(problems, tmp_path):
    problem = problems[("duxbury", "sparus2")]
    # A long leg straight over the rock outcrops: altitude mode asks more than a 15 % climb.
    plan = _manual_plan(problem, [(100, 100), (500, 150), (600, 600), (200, 800)])
    out = tmp_path / "dive.xml"
    with pytest.raises(ValidationFailed) as err:
        export_plan(plan, load_vehicle("sparus2"), problem.bathymetry, out)
    assert not out.exists() and not err.value.report.passed
    assert err.value.exit_code == 3
    # --force writes it anyway, and depth mode makes it safe
    res = export_plan(plan, load_vehicle("sparus2"), problem.bathymetry, out, force=True)
    assert out.exists() and not res.report.passed
    safe = export_plan(plan, load_vehicle("sparus2"), problem.bathymetry, tmp_path / "d.xml",
                       vertical_mode="depth")
    assert safe.report.passed, safe.report.to_text()


def test_outputs_are_checked_by_third_party_readers(problems, tmp_path):
    problem = problems[("duxbury", "sparus2")]
    plan = _manual_plan(problem, [(100, 100), (400, 120), (450, 400)])
    wp = tmp_path / "d.waypoints"
    export_plan(plan, load_vehicle("bluerov2"), problem.bathymetry, wp)
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(wp))
    assert n == len(wp.read_text().splitlines()) - 1
    xml = tmp_path / "d.xml"
    export_plan(plan, load_vehicle("sparus2"), problem.bathymetry, xml, vertical_mode="depth")
    root = etree.parse(str(xml)).getroot()
    assert root[0].tag == "version" and root[0].text == "2.0"
    pl = tmp_path / "d.plan"
    export_plan(plan, load_vehicle("bluerov2"), problem.bathymetry, pl)
    doc = json.loads(pl.read_text())
    assert all(len(i["params"]) == 7 for i in doc["mission"]["items"])
    with pytest.raises(OutputExistsError):
        export_plan(plan, load_vehicle("bluerov2"), problem.bathymetry, pl)
    assert formats.read(pl).waypoints
