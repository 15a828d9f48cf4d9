"""Constraints on synthetic grids with known answers, and the vectorised check against the loop."""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import replace

import affine
import numpy as np
import pytest

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.motion.constraints import REASONS, Constraints, angle_diff, heading_of
from auvmission.core.errors import InputError
from auvmission.vehicle.profile import load_vehicle

CELL = 10.0
ROWS, COLS = 40, 70
X0, Y0 = 0.0, ROWS * CELL  # top-left corner; cell centres at x = 5, 15, ...; y = 395, 385, ...
CRS = "EPSG:32619"


def vehicle(**kw):
    base = dict(
        name="test",
        survey_altitude_m=5.0,
        min_safe_altitude_m=2.0,
        min_operating_depth_m=2.0,
        max_depth_m=100.0,
        max_rise_pct=15.0,
        max_descent_pct=30.0,
        cruise_speed_m_s=1.0,
        max_turn_rate_deg_s=30.0,
        max_leg_length_m=1000.0,
        nav_drift_pct=0.0,  # the rules one at a time: the drift corridor has tests of its own
        initial_position_error_m=0.0,
    )
    base.update(kw)
    return replace(load_vehicle("generic"), **base)


def grid(depth, cell=CELL):
    rows = depth.shape[0]
    return Bathymetry.from_array(depth, affine.Affine(cell, 0, X0, 0, -cell, rows * cell), CRS)


def centres_x():
    return X0 + CELL * (np.arange(COLS) + 0.5)


def ridge_site():
    """Flat at 50 m; from x = 200 to 300 the seafloor rises 20 % (50 -> 30 m), then deepens at
    10 % back to 50 m at x = 500. North part (rows 0-9) is land; rows 10-12 hold a 5 m shelf in
    the west and a 150 m hole in the east."""
    x = centres_x()
    prof = np.full(COLS, 50.0)
    up = (x >= 200) & (x <= 300)
    prof[up] = 50.0 - 0.20 * (x[up] - 200)
    down = (x > 300) & (x <= 500)
    prof[down] = 30.0 + 0.10 * (x[down] - 300)
    depth = np.tile(prof, (ROWS, 1))
    depth[:10, :] = -3.0  # land (elevation above the sea) -> invalid
    depth[10:13, :20] = 5.0  # shallow shelf
    depth[10:13, 50:] = 150.0  # deep hole
    return grid(depth)


Y_MID = 200.0  # a row well inside the site


@pytest.fixture
def site():
    return ridge_site()


def test_heading_convention():
    assert heading_of((0, 0), (0, 10)) == pytest.approx(0.0)  # north
    assert heading_of((0, 0), (10, 0)) == pytest.approx(math.pi / 2)  # east
    assert heading_of((0, 0), (-10, 0)) == pytest.approx(-math.pi / 2)  # west
    assert angle_diff(math.radians(350), math.radians(10)) == pytest.approx(math.radians(20))
    assert angle_diff(math.pi, -math.pi) == pytest.approx(0.0)


def test_ridge_rise_15_rejected_25_accepted(site):
    east = ((150.0, Y_MID), (550.0, Y_MID))
    c15 = Constraints(site, vehicle(max_rise_pct=15.0))
    assert not c15.motion_valid(*east)
    assert c15.rejections == Counter({"rise_too_steep": 1})
    c25 = Constraints(site, vehicle(max_rise_pct=25.0))
    assert c25.motion_valid(*east)
    assert not c25.rejections
    # an oblique leg across the ridge sees the slope foreshortened by cos(angle): 20 % * 0.45 < 15 %
    diag = ((200.0, 50.0), (300.0, 250.0))
    assert Constraints(site, vehicle(max_rise_pct=15.0)).motion_valid(*diag)


def test_ridge_descent(site):
    west = ((550.0, Y_MID), (150.0, Y_MID))  # rises 10 %, then descends 20 %
    c = Constraints(site, vehicle(max_rise_pct=15.0, max_descent_pct=15.0))
    assert not c.motion_valid(*west)
    assert c.rejections == Counter({"descent_too_steep": 1})
    assert Constraints(site, vehicle(max_rise_pct=15.0, max_descent_pct=25.0)).motion_valid(*west)


