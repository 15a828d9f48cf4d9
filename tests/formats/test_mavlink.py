import dataclasses
import json
import re

import pytest
from pymavlink import mavutil, mavwp

from auvmission import formats
from auvmission.core.errors import MissionFormatError, VehicleError
from auvmission.formats import mavlink
from auvmission.vehicle.profile import load_vehicle

from mission_samples import DATA, assert_same_mission, random_mission

ML = mavutil.mavlink
ALLOWED = {ML.MAV_CMD_NAV_WAYPOINT, ML.MAV_CMD_NAV_LAND, ML.MAV_CMD_DO_CHANGE_SPEED}
REJECTED = {ML.MAV_CMD_NAV_RETURN_TO_LAUNCH, ML.MAV_CMD_CONDITION_YAW, ML.MAV_CMD_CONDITION_DELAY,
            ML.MAV_CMD_CONDITION_DISTANCE}


@pytest.fixture(scope="module")
def terrain_vehicle():
    return dataclasses.replace(load_vehicle("bluerov2"), altitude_mode=True, terrain_frame=True)


def _rows(text):
    lines = text.split("\n")
    assert lines[-1] == ""
    return lines[0], [ln.split("\t") for ln in lines[1:-1]]


def test_waypoints_file_layout():
    m = random_mission(0, modes=("depth",))
    text = mavlink.write_waypoints(m, load_vehicle("bluerov2"))
    head, rows = _rows(text)
    assert head == "QGC WPL 110"
    assert all(len(r) == 12 for r in rows)
    assert not any(ln.strip() == "" or ln.startswith("#") for ln in text.splitlines())
    assert [int(r[0]) for r in rows] == list(range(len(rows)))
    assert [int(r[1]) for r in rows] == [1] + [0] * (len(rows) - 1)
    assert all(r[11] == "1" for r in rows)
    home = rows[0]
    assert float(home[8]) == pytest.approx(m.waypoints[0].lat, abs=1e-9)
    for r in rows[1:]:
        frame, cmd, z = int(r[2]), int(r[3]), float(r[10])
        assert cmd in ALLOWED and cmd not in REJECTED
        assert frame in (ML.MAV_FRAME_GLOBAL_RELATIVE_ALT,)
        if cmd == ML.MAV_CMD_NAV_WAYPOINT:
            assert z < 0  # depth below the surface, never 0
            assert re.fullmatch(r"-?\d+\.\d{9}", r[8]) and re.fullmatch(r"-?\d+\.\d{9}", r[9])
        if cmd == ML.MAV_CMD_DO_CHANGE_SPEED:
            assert (float(r[4]), float(r[6])) == (1.0, -1.0) and float(r[5]) > 0
    assert int(rows[-1][3]) == ML.MAV_CMD_NAV_LAND
    n_wp = sum(int(r[3]) == ML.MAV_CMD_NAV_WAYPOINT for r in rows[1:])
    assert n_wp == len(m.waypoints) - 2


def test_pymavlink_reads_our_file_identically(tmp_path):
    m = random_mission(1, modes=("depth",))
    path = tmp_path / "dive.waypoints"
    formats.write(m, path, vehicle=load_vehicle("bluerov2"))
    _, rows = _rows(path.read_text())
    wl = mavwp.MAVWPLoader()
    assert wl.load(str(path)) == len(rows)
    for r, w in zip(rows, (wl.wp(i) for i in range(wl.count()))):
        assert (w.seq, w.current, w.frame, w.command, w.autocontinue) == tuple(
            int(v) for v in (r[0], r[1], r[2], r[3], r[11]))
        for got, want in zip((w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z), r[4:11]):
            assert got == pytest.approx(float(want), abs=1e-12)


def test_reads_file_saved_by_pymavlink(tmp_path):
    m = random_mission(2, modes=("depth",), mid_surface=True)
    ours = tmp_path / "ours.waypoints"
    ours.write_text(mavlink.write_waypoints(m))
    wl = mavwp.MAVWPLoader()
    wl.load(str(ours))
    saved = tmp_path / "saved.waypoints"
    wl.save(str(saved))  # pymavlink keeps 6 decimals
    assert re.search(r"\t\d+\.\d{6}\t", saved.read_text())
    back = formats.read(saved)
    assert len(back.waypoints) == len(m.waypoints)
    for u, v in zip(m.waypoints, back.waypoints):
        assert abs(u.lat - v.lat) < 1e-6 and abs(u.lon - v.lon) < 1e-6
        assert u.mode == v.mode and u.kind == v.kind
        if u.depth_m:
            assert v.depth_m == pytest.approx(u.depth_m, abs=1e-5)


