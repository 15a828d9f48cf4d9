"""The dive's ends (rules ``launch_position`` and ``recovery_position``) on crafted missions with
known answers, each with its clean twin; the export gate checks the plan's own launch and
recovery, and a QGroundControl .plan carries the recovery point as its rally point."""

import dataclasses

import numpy as np
import pytest
from affine import Affine

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import ValidationFailed
from auvmission.predive.export import export_plan
from auvmission.formats.mavlink import plan_recovery_point
from auvmission.core.geo import to_lonlat
from auvmission.mission.model import Mission
from auvmission.planners.plan import SurveyPlan
from auvmission.predive.validate import validate

CELL = 5.0
X0, Y0 = 358000.0, 4680000.0
CRS = "EPSG:32619"
#: The crafted dive: one straight 1100 m survey line, from START to END (no turns, so the drift
#: radius at the end is the Sparus II's 5 m + 1 % of 1100 m = 16 m exactly).
START = np.array([X0 + 100.0, Y0])
END = np.array([X0 + 1200.0, Y0])
DRIFT_AT_END = 5.0 + 0.01 * 1100.0


@pytest.fixture(scope="module")
def flat():
    """30 m of water over 2 km x 400 m around the line."""
    rows, cols = 80, 400
    return Bathymetry.from_array(np.full((rows, cols), 30.0),
                                 Affine(CELL, 0, X0, 0, -CELL, Y0 + 200.0), CRS)


def line_mission(vehicle):
    """Start at the surface above START, a depth leg to END at 27 m, surface there."""
    pts = np.array([START, START + [500.0, 0.0], END])
    lon, lat = to_lonlat(CRS, pts[:, 0], pts[:, 1])
    recs = [dict(lat=lat[0], lon=lon[0], mode="surface", kind="start")]
    recs += [dict(lat=la, lon=lo, mode="depth", depth_m=27.0, kind=k)
             for la, lo, k in zip(lat, lon, ("transit", "survey", "survey"))]
    recs.append(dict(lat=lat[-1], lon=lon[-1], mode="surface", kind="end"))
    for r in recs:
        r.update(speed_m_s=vehicle.cruise_speed_m_s, tolerance_m=vehicle.waypoint_tolerance_m,
                 imaging=r["kind"] == "survey")
    return Mission.from_lonlat(recs, crs=CRS, vehicle=vehicle.name)


def findings(report, rule):
    return [f for f in report.findings if f.rule == rule]


def test_the_crafted_dive_passes_with_its_ends_where_they_are(flat, sparus):
    rep = validate(line_mission(sparus), flat, sparus, launch=START, recover=END)
    assert rep.passed and rep.findings == [], rep.to_text()
    t = rep.totals
    assert t["launch_distance_m"] == pytest.approx(0.0, abs=1e-3)
    assert t["recovery_distance_m"] == pytest.approx(0.0, abs=1e-3)
    assert t["recovery_drift_radius_m"] == pytest.approx(DRIFT_AT_END, abs=1e-6)
    assert t["recovery_radius_m"] == sparus.waypoint_tolerance_m  # the default, as for plan
    assert "end 0.0 m from the recovery point" in rep.to_text()


def test_an_end_500_m_from_the_recovery_point_fails_and_its_twin_passes(flat, sparus):
    recovery = END + [0.0, 500.0]
    rep = validate(line_mission(sparus), flat, sparus, launch=START, recover=recovery)
    assert not rep.passed
    (f,) = findings(rep, "recovery_position")
    assert f.severity == "error" and f.waypoint == 4
    assert f.measured == pytest.approx(500.0, abs=0.01)
    assert f.limit == pytest.approx(sparus.waypoint_tolerance_m)  # 3 m: the drift cannot fit
    lon, lat = to_lonlat(CRS, np.array([recovery[0]]), np.array([recovery[1]]))
    # what, where (the end and the recovery point), by how much, what to do
    assert f"({lat[0]:.6f}, {lon[0]:.6f})" in f.message and "500.0 m from" in f.message
    assert f"at {f.lat:.6f}, {f.lon:.6f}" in f.message and "497.0 m beyond" in f.message
    assert "end the mission within 3.0 m" in f.message
    assert validate(line_mission(sparus), flat, sparus, recover=END).passed