def test_leg_shorter_than_a_cell_uses_its_own_slope(site):
    c = Constraints(site, vehicle(max_rise_pct=15.0))
    assert not c.motion_valid((240.0, Y_MID), (246.0, Y_MID))
    assert c.motion_valid((246.0, Y_MID), (240.0, Y_MID))


def test_state_reasons(site):
    c = Constraints(site, vehicle())
    pts = np.array([
        [100.0, Y_MID],  # 50 m: fine
        [100.0, 360.0],  # land
        [100.0, 280.0],  # 5 m shelf: too shallow for 5 m altitude + 2 m
        [600.0, 280.0],  # 150 m: vehicle at 145 m > 100 m
        [-50.0, Y_MID],  # off the raster
        [2.0, Y_MID],  # on the raster but outside the grid of centres: no bilinear depth
    ])
    # off the raster the seafloor is unknown (the validator's rule and words: "outside the
    # raster or nodata"); outside_operating_area is for an area mask or the operating area
    assert c.state_reasons(pts) == [None, "seafloor_unknown", "shallower_than_operating",
                                    "depth_beyond_rating", "seafloor_unknown", "seafloor_unknown"]
    assert c.state_valid(pts).tolist() == [True, False, False, False, False, False]
    assert not c.rejections  # states are not counted, legs are


def test_leg_into_land_and_nodata(site):
    depth = site.depth.copy()
    depth[20:23, 30:33] = np.nan  # a nodata hole in the middle
    b = grid(depth)
    c = Constraints(b, vehicle(max_rise_pct=50.0, max_descent_pct=50.0))
    assert not c.motion_valid((100.0, Y_MID), (100.0, 370.0))  # ends on land
    assert not c.motion_valid((50.0, 175.0), (600.0, 175.0))  # crosses the hole
    assert c.motion_valid((50.0, 120.0), (600.0, 120.0))  # passes south of it
    assert c.rejections == Counter({"seafloor_unknown": 2})
    ok, reasons = c.motion_valid_many((100.0, Y_MID), [(100.0, 370.0), (100.0, 280.0), (100.0, 150.0)],
                                      return_reasons=True)
    assert ok.tolist() == [False, False, True]
    assert reasons == ["seafloor_unknown", "shallower_than_operating", None]


def test_too_shallow_and_too_deep(site):
    steep = dict(max_rise_pct=2000.0, max_descent_pct=2000.0)  # the hole's wall is a cliff
    c = Constraints(site, vehicle(**steep))
    assert not c.motion_valid((100.0, Y_MID), (100.0, 285.0))  # ends on the shelf
    assert not c.motion_valid((650.0, Y_MID), (650.0, 285.0))  # ends over the deep hole
    assert c.rejections == Counter({"shallower_than_operating": 1, "depth_beyond_rating": 1})
    deeper = Constraints(site, vehicle(max_depth_m=200.0, **steep))
    assert deeper.motion_valid((650.0, Y_MID), (650.0, 285.0))


def test_shallow_in_the_middle_of_a_leg():
    depth = np.full((ROWS, COLS), 40.0)
    depth[18:22, 30] = 4.0  # a narrow shoal, one cell wide, across the leg
    c = Constraints(grid(depth), vehicle(max_rise_pct=1000.0, max_descent_pct=1000.0))
    assert c.state_valid([(100.0, 200.0), (600.0, 200.0)]).all()
    assert not c.motion_valid((100.0, 200.0), (600.0, 200.0))
    assert c.rejections == Counter({"shallower_than_operating": 1})


def test_area_mask(site):
    mask = np.zeros(site.shape, dtype=bool)
    mask[15:, :35] = True
    c = Constraints(site, vehicle(max_rise_pct=50.0), area_mask=mask)
    assert c.motion_valid((100.0, 150.0), (300.0, 150.0))
    assert not c.motion_valid((100.0, 150.0), (400.0, 150.0))
    assert c.rejections == Counter({"outside_operating_area": 1})
    with pytest.raises(InputError, match="shape"):
        Constraints(site, vehicle(), area_mask=np.ones((3, 3), bool))


