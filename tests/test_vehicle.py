"""Vehicle profiles: the shipped ones load, and every kind of bad profile is a clear VehicleError."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from auvmission.errors import AuvMissionError, VehicleError
from auvmission.vehicle import (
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
