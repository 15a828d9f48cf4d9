import dataclasses
import math

import affine
import numpy as np
import pytest

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.corridor import Corridor, exact_extremes
from auvmission.core.errors import InputError
from auvmission.motion.field import Drift
from auvmission.core.geo import to_lonlat
from auvmission.mission.model import TERRAIN_SPLIT_FACTOR, Mission, MissionWaypoint
from auvmission.planners.plan import SurveyPlan

X0, Y0 = 500_000.0, 4_600_000.0
CRS = "EPSG:32619"


def bathy(depth):
    return Bathymetry.from_array(np.asarray(depth, dtype=float), affine.Affine(5, 0, X0, 0, -5, Y0), CRS)


def flat(d=30.0, n=200):
    return bathy(np.full((n, n), d))


def plan(*pts, crs=CRS):
    return SurveyPlan(np.array([[X0 + x, Y0 - y] for x, y in pts], dtype=float), crs)


def underwater_legs(m):
    """(start wp, end wp) pairs of the legs flown under water."""
    w = m.waypoints
    return [(w[k], w[k + 1]) for k in range(1, len(w) - 2)]


def assert_safe(m, b, v):
    """Safe under both readings of a depth leg: held at the arrival depth, or a straight ramp."""
    for a, c in underwater_legs(m):
        if a.mode != "depth" or c.mode != "depth":
            continue
        xy, s, sf = b.sample_segment((a.x, a.y), (c.x, c.y), b.cell_size / 4)
        frac = s / s[-1] if s[-1] > 0 else np.zeros_like(s)
        ramp = a.depth_m + frac * (c.depth_m - a.depth_m)
        assert np.nanmin(sf - ramp) >= v.min_safe_altitude_m - 1e-6
        assert np.nanmin(sf - c.depth_m) >= v.min_safe_altitude_m - 1e-6
        assert c.depth_m <= v.max_depth_m + 1e-9


def test_structure_start_end_and_defaults(rov, sparus):
    p = plan((50, 50), (400, 60), (400, 300))
    m = Mission.from_plan(p, rov, flat())
    assert m.crs == CRS and m.vehicle == "bluerov2"
    w = m.waypoints
    assert (w[0].kind, w[0].mode, w[0].depth_m) == ("start", "surface", 0.0)
    assert (w[-1].kind, w[-1].mode) == ("end", "surface")
    assert (w[0].x, w[0].y) == (w[1].x, w[1].y)
    assert (w[-1].x, w[-1].y) == (w[-2].x, w[-2].y)
    assert w[1].kind == "transit" and {x.kind for x in w[2:-1]} == {"survey"}
    assert {x.mode for x in w[1:-1]} == {"depth"}  # bluerov2 flies depths only
    assert all(x.speed_m_s == rov.cruise_speed_m_s and x.tolerance_m == rov.waypoint_tolerance_m for x in w)
    lon, lat = to_lonlat(CRS, w[3].x, w[3].y)
    assert (w[3].lon, w[3].lat) == pytest.approx((float(lon), float(lat)), abs=1e-12)
    ms = Mission.from_plan(p, sparus, flat())
    assert {x.mode for x in ms.waypoints[1:-1]} == {"altitude"}  # COLA2 has altitude mode
    assert {x.altitude_m for x in ms.waypoints[1:-1]} == {sparus.survey_altitude_m}
    assert Mission.from_plan(p, sparus, flat(), vertical_mode="depth").modes()[1:-1] == ["depth"] * 3


def test_depth_rule_on_flat_seafloor(rov):
    m = Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(30.0))
    assert [x.depth_m for x in m.waypoints[1:-1]] == pytest.approx([30 - rov.survey_altitude_m] * 2)


def test_depth_never_deeper_than_the_rating(rov):
    m = Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(400.0))
    assert [x.depth_m for x in m.waypoints[1:-1]] == [rov.max_depth_m] * 2


def test_min_operating_depth_unless_unsafe(rov):
    # 2.5 m of water: survey altitude would put it at 0.5 m, above the 1 m operating depth
    m = Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(2.5))
    assert [x.depth_m for x in m.waypoints[1:-1]] == pytest.approx([rov.min_operating_depth_m] * 2)
    # 1.6 m: the operating depth would leave less than the 1 m safe altitude: safety wins
    m = Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(1.6))
    assert [x.depth_m for x in m.waypoints[1:-1]] == pytest.approx([0.6, 0.6])
    with pytest.raises(InputError, match="too shallow"):
        Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(0.8))