def test_a_start_away_from_the_launch_fails_and_within_the_fix_error_passes(flat, sparus):
    # the Sparus II's initial position error is 5 m: 4.9 m off is the launch, 5.2 m is not
    for off, ok in ((500.0, False), (5.2, False), (4.9, True), (0.0, True)):
        rep = validate(line_mission(sparus), flat, sparus, launch=START + [0.0, off])
        assert rep.passed is ok, (off, rep.to_text())
        if not ok:
            (f,) = findings(rep, "launch_position")
            assert f.waypoint == 0 and f.measured == pytest.approx(off, abs=0.01)
            assert f.limit == sparus.initial_position_error_m == 5.0
            assert f"{off:.1f} m from the launch" in f.message and "--launch" in f.message


def test_the_drift_radius_at_the_end_must_fit_in_the_radius(flat, sparus):
    """R = 50 m, r = 16 m at the end: an end 40 m away is inside the radius but the vehicle may
    surface 56 m away (fails, the end allowed 34 m); 30 m away it surfaces within 46 m (passes)."""
    def rep(d, radius, vehicle=sparus):
        return validate(line_mission(vehicle), flat, vehicle, recover=END + [0.0, d],
                        recover_radius_m=radius)

    bad = rep(40.0, 50.0)
    (f,) = findings(bad, "recovery_position")
    assert f.measured == pytest.approx(40.0, abs=0.01)
    assert f.limit == pytest.approx(50.0 - DRIFT_AT_END, abs=1e-6)
    assert "inside the 50.0 m recovery radius" in f.message
    assert f"surface {40.0 + DRIFT_AT_END:.1f} m from it" in f.message
    assert bad.totals["recovery_surfacing_within_m"] == pytest.approx(40.0 + DRIFT_AT_END,
                                                                      abs=0.01)
    assert rep(30.0, 50.0).passed
    assert not rep(34.2, 50.0).passed and rep(33.8, 50.0).passed
    # without drift the same end 40 m away fits the 50 m radius
    still = dataclasses.replace(sparus, nav_drift_pct=0.0, initial_position_error_m=0.0)
    assert rep(40.0, 50.0, still).passed
    # a radius the drift cannot fit in: the end must be the recovery point as the vehicle
    # navigates (within its 3 m waypoint tolerance), whatever the drift
    assert rep(2.9, 10.0).passed and not rep(3.2, 10.0).passed
    assert rep(0.9, 1.0).passed and not rep(1.2, 1.0).passed  # never beyond R itself


def test_the_export_gate_checks_the_plans_launch_and_recovery(flat, sparus, tmp_path):
    pts = np.array([START, START + [500.0, 0.0], END])

    def plan(recover):
        return SurveyPlan(pts, CRS, vehicle="sparus2", launch=list(START), recover=list(recover),
                          recover_radius_m=3.0)

    out = tmp_path / "dive.xml"
    with pytest.raises(ValidationFailed) as exc:
        export_plan(plan(END + [0.0, 500.0]), sparus, flat, out)
    assert "recovery_position" in exc.value.report.rules_fired() and not out.exists()
    res = export_plan(plan(END), sparus, flat, out)
    assert res.written and res.report.totals["recovery_distance_m"] == pytest.approx(0, abs=1e-3)


def test_a_qgroundcontrol_plan_carries_the_recovery_as_its_rally_point(flat, rov, tmp_path):
    pts = np.array([START, START + [500.0, 0.0], END])
    recovery = END + [0.0, 2.0]
    plan = SurveyPlan(pts, CRS, vehicle="bluerov2", launch=list(START), recover=list(recovery))
    out = tmp_path / "dive.plan"
    export_plan(plan, rov, flat, out)
    lon, lat = to_lonlat(CRS, np.array([recovery[0]]), np.array([recovery[1]]))
    got = plan_recovery_point(out)
    assert got[2] == 1 and got[0] == pytest.approx(lat[0], abs=1e-9) \
        and got[1] == pytest.approx(lon[0], abs=1e-9)
    # a plan without a recovery point writes no rally point
    export_plan(SurveyPlan(pts, CRS), rov, flat, tmp_path / "free.plan")
    assert plan_recovery_point(tmp_path / "free.plan") == (None, None, 0)