def test_reads_committed_pymavlink_file():
    m = formats.read(DATA / "pymavlink_saved.waypoints")
    assert m.source_format == "mavlink"
    assert [w.kind for w in m.waypoints] == ["start", "transit", "survey", "survey", "survey", "end"]
    assert [w.depth_m for w in m.waypoints] == [0.0, 12.5, 14.25, 15.0, 13.0, 0.0]
    assert all(w.speed_m_s == 0.8 for w in m.waypoints)
    assert m.waypoints[1].tolerance_m == 2.0
    assert any("NAV_DELAY" in n for n in m.notes)


@pytest.mark.parametrize("seed", range(5))
def test_round_trips(seed, terrain_vehicle):
    m = random_mission(seed, mid_surface=seed % 2 == 1)
    for name, reader in (("mavlink", mavlink.read_waypoints), ("qgc-plan", mavlink.read_plan)):
        back = reader(formats.write_text(m, name, terrain_vehicle), f"r.{name}")
        assert back.source_format == name
        assert_same_mission(m, back)


def test_terrain_frame_only_where_the_profile_allows(terrain_vehicle):
    m = random_mission(3, modes=("altitude",))
    _, rows = _rows(mavlink.write_waypoints(m, terrain_vehicle))
    nav = [r for r in rows[1:] if int(r[3]) == ML.MAV_CMD_NAV_WAYPOINT]
    assert {int(r[2]) for r in nav} == {ML.MAV_FRAME_GLOBAL_TERRAIN_ALT}
    assert all(float(r[10]) > 0 for r in nav)
    rov = load_vehicle("bluerov2")
    for fmt in ("mavlink", "qgc-plan"):
        with pytest.raises(VehicleError, match="altitude"):
            formats.check_vehicle_can_take(m, fmt, rov)
    no_frame = dataclasses.replace(rov, altitude_mode=True, terrain_frame=False)
    with pytest.raises(VehicleError, match="terrain frame 10"):
        formats.write_text(m, "mavlink", no_frame)
    with pytest.raises(MissionFormatError, match="terrain frame"):
        mavlink.write_waypoints(m, no_frame)
    formats.check_vehicle_can_take(random_mission(3, modes=("depth",)), "mavlink", rov)


def test_plan_has_every_key_qgroundcontrol_requires():
    m = random_mission(4, modes=("depth",))
    doc = json.loads(mavlink.write_plan(m, load_vehicle("bluerov2")))
    assert doc["fileType"] == "Plan" and doc["version"] == 1 and isinstance(doc["groundStation"], str)
    assert doc["geoFence"] == {"version": 2, "circles": [], "polygons": []}
    assert doc["rallyPoints"] == {"version": 2, "points": []}
    mis = doc["mission"]
    assert mis["version"] == 2 and mis["firmwareType"] == ML.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert mis["vehicleType"] == ML.MAV_TYPE_SUBMARINE
    assert mis["cruiseSpeed"] == 1.0 and mis["hoverSpeed"] == 1.0
    assert mis["plannedHomePosition"][:2] == pytest.approx([m.waypoints[0].lat, m.waypoints[0].lon], abs=1e-9)
    items = mis["items"]
    assert [it["doJumpId"] for it in items] == list(range(1, len(items) + 1))
    for it in items:
        assert set(it) >= {"type", "frame", "command", "params", "autoContinue", "doJumpId"}
        assert it["type"] == "SimpleItem" and it["autoContinue"] is True
        assert len(it["params"]) == 7 and all(isinstance(p, (int, float)) for p in it["params"])
        assert it["command"] in ALLOWED
    assert items[-1]["command"] == ML.MAV_CMD_NAV_LAND


def test_reads_qgroundcontrol_plan():
    m = formats.read(DATA / "qgroundcontrol.plan")
    assert m.source_format == "qgc-plan"
    assert [w.mode for w in m.waypoints] == ["surface", "depth", "depth", "surface"]
    assert [w.depth_m for w in m.waypoints] == [0.0, 10.0, 12.0, 0.0]
    assert m.waypoints[0].lat == 33.81 and m.waypoints[0].lon == -118.395
    assert m.waypoints[2].lat == 33.8105678
    assert m.crs == "EPSG:32611"