def test_safe_over_the_shallowest_seafloor_of_each_leg(rov):
    rng = np.random.default_rng(0)
    r, c = np.mgrid[0:200, 0:200]
    depth = 40 + 8 * np.sin(c / 9.0) + 6 * np.cos(r / 13.0) + rng.uniform(0, 0.5, (200, 200))
    b = bathy(depth)
    pts = [tuple(rng.uniform(30, 960, 2)) for _ in range(6)]
    m = Mission.from_plan(plan(*pts), rov, b)
    assert_safe(m, b, rov)
    # consecutive depth changes respect the vehicle's rise and descent limits
    for a, c2 in underwater_legs(m):
        dh = math.hypot(c2.x - a.x, c2.y - a.y)
        dz = c2.depth_m - a.depth_m
        assert -dz <= dh * rov.max_rise_pct / 100 + 1e-6
        assert dz <= dh * rov.max_descent_pct / 100 + 1e-6


def test_step_in_the_seafloor_rises_early_enough(rov):
    depth = np.full((200, 200), 60.0)
    depth[:, 100:] = 20.0  # a 40 m cliff at x = 500 m
    b = bathy(depth)
    v = dataclasses.replace(rov, max_rise_pct=20.0)
    m = Mission.from_plan(plan((50, 50), (950, 50)), v, b)
    assert_safe(m, b, v)
    for a, c in underwater_legs(m):
        dh = math.hypot(c.x - a.x, c.y - a.y)
        assert a.depth_m - c.depth_m <= dh * 0.2 + 1e-6


def test_long_legs_are_split(rov, sparus):
    p = plan((20, 50), (980, 50))
    m = Mission.from_plan(p, rov, flat())
    legs = np.hypot(*np.diff(m.xy()[1:-1], axis=0).T)
    assert legs.max() <= rov.max_leg_length_m + 1e-6
    assert len(legs) == math.ceil(960 / rov.max_leg_length_m)
    assert legs.sum() == pytest.approx(960.0)
    assert any("split" in n for n in m.notes)
    ms = Mission.from_plan(p, dataclasses.replace(sparus, max_leg_length_m=100.0), flat())
    assert len(ms.waypoints) == 2 + 1 + 10


def test_terrain_split_keeps_the_vehicle_near_survey_altitude(rov):
    r, c = np.mgrid[0:200, 0:200]
    b = bathy(20 + 0.3 * c)  # a 6 % slope: 60 m of relief along the leg
    # Without navigation drift the bound holds over the nominal track itself.
    exact = dataclasses.replace(rov, nav_drift_pct=0.0, initial_position_error_m=0.0)
    m = Mission.from_plan(plan((20, 50), (980, 50)), exact, b)
    assert len(m.waypoints) > 4 + 960 // rov.max_leg_length_m
    for a, c2 in underwater_legs(m):
        _, _, sf = b.sample_segment((a.x, a.y), (c2.x, c2.y), 2.5)
        assert sf.max() - c2.depth_m <= TERRAIN_SPLIT_FACTOR * rov.survey_altitude_m + 0.5
    assert_safe(m, b, exact)
    # With drift, each depth leg keeps its altitude over the shallowest seafloor the vehicle
    # may be over (within the drift radius, as the validator computes it), and sits higher
    # over the nominal track than the split's bound only by the relief the drift adds.
    md = Mission.from_plan(plan((50, 50), (950, 50)), rov, b)  # drift radius clear of the edges
    drift = Drift.of(rov)
    corridor = Corridor(b)
    for a, c2 in underwater_legs(md):
        xy, _, sf = b.sample_segment((a.x, a.y), (c2.x, c2.y), 2.5)
        r = drift.radius(c2.along_track_m)
        shallow, _, known = exact_extremes(b, xy, np.full(len(xy), r))
        assert known.all()
        assert c2.depth_m <= shallow.min() - rov.survey_altitude_m + 1e-6
        band_shallow, _, _ = corridor.extremes(xy, r)
        extra = sf.min() - min(sf.min(), np.nanmin(band_shallow))
        assert sf.max() - c2.depth_m <= TERRAIN_SPLIT_FACTOR * rov.survey_altitude_m + extra + 0.5
    assert_safe(md, b, rov)
    # the same leg over flat water needs no terrain split
    mf = Mission.from_plan(plan((20, 50), (980, 50)), rov, flat())
    assert len(mf.waypoints) < len(m.waypoints)


