"""Each validator rule on a crafted mission with a known answer, and its clean twin."""

import dataclasses

import numpy as np
import pytest
from affine import Affine

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.core.errors import InputError
from auvmission.core.geo import to_lonlat
from auvmission.mission.model import Mission
from auvmission.predive.validate import validate

CELL = 5.0
X0, Y0 = 358000.0, 4680000.0
CRS = "EPSG:32619"


def site(depth_fn, rows=80, cols=400):
    """Bathymetry whose depth is depth_fn(x_offset_m, y_offset_m) at cell centres."""
    r, c = np.mgrid[0:rows, 0:cols]
    xo = (c + 0.5) * CELL
    yo = (rows - r - 0.5) * CELL  # metres north of the grid's south edge
    return Bathymetry.from_array(depth_fn(xo, yo), Affine(CELL, 0, X0, 0, -CELL, Y0 - 400 + rows * CELL),
                                 CRS)


def mission(points, vehicle, bathy=None):
    """points: (x_offset, y_offset, mode, value) survey waypoints; adds start and end at surface."""
    xs = np.array([X0 + p[0] for p in points])
    ys = np.array([Y0 - 400 + p[1] for p in points])
    lon, lat = to_lonlat(CRS, xs, ys)
    recs = []
    first = {"mode": "surface", "kind": "start"}
    recs.append(dict(lat=lat[0], lon=lon[0], **first))
    for (px, py, mode, val), lo, la in zip(points, lon, lat):
        kind = "transit" if len(recs) == 1 else "survey"
        rec = dict(lat=la, lon=lo, mode=mode, kind=kind)
        rec["depth_m" if mode == "depth" else "altitude_m"] = val
        recs.append(rec)
    recs.append(dict(lat=lat[-1], lon=lon[-1], mode="surface", kind="end"))
    for r in recs:
        r.setdefault("speed_m_s", vehicle.cruise_speed_m_s)
        r.setdefault("tolerance_m", vehicle.waypoint_tolerance_m)
        r.setdefault("imaging", r["kind"] == "survey")  # the payload on over the survey legs
    return Mission.from_lonlat(recs, crs=CRS, vehicle=vehicle.name)


def flat(depth):
    return lambda x, y: np.full_like(x, depth, dtype=float)


def rules(report):
    return {f.rule for f in report.findings}


def first(report, rule):
    return next(f for f in report.findings if f.rule == rule)


def test_clean_depth_mission_passes(sparus):
    b = site(flat(30.0))
    m = mission([(100, 200, "depth", 27.0), (600, 200, "depth", 27.0), (1200, 200, "depth", 27.0)],
                sparus)
    rep = validate(m, b, sparus)
    assert rep.passed and rep.findings == [], rep.to_text()
    assert rep.totals["min_altitude_m"] == pytest.approx(3.0)
    assert rep.totals["horizontal_m"] == pytest.approx(1100.0, abs=0.5)


def test_ridge_across_depth_leg_is_caught_at_the_ridge(sparus):
    # A ridge at x = 700 m rises to 25.5 m: 1.5 m under a 27 m leg.
    ridge = lambda x, y: 30.0 - 4.5 * np.exp(-(((x - 700.0) / 40.0) ** 2))  # noqa: E731
    m = mission([(100, 200, "depth", 27.0), (650, 200, "depth", 27.0), (1200, 200, "depth", 27.0)],
                sparus)
    rep = validate(m, site(ridge), sparus)
    assert not rep.passed
    f = first(rep, "altitude_below_min")
    # altitude 27 -> 1.5 m when the seafloor reaches 25.5 m: solve for where it first does
    xs = np.linspace(100, 1200, 110001)
    alt = ridge(xs, 0) - 27.0
    x_first = xs[np.argmax(alt < sparus.min_safe_altitude_m)]
    spacing = min(1.0, CELL / 2)
    assert abs((f.along_track_m or 0) - (x_first - 100.0)) <= spacing + 0.5  # bilinear on 5 m cells
    assert f.measured < sparus.min_safe_altitude_m and f.limit == sparus.min_safe_altitude_m
    assert f.waypoint == 3 and f.lat == pytest.approx(42.26, abs=0.05)
    # the clean twin: no ridge
    assert validate(m, site(flat(30.0)), sparus).passed


def test_grounding(sparus):
    bump = lambda x, y: np.where(np.abs(x - 500) < 30, 26.0, 30.0)  # noqa: E731
    m = mission([(100, 200, "depth", 27.0), (900, 200, "depth", 27.0)], sparus)
    rep = validate(m, site(bump), sparus)
    assert "grounding" in rules(rep)
    # bilinear seafloor reaches 27 m at x = 471.25 m (3/4 of the way from the 30 m cell centre at
    # 467.5 m to the 26 m one at 472.5 m)
    assert first(rep, "grounding").along_track_m == pytest.approx(471.25 - 100, abs=1.0)