GOOD_HOME = "0\t1\t0\t16\t0\t0\t0\t0\t41.5\t2.8\t0\t1"


@pytest.mark.parametrize("lines, match", [
    (["QGC WPL 110", GOOD_HOME, "1\t0\t3\t16\t0\t2\t0\t0\t41.5\t2.8\t-5"], "line 3: 11 fields"),
    (["QGC WPL 100", GOOD_HOME], "line 1"),
    (["QGC WPL 110", GOOD_HOME, "2\t0\t3\t16\t0\t2\t0\t0\t41.5\t2.8\t-5\t1"], "line 3: seq 2"),
    (["QGC WPL 110", GOOD_HOME, "1\t0\t3\t16\t0\t0\t0\t0\t41.5\tx\t-5\t1"], "line 3: .*not a number"),
    (["QGC WPL 110", GOOD_HOME], "no waypoints"),
    ([""], "empty"),
])
def test_waypoints_reader_errors_name_the_line(lines, match):
    with pytest.raises(MissionFormatError, match=match):
        mavlink.read_waypoints("\n".join(lines) + "\n", "bad.waypoints")


WP = "2\t0\t3\t16\t0\t2\t0\t0\t41.5001\t2.8\t-5\t1"


@pytest.mark.parametrize("item, note", [
    ("1\t0\t3\t20\t0\t0\t0\t0\t41.5\t2.8\t-5\t1", "line 3: NAV_RETURN_TO_LAUNCH"),
    ("1\t0\t6\t16\t0\t0\t0\t0\t41.5\t2.8\t-5\t1", "line 3: frame 6"),
    ("1\t0\t3\t16\t0\t0\t0\t0\t41.5\t2.8\t0\t1", "line 3: z = 0"),
    ("1\t0\t3\t178\t0\t1\t-1\t0\t0\t0\t0\t1", "line 3: DO_CHANGE_SPEED"),
])
def test_items_the_vehicle_refuses_are_read_leniently_and_linted(item, note):
    """The reader keeps the file replayable (noting the item); the format rules flag it."""
    from auvmission.formats import lint

    text = "\n".join(["QGC WPL 110", GOOD_HOME, item, WP]) + "\n"
    m = mavlink.read_waypoints(text, "odd.waypoints")
    assert any(n.startswith(note) for n in m.notes), m.notes
    findings = lint.lint_waypoints(text, None, "odd.waypoints")
    # errors, and only the warning that a speed change before the first waypoint is ignored
    assert findings and any(f.severity == "error" for f in findings)
    assert all(f.severity == "error" or f.rule == "ignored_item" for f in findings)
    assert any("line 3" in f.message and f.severity == "error" for f in findings)


def test_plan_reader_errors_name_the_key():
    good = mavlink.write_plan(random_mission(0, modes=("depth",)))
    with pytest.raises(MissionFormatError, match="line"):
        mavlink.read_plan(good[: len(good) // 2], "cut.plan")
    doc = json.loads(good)
    doc["mission"]["items"][1]["params"].pop()
    with pytest.raises(MissionFormatError, match=r"mission\.items\[1\]\.params: 6 params"):
        mavlink.read_plan(json.dumps(doc), "bad.plan")
    doc = json.loads(good)
    del doc["geoFence"]
    with pytest.raises(MissionFormatError, match="geoFence"):
        mavlink.read_plan(json.dumps(doc), "bad.plan")
    doc = json.loads(good)
    doc["mission"]["items"][0]["type"] = "ComplexItem"
    with pytest.raises(MissionFormatError, match=r"items\[0\]\.type"):
        mavlink.read_plan(json.dumps(doc), "bad.plan")


def test_items_come_from_pymavlink_enums():
    assert mavlink.CMD_WAYPOINT == ML.MAV_CMD_NAV_WAYPOINT
    assert mavlink.FRAME_RELATIVE == ML.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert mavlink.FRAME_TERRAIN == ML.MAV_FRAME_GLOBAL_TERRAIN_ALT
    assert mavlink.CMD_LAND == ML.MAV_CMD_NAV_LAND