def test_turn_short_leg_rejected_long_leg_accepted():
    b = grid(np.full((ROWS, COLS), 40.0))
    # r = 1 / radians(2) = 28.6 m; with a 15 m tolerance corners up to 98 deg pass within it, and
    # a 90 deg arc starts r tan(45) = 28.6 m before the waypoint: it needs a 57 m leg
    tight = vehicle(max_turn_rate_deg_s=2.0, waypoint_tolerance_m=15.0)
    c = Constraints(b, tight)
    north = 0.0
    p0 = (200.0, 200.0)
    assert not c.motion_valid(p0, (220.0, 200.0), heading_in=north)  # 20 m east: too sharp
    assert c.motion_valid(p0, (300.0, 200.0), heading_in=north)  # 100 m east: fine
    assert c.motion_valid(p0, (220.0, 200.0), heading_in=None)  # no heading: no turn check
    assert c.motion_valid(p0, (200.0, 220.0), heading_in=north)  # straight on
    assert c.rejections == Counter({"turn": 1})
    # a nimble vehicle turns on the short leg
    assert Constraints(b, vehicle(max_turn_rate_deg_s=90.0)).motion_valid(p0, (220.0, 200.0), heading_in=north)
    # the rule: allowed = 2 min(atan(L / 2r), acos(r / (r + tolerance)))
    r = tight.min_turn_radius_m
    assert c.max_turn_rad(10.0) == pytest.approx(2 * math.atan(10.0 / (2 * r)))
    assert c.max_turn_rad(1e4) == pytest.approx(2 * math.acos(r / (r + 15.0)))
    # the same corner is too sharp for a vehicle that must pass within 3 m of its waypoints
    strict = Constraints(b, vehicle(max_turn_rate_deg_s=2.0, waypoint_tolerance_m=3.0))
    assert not strict.motion_valid(p0, (300.0, 200.0), heading_in=north)


def test_leg_too_long():
    b = grid(np.full((ROWS, COLS), 40.0))
    c = Constraints(b, vehicle(max_leg_length_m=300.0))
    assert c.motion_valid((50.0, 200.0), (340.0, 200.0))
    assert not c.motion_valid((50.0, 200.0), (360.0, 200.0))
    assert c.rejections == Counter({"leg_too_long": 1})


def test_end_checked_first(site):
    # the leg is too long AND ends on land: the end is what is reported
    c = Constraints(site, vehicle(max_leg_length_m=50.0))
    assert not c.motion_valid((100.0, Y_MID), (100.0, 370.0))
    assert c.rejections == Counter({"seafloor_unknown": 1})


def test_path_valid_carries_heading():
    b = grid(np.full((ROWS, COLS), 40.0))
    c = Constraints(b, vehicle(max_turn_rate_deg_s=2.0, waypoint_tolerance_m=15.0))
    square = [(100.0, 100.0), (100.0, 300.0), (300.0, 300.0), (300.0, 100.0)]
    assert c.path_valid(square) == (True, [])
    zigzag = [(100.0, 100.0), (100.0, 300.0), (120.0, 300.0), (120.0, 290.0), (120.0, 100.0)]
    ok, failures = c.path_valid(zigzag)
    assert not ok
    assert failures == [(1, "turn"), (2, "turn")]
    # a zero-length leg keeps the heading of the leg before it
    ok, failures = c.path_valid([(100.0, 100.0), (100.0, 300.0), (100.0, 300.0), (120.0, 300.0)])
    assert failures == [(2, "turn")]
    assert c.path_valid([(100.0, 100.0)]) == (True, [])
    assert c.path_valid([(-100.0, 100.0)]) == (False, [(0, "seafloor_unknown")])
    assert not c.rejections  # path checks are reports, not counted