def test_rise_of_20_pct_for_a_15_pct_vehicle(sparus):
    # Seafloor rising 20 % from x = 400 to 500 m, altitude-mode legs.
    slope = lambda x, y: 40.0 - 0.20 * np.clip(x - 400.0, 0, 100.0)  # noqa: E731
    pts = [(100, 200, "altitude", 3.0), (800, 200, "altitude", 3.0)]
    rep = validate(mission(pts, sparus), site(slope), sparus)
    f = first(rep, "rise_too_steep")
    assert f.measured == pytest.approx(20.0, abs=1.0)
    assert f.along_track_m == pytest.approx(300.0, abs=CELL + 1)
    # the rate-limited vehicle loses altitude on the slope
    assert rep.totals["min_altitude_m"] < 3.0
    # clean twin: the same slope for a 25 % vehicle
    v25 = dataclasses.replace(sparus, max_rise_pct=25.0)
    rep25 = validate(mission(pts, v25), site(slope), v25)
    assert "rise_too_steep" not in rules(rep25)
    assert rep25.totals["min_altitude_m"] == pytest.approx(3.0, abs=0.05)


def test_depth_leg_change_steeper_than_limits(sparus):
    b = site(flat(60.0))
    steep = mission([(100, 200, "depth", 20.0), (200, 200, "depth", 50.0)], sparus)  # 30 % descent
    rep = validate(steep, b, sparus)
    assert "descent_too_steep" not in rules(rep)  # 30 % is exactly the limit
    steeper = mission([(100, 200, "depth", 20.0), (180, 200, "depth", 50.0)], sparus)  # 37.5 %
    assert "descent_too_steep" in rules(validate(steeper, b, sparus))
    rising = mission([(100, 200, "depth", 50.0), (200, 200, "depth", 30.0)], sparus)  # 20 % rise
    assert first(validate(rising, b, sparus), "rise_too_steep").measured == pytest.approx(20.0)


def test_leg_leaving_the_raster(sparus):
    b = site(flat(30.0))
    m = mission([(100, 200, "depth", 27.0), (2500, 200, "depth", 27.0)], sparus)
    rep = validate(m, b, sparus)
    f = first(rep, "seafloor_unknown")
    assert f.along_track_m == pytest.approx(400 * CELL - CELL / 2 - 100, abs=1.5)
    assert "leg_too_long" in rules(rep)  # 2400 m > 750 m


def test_nodata_hole_under_the_track(sparus):
    def holed(x, y):
        d = np.full_like(x, 30.0)
        d[(np.abs(x - 600) < 20) & (np.abs(y - 200) < 20)] = np.nan
        return d

    m = mission([(100, 200, "depth", 27.0), (1000, 200, "depth", 27.0)], sparus)
    assert "seafloor_unknown" in rules(validate(m, site(holed), sparus))


def test_900_m_cola2_leg(sparus):
    b = site(flat(30.0))
    long_leg = mission([(100, 200, "depth", 27.0), (1000, 200, "depth", 27.0)], sparus)
    f = first(validate(long_leg, b, sparus), "leg_too_long")
    assert f.measured == pytest.approx(900.0) and f.limit == 750.0
    ok = mission([(100, 200, "depth", 27.0), (550, 200, "depth", 27.0), (1000, 200, "depth", 27.0)],
                 sparus)
    assert "leg_too_long" not in rules(validate(ok, b, sparus))


def test_energy_reserve(sparus):
    b = site(flat(30.0))
    m = mission([(100, 200, "depth", 27.0), (700, 200, "depth", 27.0), (1300, 200, "depth", 27.0)],
                sparus)
    rep = validate(m, b, sparus)
    t = rep.totals
    # the energy is the draws over the duration plus the payload's while imaging (1200 m at 1 m/s)
    assert t["imaging_s"] == pytest.approx(1200.0, abs=0.5)
    want = ((130.0 + 45.0) * t["duration_s"] + 20.0 * t["imaging_s"]) / 3600.0
    assert t["energy_wh"] == pytest.approx(want)
    assert t["margin_wh"] == pytest.approx(0.8 * 1400.0 - want)
    assert "energy_reserve" not in rules(rep)
    # a battery whose usable 80 % is 1 Wh short of that dive
    small = dataclasses.replace(sparus, battery_capacity_wh=(want - 1.0) / 0.8)
    f = first(validate(m, b, small), "energy_reserve")
    assert f.severity == "error" and f.limit == pytest.approx(80.0)
    assert f.measured == pytest.approx(100.0 * want / small.battery_capacity_wh) and f.measured > 80
    # and 1 Wh to spare: clean
    spare = dataclasses.replace(sparus, battery_capacity_wh=(want + 1.0) / 0.8)
    assert "energy_reserve" not in rules(validate(m, b, spare))
    # a profile with an endurance instead of a battery: checked in time at cruise speed
    timed = dataclasses.replace(sparus, battery_capacity_wh=None, cruise_power_w=None,
                                hotel_power_w=None, endurance_m=t["duration_s"] / 0.8 - 1.0)
    f = first(validate(m, b, timed), "energy_reserve")
    assert f.measured > 80.0 and validate(m, b, timed).totals["energy_wh"] is None
    timed_ok = dataclasses.replace(timed, endurance_m=t["duration_s"] / 0.8 + 1.0)
    assert "energy_reserve" not in rules(validate(m, b, timed_ok))


