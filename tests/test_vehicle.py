"""Vehicle profiles: the shipped ones load, and every kind of bad profile is a clear VehicleError."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from auvmission.core.errors import AuvMissionError, VehicleError
from auvmission.vehicle.payload import trigger_spacing_m
from auvmission.vehicle.profile import (
    KNOWN_FORMATS,
    VEHICLE_DIRS,
    ActionSpec,
    VehicleProfile,
    list_vehicles,
    load_vehicle,
)

GOOD = """\
name = "testauv"
description = "a test vehicle"
cruise_speed_m_s = 1.5
max_turn_rate_deg_s = 9.0
survey_altitude_m = 3.0
min_safe_altitude_m = 1.0
min_operating_depth_m = 2.0
max_depth_m = 150.0
max_rise_pct = 15.0
max_descent_pct = 25.0
endurance_h = 2.0
reserve_pct = 10.0
waypoint_tolerance_m = 2.0
max_leg_length_m = 500.0
nav_drift_pct = 1.0
initial_position_error_m = 5.0
zone_buffer_m = 10.0
descent_speed_m_s = 0.4
ascent_speed_m_s = 0.5
acceleration_m_s2 = 0.3
default_format = "cola2"

[software]
altitude_mode = true
terrain_frame = false

[[actions]]
id = "/testauv/camera/start"
params = ["1", 2]
"""


def write(tmp_path, text, name="bad.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def replace_line(text, key, new_line):
    lines = text.splitlines()
    out = [new_line if re.match(rf"^{re.escape(key)}\s*=", ln) else ln for ln in lines]
    assert out != lines, key
    return "\n".join(out) + "\n"


def drop_line(text, key):
    return "\n".join(ln for ln in text.splitlines() if not re.match(rf"^{re.escape(key)}\s*=", ln)) + "\n"


# ---------------------------------------------------------------------- shipped profiles
def test_shipped_profiles_listed():
    names = list_vehicles()
    assert {"sparus2", "bluerov2", "generic"} <= set(names)


@pytest.mark.parametrize("name", ["sparus2", "bluerov2", "generic"])
def test_shipped_profile_loads(name):
    v = load_vehicle(name)
    assert isinstance(v, VehicleProfile)
    assert v.name == name
    assert Path(v.source).parent == VEHICLE_DIRS[0]
    assert v.default_format in KNOWN_FORMATS
    assert 0 < v.usable_endurance_m < v.endurance_m
    assert v.min_safe_altitude_m <= v.survey_altitude_m
    assert v.max_depth_m > v.min_operating_depth_m
    assert v.min_turn_radius_m == pytest.approx(v.cruise_speed_m_s / math.radians(v.max_turn_rate_deg_s))
    assert v.summary_line().startswith(name)
    keys = [r[0] for r in v.describe()]
    assert "cruise_speed_m_s" in keys and "min_turn_radius_m" in keys


def test_shipped_profile_facts():
    s = load_vehicle("sparus2")
    assert (s.default_format, s.altitude_mode, s.terrain_frame) == ("cola2", True, False)
    assert s.max_leg_length_m == 750 and s.max_rise_pct == 15 and s.max_depth_m == 200
    assert s.actions == ()
    b = load_vehicle("bluerov2")
    assert (b.default_format, b.altitude_mode, b.terrain_frame) == ("mavlink", False, False)
    assert b.max_depth_m == 100
    assert load_vehicle("generic").default_format == "csv"


def test_every_shipped_number_has_a_comment():
    for name in list_vehicles():
        text = (VEHICLE_DIRS[0] / f"{name}.toml").read_text()
        for ln in text.splitlines():
            if re.match(r"^\w+\s*=\s*[-\d.]+\s*(#|$)", ln):
                assert "#" in ln, f"{name}: {ln}"


def test_load_by_path_and_endurance_from_time(tmp_path):
    v = load_vehicle(write(tmp_path, GOOD, "mine.toml"))
    assert v.name == "testauv"
    assert v.endurance_m == pytest.approx(2.0 * 3600 * 1.5)
    assert v.endurance_h == 2.0
    assert v.usable_endurance_m == pytest.approx(0.9 * v.endurance_m)
    assert v.actions == (ActionSpec("/testauv/camera/start", ("1", "2")),)
    assert load_vehicle(str(tmp_path / "mine.toml")) == v
    assert load_vehicle(v) is v


def test_name_defaults_to_file_stem_and_endurance_m(tmp_path):
    text = drop_line(replace_line(GOOD, "endurance_h", "endurance_m = 12000.0"), "name")
    v = load_vehicle(write(tmp_path, text, "other.toml"))
    assert v.name == "other" and v.endurance_m == 12000.0 and v.endurance_h is None


def test_profile_is_frozen():
    v = load_vehicle("generic")
    with pytest.raises(Exception):
        v.cruise_speed_m_s = 3.0  # type: ignore[misc]


def test_unknown_vehicle_lists_available():
    with pytest.raises(VehicleError) as exc:
        load_vehicle("nautilus")
    msg = str(exc.value)
    assert "nautilus" in msg and "sparus2" in msg and "bluerov2" in msg and "generic" in msg


def test_missing_path(tmp_path):
    with pytest.raises(VehicleError, match="not found"):
        load_vehicle(tmp_path / "none.toml")


# ---------------------------------------------------------------------- bad profiles
BAD_CASES = {
    "unknown_key": ("colour", lambda t: t.replace("[software]", 'colour = "yellow"\n\n[software]')),
    "missing_key": ("max_rise_pct", lambda t: drop_line(t, "max_rise_pct")),
    "missing_software": ("software", lambda t: t.split("[software]")[0]),
    "missing_software_key": ("software.terrain_frame", lambda t: drop_line(t, "terrain_frame")),
    "wrong_type": ("cruise_speed_m_s", lambda t: replace_line(t, "cruise_speed_m_s", 'cruise_speed_m_s = "fast"')),
    "bool_as_number": ("max_depth_m", lambda t: replace_line(t, "max_depth_m", "max_depth_m = true")),
    "no_unit": ("cruise_speed", lambda t: replace_line(t, "cruise_speed_m_s", "cruise_speed = 1.0")),
    "wrong_unit": ("cruise_speed_kn", lambda t: replace_line(t, "cruise_speed_m_s", "cruise_speed_kn = 2.0")),
    "endurance_no_unit": ("endurance", lambda t: replace_line(t, "endurance_h", "endurance = 2.0")),
    "negative_speed": ("cruise_speed_m_s", lambda t: replace_line(t, "cruise_speed_m_s", "cruise_speed_m_s = -1.0")),
    "zero_turn_rate": ("max_turn_rate_deg_s", lambda t: replace_line(t, "max_turn_rate_deg_s", "max_turn_rate_deg_s = 0")),
    "safe_above_survey": ("min_safe_altitude_m", lambda t: replace_line(t, "min_safe_altitude_m", "min_safe_altitude_m = 4.0")),
    "depth_below_min": ("max_depth_m", lambda t: replace_line(t, "max_depth_m", "max_depth_m = 1.0")),
    "rise_zero": ("max_rise_pct", lambda t: replace_line(t, "max_rise_pct", "max_rise_pct = 0")),
    "descent_negative": ("max_descent_pct", lambda t: replace_line(t, "max_descent_pct", "max_descent_pct = -5")),
    "reserve_100": ("reserve_pct", lambda t: replace_line(t, "reserve_pct", "reserve_pct = 100")),
    "unknown_format": ("default_format", lambda t: replace_line(t, "default_format", 'default_format = "kml"')),
    "no_endurance": ("endurance_m", lambda t: drop_line(t, "endurance_h")),
    "two_endurances": ("endurance_h", lambda t: t.replace("endurance_h = 2.0", "endurance_h = 2.0\nendurance_m = 9000.0")),
    "software_not_bool": ("software.altitude_mode", lambda t: replace_line(t, "altitude_mode", 'altitude_mode = "yes"')),
    "software_unknown": ("software.rangefinder", lambda t: t.replace("terrain_frame = false", "terrain_frame = false\nrangefinder = true")),
    "action_empty_id": ("actions[0].id", lambda t: replace_line(t, "id", 'id = ""')),
    "action_unknown_key": ("actions[0].when", lambda t: t + 'when = "after"\n'),
    "infinite": ("max_leg_length_m", lambda t: replace_line(t, "max_leg_length_m", "max_leg_length_m = inf")),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_profile_names_file_and_key(tmp_path, case):
    key, edit = BAD_CASES[case]
    path = write(tmp_path, edit(GOOD))
    with pytest.raises(VehicleError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert isinstance(exc.value, AuvMissionError) and isinstance(exc.value, ValueError)
    assert str(path) in msg
    assert f"'{key}'" in msg
    assert "\n" not in msg
    assert ";" in msg  # what is wrong; what to do


def test_unit_hints(tmp_path):
    p = write(tmp_path, replace_line(GOOD, "cruise_speed_m_s", "cruise_speed = 1.0"))
    with pytest.raises(VehicleError, match="no unit.*cruise_speed_m_s"):
        load_vehicle(p)
    p = write(tmp_path, replace_line(GOOD, "max_depth_m", "max_depth_ft = 300"))
    with pytest.raises(VehicleError, match="unit.*max_depth_m"):
        load_vehicle(p)
    p = write(tmp_path, replace_line(GOOD, "max_rise_pct", "max_rise_pcnt = 15"))
    with pytest.raises(VehicleError, match="max_rise_pct"):
        load_vehicle(p)


def test_bad_toml_syntax(tmp_path):
    p = write(tmp_path, GOOD.replace("max_depth_m = 150.0", "max_depth_m = = 150"))
    with pytest.raises(VehicleError) as exc:
        load_vehicle(p)
    assert str(p) in str(exc.value) and "line" in str(exc.value)


# ---------------------------------------------------------------------- payload, battery, timing
PAYLOAD = """
[payload]
fov_along_deg = 45.0
fov_across_deg = 60.0
overlap_pct = 60.0
image_rate_hz = 2.0
max_altitude_m = 6.0
power_w = 20.0
start_actions = [{ id = "/testauv/camera/enable", params = ["10"] }]
stop_actions = [{ id = "/testauv/camera/disable" }]
"""
BATTERY = "battery_capacity_wh = 600.0\ncruise_power_w = 120.0\nhotel_power_w = 30.0"


def with_battery(text):
    return replace_line(text, "endurance_h", BATTERY)


def as_mavlink(text):
    """The test profile as an ArduSub vehicle whose autopilot's camera library triggers the
    camera (at 55 % overlap: images 1.12 m apart at 3 m, commanded as 1 m)."""
    t = replace_line(text, "default_format", 'default_format = "mavlink"')
    t = t.replace("overlap_pct = 60.0", "overlap_pct = 55.0")
    t = t.replace('start_actions = [{ id = "/testauv/camera/enable", params = ["10"] }]\n', "")
    return t.replace('stop_actions = [{ id = "/testauv/camera/disable" }]\n',
                     'camera_control = "autopilot"\nmavlink_command = "DO_SET_CAM_TRIGG_DIST"\n')


def test_timing_keys_battery_and_payload(tmp_path):
    v = load_vehicle(write(tmp_path, with_battery(GOOD) + PAYLOAD))
    assert (v.descent_speed_m_s, v.ascent_speed_m_s, v.acceleration_m_s2) == (0.4, 0.5, 0.3)
    assert v.stops_at_waypoints is True  # the default when [software] does not say
    assert v.battery_capacity_wh == 600.0 and v.endurance_h is None
    assert v.endurance_s == pytest.approx(600.0 / 150.0 * 3600.0)
    assert v.endurance_m == pytest.approx(4.0 * 3600.0 * 1.5)
    p = v.payload
    assert (p.fov_along_deg, p.fov_across_deg, p.overlap_pct, p.image_rate_hz) == (45, 60, 60, 2)
    assert p.start_actions == (ActionSpec("/testauv/camera/enable", ("10",)),)
    assert p.stop_actions == (ActionSpec("/testauv/camera/disable", ()),)
    keys = [r[0] for r in v.describe()]
    assert {"battery_capacity_wh", "payload.fov_along_deg", "payload.start_actions[0]"} <= set(keys)
    assert v.to_dict()["payload"]["stop_actions"] == [{"id": "/testauv/camera/disable", "params": []}]
    m = load_vehicle(write(tmp_path, as_mavlink(GOOD + PAYLOAD), "mav.toml"))
    assert m.payload.mavlink_command == "DO_SET_CAM_TRIGG_DIST" and m.payload.start_actions == ()
    assert m.payload.camera_control == "autopilot" and v.payload.camera_control == "actions"
    assert ("payload.camera_control", "autopilot") in [r[:2] for r in m.describe()]
    s = load_vehicle(write(tmp_path, GOOD.replace("terrain_frame = false",
                                                  "terrain_frame = false\nstops_at_waypoints = false"),
                           "s.toml"))
    assert s.stops_at_waypoints is False and s.payload is None


@pytest.mark.parametrize("name", ["sparus2", "bluerov2", "bluerov2-camera", "generic"])
def test_shipped_profiles_have_battery_timing_and_payload(name):
    v = load_vehicle(name)
    assert v.battery_capacity_wh > 0 and v.cruise_power_w > 0 and v.hotel_power_w >= 0
    assert v.descent_speed_m_s > 0 and v.ascent_speed_m_s > 0 and v.acceleration_m_s2 > 0
    assert v.payload is not None and v.payload.max_altitude_m >= v.survey_altitude_m
    if v.default_format == "cola2":
        assert v.payload.start_actions and v.payload.stop_actions
    # how each camera is really triggered: the official ArduSub 4.1 build has no camera
    # library, so the stock BlueROV2's camera runs on its own timer
    assert v.payload.camera_control == {"sparus2": "actions", "bluerov2": "interval",
                                        "bluerov2-camera": "autopilot", "generic": "mission"}[name]
    if v.payload.camera_control == "autopilot":
        assert v.payload.mavlink_command == "DO_SET_CAM_TRIGG_DIST"
        assert trigger_spacing_m(v.payload, v) == 1.0
    else:
        assert v.payload.mavlink_command is None
    # the endurance the shipped profiles had before their battery was given
    assert v.endurance_s / 3600 == pytest.approx({"sparus2": 8.0, "bluerov2": 2.0,
                                                  "bluerov2-camera": 2.0,
                                                  "generic": 10000 / 3600}[name], rel=0.01)


PAYLOAD_CASES = {
    "fov_180": ("payload.fov_along_deg", lambda t: t.replace("fov_along_deg = 45.0", "fov_along_deg = 180")),
    "overlap_100": ("payload.overlap_pct", lambda t: t.replace("overlap_pct = 60.0", "overlap_pct = 100")),
    "no_rate": ("payload.image_rate_hz", lambda t: t.replace("image_rate_hz = 2.0\n", "")),
    "rate_and_distance": ("payload.image_rate_hz", lambda t: t.replace("image_rate_hz = 2.0", "image_rate_hz = 2.0\ntrigger_distance_m = 0.5")),
    "rate_too_slow": ("payload.image_rate_hz", lambda t: t.replace("image_rate_hz = 2.0", "image_rate_hz = 0.5")),
    "distance_too_far": ("payload.trigger_distance_m", lambda t: t.replace("image_rate_hz = 2.0", "trigger_distance_m = 2.0")),
    "max_below_survey": ("payload.max_altitude_m", lambda t: t.replace("max_altitude_m = 6.0", "max_altitude_m = 2.0")),
    "missing_fov": ("payload.fov_across_deg", lambda t: t.replace("fov_across_deg = 60.0\n", "")),
    "unknown_payload_key": ("payload.zoom", lambda t: t + "zoom = 2\n"),
    "no_start_actions": ("payload.start_actions", lambda t: t.replace('start_actions = [{ id = "/testauv/camera/enable", params = ["10"] }]\n', "")),
    "empty_action_id": ("payload.stop_actions[0].id", lambda t: t.replace('"/testauv/camera/disable"', '""')),
    "mavlink_on_cola2": ("payload.mavlink_command", lambda t: t + 'mavlink_command = "DO_SET_CAM_TRIGG_DIST"\n'),
    "actions_on_mavlink": ("payload.start_actions", lambda t: as_mavlink(t) + 'start_actions = [{ id = "/x" }]\n'),
    "unknown_command": ("payload.mavlink_command", lambda t: as_mavlink(t).replace("DO_SET_CAM_TRIGG_DIST", "DO_SET_CAM_TRIGG_INTERVAL")),
    "no_command": ("payload.mavlink_command", lambda t: as_mavlink(t).replace('mavlink_command = "DO_SET_CAM_TRIGG_DIST"\n', "")),
    "no_camera_control_on_mavlink": ("payload.camera_control", lambda t: as_mavlink(t).replace('camera_control = "autopilot"\n', "")),
    "unknown_camera_control": ("payload.camera_control", lambda t: as_mavlink(t).replace('camera_control = "autopilot"', 'camera_control = "sometimes"')),
    "autopilot_on_cola2": ("payload.camera_control", lambda t: t + 'camera_control = "autopilot"\n'),
    "actions_with_interval_on_cola2": ("payload.start_actions", lambda t: t + 'camera_control = "interval"\n'),
    "command_with_interval": ("payload.mavlink_command", lambda t: as_mavlink(t).replace('camera_control = "autopilot"', 'camera_control = "interval"')),
    "interval_without_rate": ("payload.camera_control", lambda t: as_mavlink(t).replace('camera_control = "autopilot"\nmavlink_command = "DO_SET_CAM_TRIGG_DIST"', 'camera_control = "interval"').replace("image_rate_hz = 2.0", "trigger_distance_m = 1.0")),
    "autopilot_spacing_under_a_metre": ("payload.overlap_pct", lambda t: as_mavlink(t).replace("overlap_pct = 55.0", "overlap_pct = 60.0")),
    "autopilot_fractional_distance": ("payload.trigger_distance_m", lambda t: as_mavlink(t).replace("image_rate_hz = 2.0", "trigger_distance_m = 0.5")),
    "battery_partial": ("hotel_power_w", lambda t: replace_line(t, "endurance_h", "battery_capacity_wh = 600.0\ncruise_power_w = 100.0")),
    "battery_and_endurance": ("endurance_h", lambda t: t.replace("endurance_h = 2.0", "endurance_h = 2.0\n" + BATTERY)),
    "no_descent_speed": ("descent_speed_m_s", lambda t: drop_line(t, "descent_speed_m_s")),
    "zero_acceleration": ("acceleration_m_s2", lambda t: replace_line(t, "acceleration_m_s2", "acceleration_m_s2 = 0")),
    "stops_not_bool": ("software.stops_at_waypoints", lambda t: t.replace("terrain_frame = false", 'terrain_frame = false\nstops_at_waypoints = "yes"')),
}


@pytest.mark.parametrize("case", sorted(PAYLOAD_CASES))
def test_bad_payload_or_battery_names_file_and_key(tmp_path, case):
    key, edit = PAYLOAD_CASES[case]
    path = write(tmp_path, edit(GOOD + PAYLOAD))
    with pytest.raises(VehicleError) as exc:
        load_vehicle(path)
    msg = str(exc.value)
    assert str(path) in msg and f"'{key}'" in msg and "\n" not in msg and ";" in msg