def test_sample_spacing_limits(site):
    assert Constraints(site, vehicle()).sample_spacing_m == pytest.approx(CELL / 2)
    assert Constraints(site, vehicle(), sample_spacing_m=1.0).sample_spacing_m == 1.0
    with pytest.raises(InputError, match="half a cell"):
        Constraints(site, vehicle(), sample_spacing_m=CELL)
    with pytest.raises(InputError):
        Constraints(site, vehicle(), sample_spacing_m=-1)


def test_constraints_accept_a_vehicle_name(site):
    assert Constraints(site, "sparus2").vehicle.name == "sparus2"


# ---------------------------------------------------------------------- vectorised == loop
def random_site(seed):
    """Smooth random terrain (slopes mostly 5-25 %), nodata holes, shallow and deep patches."""
    rng = np.random.default_rng(seed)
    rows, cols, cell = 50, 60, 8.0
    yy, xx = np.mgrid[0:rows, 0:cols] * cell
    depth = np.full((rows, cols), 60.0)
    for _ in range(6):
        kx, ky = rng.uniform(-0.04, 0.04, 2)
        amp = rng.uniform(2.0, 5.0)
        depth += amp * np.sin(kx * xx + ky * yy + rng.uniform(0, 2 * np.pi))
    holes = rng.random((rows, cols)) < 0.002
    depth[holes] = np.nan
    r, c = rng.integers(5, rows - 10), rng.integers(5, cols - 10)
    depth[r:r + 5, c:c + 5] = 4.0  # shallow patch
    r, c = rng.integers(5, rows - 10), rng.integers(5, cols - 10)
    depth[r:r + 4, c:c + 4] = 130.0  # deep patch
    return Bathymetry.from_array(depth, affine.Affine(cell, 0, 1000.0, 0, -cell, 5000.0), CRS), rng


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_many_equals_loop(seed):
    b, rng = random_site(seed)
    v = vehicle(max_rise_pct=rng.uniform(15, 35), max_descent_pct=rng.uniform(20, 45),
                max_turn_rate_deg_s=rng.uniform(1, 10), max_leg_length_m=150.0)
    mask = np.ones(b.shape, dtype=bool)
    mask[:, :5] = False
    xmin, ymin, xmax, ymax = b.bounds
    n = 200
    cands = b.random_valid_xy(50, rng)
    centre = np.array([(xmin + xmax) / 2, (ymin + ymax) / 2])
    p0 = cands[np.argmin(np.hypot(*(cands - centre).T))]  # a valid start near the middle
    heading = rng.uniform(-np.pi, np.pi)
    ang = rng.uniform(-np.pi, np.pi, n)
    dist = rng.uniform(0.0, 170.0, n)
    p1s = p0 + np.c_[dist * np.sin(ang), dist * np.cos(ang)]
    p1s[:10] = rng.uniform((xmin - 20, ymin - 20), (xmax + 20, ymax + 20), (10, 2))  # some far off
    p1s[10] = p0  # a zero-length leg
    for h in (heading, None):
        loop = Constraints(b, v, area_mask=mask)
        expected = [loop.motion_valid(p0, p1, heading_in=h) for p1 in p1s]
        many = Constraints(b, v, area_mask=mask)
        got, reasons = many.motion_valid_many(p0, p1s, heading_in=h, return_reasons=True)
        assert got.dtype == bool and got.shape == (n,)
        assert got.tolist() == expected
        assert many.rejections == loop.rejections
        assert reasons == [loop.leg_reason(p0, p1, h, count=False) for p1 in p1s]
        assert sum(many.rejections.values()) == n - got.sum()
        assert set(many.rejections) <= set(REASONS)
    # the random legs exercise many reasons, valid legs included
    assert got.any() and (~got).any() and len(many.rejections) >= 3


def test_many_with_per_candidate_headings_and_path_agree():
    b, rng = random_site(7)
    c = Constraints(b, vehicle(max_rise_pct=40.0, max_descent_pct=40.0, max_turn_rate_deg_s=3.0))
    p0 = b.random_valid_xy(1, rng)[0]
    p1s = p0 + rng.uniform(-60, 60, (50, 2))
    hs = rng.uniform(-np.pi, np.pi, 50)
    got = c.motion_valid_many(p0, p1s, heading_in=hs)
    assert got.tolist() == [c.motion_valid(p0, p1, h) for p1, h in zip(p1s, hs)]