def test_depth_beyond_rating_and_too_shallow(sparus):
    b = site(flat(300.0))
    m = mission([(100, 200, "depth", 150.0), (600, 200, "depth", 250.0), (1200, 200, "depth", 250.0)],
                dataclasses.replace(sparus, max_descent_pct=100.0))
    v = dataclasses.replace(sparus, max_descent_pct=100.0)
    assert "depth_beyond_rating" in rules(validate(m, b, v))
    shallow = mission([(100, 200, "depth", 1.0), (600, 200, "depth", 1.0)], sparus)
    rep = validate(shallow, site(flat(30.0)), sparus)
    f = first(rep, "shallower_than_operating")
    assert f.severity == "warning" and rep.passed  # a warning does not fail the mission


def test_turn_within_tolerance(sparus):
    b = site(flat(30.0))
    # a 90 degree corner: a 5.7 m radius misses the waypoint by r (sqrt 2 - 1) = 2.4 m < 3 m
    m = mission([(100, 100, "depth", 27.0), (400, 100, "depth", 27.0), (400, 350, "depth", 27.0)],
                sparus)
    assert "turn" not in rules(validate(m, b, sparus))
    slow = dataclasses.replace(sparus, max_turn_rate_deg_s=2.0)  # 28.6 m radius
    f = first(validate(m, b, slow), "turn")
    assert f.waypoint == 2 and f.measured == pytest.approx(28.65 * (2 ** 0.5 - 1), rel=0.01)


def test_zero_length_leg_and_duplicate(sparus):
    b = site(flat(30.0))
    m = mission([(100, 100, "depth", 27.0), (400, 100, "depth", 27.0), (400, 100, "depth", 27.0),
                 (700, 100, "depth", 27.0), (400, 100, "depth", 27.0)], sparus)
    r = rules(validate(m, b, sparus))
    assert {"zero_length_leg", "duplicate_waypoint"} <= r


def test_min_safe_altitude_comes_from_the_profile(sparus):
    # 2 m over flat seafloor: fine for min_safe 1.5, not for a profile asking 2.5
    b = site(flat(30.0))
    m = mission([(100, 100, "depth", 28.0), (600, 100, "depth", 28.0)], sparus)
    assert validate(m, b, sparus).passed
    cautious = dataclasses.replace(sparus, min_safe_altitude_m=2.5, survey_altitude_m=4.0)
    assert "altitude_below_min" in rules(validate(m, b, cautious))
    # and the reverse: fine at the survey altitude, not at a larger minimum safe altitude
    m3 = mission([(100, 100, "altitude", 3.0), (600, 100, "altitude", 3.0)], sparus)
    assert validate(m3, b, sparus).passed
    strict = dataclasses.replace(sparus, min_safe_altitude_m=3.5, survey_altitude_m=5.0)
    assert "altitude_below_min" in rules(validate(m3, b, strict))


def test_bathymetry_elsewhere_and_other_hemisphere(sparus):
    b = site(flat(30.0))
    m = mission([(100, 100, "depth", 27.0), (600, 100, "depth", 27.0)], sparus)
    for w in m.waypoints:
        w.lat = -w.lat
    with pytest.raises(InputError, match="lost sign"):
        validate(m, b, sparus)
    far = mission([(100 + 50000, 100, "depth", 27.0), (600 + 50000, 100, "depth", 27.0)], sparus)
    with pytest.raises(InputError, match="does not cover"):
        validate(far, b, sparus)


def test_report_json_roundtrip(sparus):
    import json

    b = site(flat(30.0))
    m = mission([(100, 200, "depth", 27.0), (1000, 200, "depth", 27.0)], sparus)
    rep = validate(m, b, sparus)
    obj = json.loads(rep.to_json())
    assert obj["verdict"] == "FAIL" and obj["errors"] == 1
    assert obj["findings"][0]["rule"] == "leg_too_long"
    assert "distance" in rep.to_text()