def test_altitude_mode_falls_back_to_depth_beyond_the_rating(sparus):
    depth = np.full((200, 200), 50.0)
    depth[:, 120:] = 400.0  # deeper than 200 m rating + 3 m altitude
    m = Mission.from_plan(plan((50, 50), (400, 50), (900, 50)), sparus, bathy(depth))
    modes = m.modes()[1:-1]
    assert modes[0] == "altitude" and modes[-1] == "depth"
    assert all(w.depth_m <= sparus.max_depth_m for w in m.waypoints if w.mode == "depth")


def test_along_track_and_eta(rov):
    p = plan((50, 50), (250, 50), (250, 250))
    m = Mission.from_plan(p, rov, flat(30.0))
    d = 30.0 - rov.survey_altitude_m
    assert [w.along_track_m for w in m.waypoints] == pytest.approx([0, 0, 200, 400, 400])
    eta = np.cumsum([0, d, 200, 200, d]) / rov.cruise_speed_m_s
    assert [w.eta_s for w in m.waypoints] == pytest.approx(eta)
    assert m.length_m == pytest.approx(p.length_m)
    assert m.duration_s == pytest.approx(eta[-1])
    assert m.lonlat().shape == (5, 2) and m.xy().shape == (5, 2)


def test_bad_input(rov, sparus):
    with pytest.raises(InputError, match="no waypoints"):
        Mission.from_plan(SurveyPlan(np.zeros((0, 2)), CRS), rov, flat())
    with pytest.raises(InputError, match="CRS"):
        Mission.from_plan(plan((50, 50), (300, 50), crs="EPSG:32618"), rov, flat())
    with pytest.raises(InputError, match="plan waypoint 2 .*outside the bathymetry"):
        Mission.from_plan(plan((50, 50), (300, 50), (5000, 50)), rov, flat())
    depth = np.full((200, 200), 30.0)
    depth[10, 60] = np.nan
    with pytest.raises(InputError, match="plan waypoint 1 .*no valid depth"):
        Mission.from_plan(plan((50, 50), (302.5, 52.5)), rov, bathy(depth))
    with pytest.raises(InputError, match="altitude"):
        Mission.from_plan(plan((50, 50), (300, 50)), rov, flat(), vertical_mode="altitude")
    with pytest.raises(InputError, match="vertical mode"):
        Mission.from_plan(plan((50, 50), (300, 50)), sparus, flat(), vertical_mode="hover")


def test_single_waypoint_and_duplicates(rov):
    m = Mission.from_plan(plan((50, 50)), rov, flat())
    assert [w.kind for w in m.waypoints] == ["start", "transit", "end"]
    m = Mission.from_plan(plan((50, 50), (50, 50), (200, 50)), rov, flat())
    assert len(m.waypoints) == 4


def test_waypoint_validation_and_from_lonlat():
    with pytest.raises(InputError, match="mode"):
        MissionWaypoint(0, 0, 0, 0, "hover", None, None, 1, 1)
    with pytest.raises(InputError, match="depth_m"):
        MissionWaypoint(0, 0, 0, 0, "depth", None, None, 1, 1)
    w = MissionWaypoint(0, 0, 0, 0, "surface", 5.0, 2.0, 1, 1)
    assert (w.depth_m, w.altitude_m) == (0.0, None)
    m = Mission.from_lonlat([
        dict(lat=41.5, lon=-69.0, mode="surface", kind="start", speed_m_s=1, tolerance_m=2),
        dict(lat=41.5, lon=-69.0, mode="depth", depth_m=10.0, kind="transit", speed_m_s=1, tolerance_m=2),
        dict(lat=41.501, lon=-69.0, mode="altitude", altitude_m=3.0, speed_m_s=0.5, tolerance_m=2),
    ])
    assert m.crs == "EPSG:32619"
    assert m.waypoints[2].along_track_m == pytest.approx(111.0, abs=0.5)
    # the leg into an altitude waypoint has no known depth change: horizontal time only
    assert m.duration_s == pytest.approx(10.0 + m.waypoints[2].along_track_m / 0.5)
