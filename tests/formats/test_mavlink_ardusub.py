"""What ArduSub 4.1.2 does with our files (software-in-the-loop), as the writer, the format lint
and the validator account for it."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.formats import lint, mavlink
from auvmission.predive.validate import validate
from auvmission.vehicle.profile import load_vehicle

from mission_samples import random_mission

ML = mavutil.mavlink


@pytest.mark.parametrize("seed", range(20))
def test_speed_change_follows_the_first_waypoint(seed):
    """DO_CHANGE_SPEED before the first NAV_WAYPOINT is ignored by ArduSub: it comes after it,
    and the first leg still reads back at the commanded speed."""
    m = random_mission(seed, modes=("depth",))
    rov = load_vehicle("bluerov2")
    _, items = mavlink.mission_items(m, rov)
    cmds = [c for _, c, _ in items]
    first = cmds.index(ML.MAV_CMD_NAV_WAYPOINT)
    assert first == 0 and cmds[1] == ML.MAV_CMD_DO_CHANGE_SPEED
    assert items[1][2][1] == pytest.approx(m.waypoints[1].speed_m_s)
    text = mavlink.write_waypoints(m, rov)
    assert not [f for f in lint.lint_waypoints(text, rov, "ours") if f.rule == "ignored_item"]
    back = mavlink.read_waypoints(text, "ours.waypoints")
    assert [w.speed_m_s for w in back.waypoints] == pytest.approx([w.speed_m_s for w in m.waypoints])


HOME = "0\t1\t0\t16\t0\t0\t0\t0\t42.2400000\t-70.7000000\t0\t1"
SPEED = "{n}\t0\t3\t178\t1\t0.5\t-1\t0\t0\t0\t0\t1"
WP = "{n}\t0\t3\t16\t0\t{r}\t0\t0\t{lat}\t{lon}\t-8\t1"


def test_lint_warns_of_a_speed_change_before_the_first_waypoint():
    text = "\n".join(["QGC WPL 110", HOME, SPEED.format(n=1),
                      WP.format(n=2, r=2, lat=42.2401, lon=-70.7)]) + "\n"
    found = lint.lint_waypoints(text, load_vehicle("bluerov2"), "foreign.waypoints")
    assert [(f.rule, f.severity, f.item) for f in found] == [("ignored_item", "warning", 1)]
    assert "line 3" in found[0].message and "after the first waypoint" in found[0].message
    after = "\n".join(["QGC WPL 110", HOME, WP.format(n=1, r=2, lat=42.2401, lon=-70.7),
                       SPEED.format(n=2)]) + "\n"
    assert lint.lint_waypoints(after, load_vehicle("bluerov2"), "ok.waypoints") == []


def test_ardusub_missions_turn_at_the_profiles_radius_not_param2(crop_path, tmp_path):
    """A sharp corner: with param2 = 50 m the file claims a wide acceptance radius, but ArduSub
    does not store it and turns at WPNAV_RADIUS, the profile's waypoint_tolerance_m."""
    b = Bathymetry.open(crop_path)
    src = (Path(__file__).resolve().parents[2] / "vehicles" / "bluerov2.toml").read_text()
    slow = tmp_path / "slowturn.toml"
    slow.write_text(src.replace("max_turn_rate_deg_s = 45.0", "max_turn_rate_deg_s = 5.0")
                    .replace('name = "bluerov2"', 'name = "slowturn"'))
    veh = load_vehicle(str(slow))
    x0, y0, _, _ = b.bounds
    from auvmission.core.geo import to_lonlat

    pts = np.array([[x0 + 300, y0 + 300], [x0 + 400, y0 + 300], [x0 + 400, y0 + 400]])
    lon, lat = to_lonlat(b.crs, pts[:, 0], pts[:, 1])
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{lat[0]:.9f}\t{lon[0]:.9f}\t0\t1"]
    for n in range(3):
        lines.append(WP.format(n=n + 1, r=50, lat=f"{lat[n]:.9f}", lon=f"{lon[n]:.9f}"))
    text = "\n".join(lines) + "\n"
    m = mavlink.read_waypoints(text, "wide.waypoints")
    assert m.waypoints[2].tolerance_m == 50  # what the file says
    turns = [f for f in validate(m, b, veh).findings if f.rule == "turn"]
    assert turns and all(f.limit == veh.waypoint_tolerance_m for f in turns)
    # the same mission from a format whose vehicle keeps the tolerance: no turn finding
    other = dataclasses.replace(m, source_format="csv")
    assert not [f for f in validate(other, b, veh).findings if f.rule == "turn"]