def test_rejections_counted_by_reason(site):
    c = Constraints(site, vehicle(max_rise_pct=15.0, max_turn_rate_deg_s=2.0, max_leg_length_m=500.0))
    p0 = (150.0, Y_MID)
    ends = [
        (550.0, Y_MID),  # rise
        (100.0, 370.0),  # land
        (100.0, 280.0),  # shelf: too shallow
        (150.0, Y_MID - 5),  # turn (heading north, 5 m leg south)
        (750.0, Y_MID),  # off the raster (700 m wide)
        (690.0, 60.0),  # 558 m > 500 m: too long
        (160.0, Y_MID + 30),  # fine
    ]
    # arriving heading north, except for the eastward rise leg (so its turn is no reason)
    heading = np.array([np.pi / 2, 0, 0, 0, 0, 0, 0])
    ok = c.motion_valid_many(p0, ends, heading_in=heading)
    assert ok.tolist() == [False, False, False, False, False, False, True]
    assert c.rejections == Counter(
        {"rise_too_steep": 1, "seafloor_unknown": 2, "shallower_than_operating": 1, "turn": 1,
         "leg_too_long": 1}
    )
    assert c.rejection_summary().startswith("seafloor_unknown 2")
    c.reset_rejections()
    assert c.rejection_summary() == "none"


def test_legs_valid_equals_one_leg_checks():
    rng = np.random.default_rng(7)
    b = grid(40.0 - 0.1 * np.add.outer(np.arange(ROWS), np.arange(COLS)) % 7)
    c = Constraints(b, vehicle(max_rise_pct=15.0, max_turn_rate_deg_s=5.0))
    p0s = rng.uniform(20, 300, (120, 2))
    p1s = p0s + rng.uniform(-80, 80, (120, 2))
    hs = rng.uniform(-np.pi, np.pi, 120)
    hs[::7] = np.nan
    got, why = c.legs_valid(p0s, p1s, heading_in=hs, return_reasons=True)
    want = [c.leg_reason(a, e, None if np.isnan(h) else h, count=False) for a, e, h in zip(p0s, p1s, hs)]
    assert why == want and got.tolist() == [w is None for w in want]


@pytest.mark.parametrize("turn_deg", [-120.0, -35.0, 20.0, 90.0])
def test_the_planners_turn_arc_is_the_one_the_validator_flies(turn_deg):
    """The arc the planners check at the start of a leg is the replay's arc, point for point."""
    import math

    from auvmission.motion.constraints import turn_arc_samples
    from auvmission.predive import validate as V

    r, tol = 6.0, 50.0
    corner = np.array([100.0, 200.0])
    h_in = math.radians(30.0)
    h_out = h_in + math.radians(turn_deg)
    a = corner - 60.0 * np.array([math.sin(h_in), math.cos(h_in)])
    b = corner + 60.0 * np.array([math.sin(h_out), math.cos(h_out)])
    x, y, total, n, _ = turn_arc_samples(corner[None, :], b[None, :], np.array([h_in]), r, 0.0,
                                         0.01)
    xy = np.array([a, corner, b])
    pieces, _, findings = V._track(xy, r, [tol] * 3, ["survey"] * 3, None, None)
    assert not findings
    arc = [p for p in pieces if p[0] == "arc"][0]
    _, centre, radius, a0, da, _ = arc
    assert total[0] == pytest.approx(radius * abs(da), rel=1e-9)
    ang = a0 + np.linspace(0.0, 1.0, int(n[0])) * da
    ref = np.column_stack([centre[0] + radius * np.cos(ang), centre[1] + radius * np.sin(ang)])
    got = np.column_stack([x[0, :int(n[0])], y[0, :int(n[0])]])
    assert np.abs(got - ref).max() < 1e-6
