import dataclasses
import re

import pytest
from lxml import etree

from auvmission import formats
from auvmission.core.errors import MissionFormatError
from auvmission.formats import cola2
from auvmission.vehicle.profile import ActionSpec, load_vehicle

from mission_samples import DATA, assert_same_mission, random_mission

V2_BOOLS = ("no_altitude_goes_up", "use_yaw")


def _steps(text):
    root = etree.fromstring(text.encode())
    return root, root.findall("mission_step")


@pytest.mark.parametrize("seed", range(5))
def test_v2_round_trip(seed):
    m = random_mission(seed, extra_transits=True, mid_surface=seed % 2 == 0)
    back = cola2.read_text(cola2.write_text(m), "r.xml")
    assert back.source_format == "cola2"
    assert_same_mission(m, back)


@pytest.mark.parametrize("seed", range(5))
def test_v1_round_trip(seed):
    m = random_mission(seed, leg_m=(20.0, 250.0), extra_transits=True)
    text = formats.write_text(m, "cola2-v1")
    back = formats.FORMATS["cola2-v1"].read_text(text, "r.xml")
    assert back.source_format == "cola2-v1"
    assert_same_mission(m, back)


def test_v2_structure_as_the_vehicle_parser_wants():
    m = random_mission(1)
    text = cola2.write_text(m)
    assert "<!--" not in text
    root, steps = _steps(text)
    assert root.tag == "mission"
    first = root[0]
    assert first.tag == "version" and first.text == "2.0"
    assert not list(root.iter(etree.Comment))
    assert len(steps) == len(m.waypoints) - 1  # the start is where the vehicle begins
    for i, step in enumerate(steps, start=1):
        mans = step.findall("maneuver")
        assert len(mans) == 1
        man = mans[0]
        kind = man.get("type")
        assert kind in ("goto", "section")
        for tag in cola2.V2_TAGS[kind]:
            assert man.find(tag) is not None and man.find(tag).text, (i, tag)
        assert man.find("heave_mode").text in ("0", "1")
        assert man.find("no_altitude_goes_up").text in ("true", "false")
        w = m.waypoints[i]
        assert man.find("heave_mode").text == ("1" if w.mode == "altitude" else "0")
        assert float(man.find("final_latitude").text) == pytest.approx(w.lat, abs=1e-9)
        assert re.fullmatch(r"-?\d+\.\d{9}", man.find("final_longitude").text)
        if w.mode == "depth":
            assert float(man.find("final_depth").text) == pytest.approx(w.depth_m, abs=1e-4)
        if kind == "section":
            prev = m.waypoints[i - 1]
            assert float(man.find("initial_latitude").text) == pytest.approx(prev.lat, abs=1e-9)
            assert float(man.find("initial_longitude").text) == pytest.approx(prev.lon, abs=1e-9)
    # the descent from the start is a goto, survey legs are sections, the end surfaces
    kinds = [s.find("maneuver").get("type") for s in steps]
    assert kinds[0] == "goto" and set(kinds[1:-1]) == {"section"} and kinds[-1] == "goto"
    last = steps[-1].find("maneuver")
    assert float(last.find("final_depth").text) == 0 and last.find("heave_mode").text == "0"
    assert "True" not in text and "False" not in text


def test_v1_structure_capitalised_booleans_and_nested_positions():
    m = random_mission(2, leg_m=(20, 250))
    text = formats.write_text(m, "cola2-v1")
    root, steps = _steps(text)
    assert root.find("version") is None
    assert not list(root.iter(etree.Comment))
    for step in steps:
        man = step.find("maneuver")
        assert man.get("type") in ("waypoint", "section")
        positions = ["position"] if man.get("type") == "waypoint" else ["initial_position", "final_position"]
        for tag in positions:
            pos = man.find(tag)
            for sub in ("latitude", "longitude", "z", "altitude_mode"):
                assert pos.find(sub) is not None, (tag, sub)
            assert pos.find("altitude_mode").text in ("True", "False")
        assert man.find("speed") is not None
        assert all(man.find(f"tolerance/{a}") is not None for a in "xyz")
    assert "true" not in text and "false" not in text


def test_actions_only_from_the_vehicle_profile():
    m = random_mission(3)
    plain = load_vehicle("sparus2")
    assert "actions_list" not in cola2.write_text(m, plain)
    v = dataclasses.replace(plain, actions=(ActionSpec("/sparus2/camera/trigger", ("1", "0.5")),))
    root, steps = _steps(cola2.write_text(m, v))
    for step in steps:
        al = step.find("actions_list")
        if step.find("maneuver").get("type") == "section":
            action = al.find("action")
            assert action[0].tag == "action_id" and action[0].text == "/sparus2/camera/trigger"
            assert [p.text for p in action.findall("parameters/param")] == ["1", "0.5"]
        else:
            assert al is None
    back = cola2.read_text(etree.tostring(root, encoding="unicode"), "a.xml")
    assert_same_mission(m, back)


def test_long_legs_are_refused():
    m = random_mission(4, leg_m=(400, 700))
    cola2.write_text(m)  # v2 allows 750 m
    with pytest.raises(MissionFormatError, match="max_distance_to_waypoint"):
        formats.write_text(m, "cola2-v1")


def test_reads_hand_written_v1_file():
    m = formats.read(DATA / "cola2_v1_mission.xml")
    assert m.source_format == "cola2-v1"
    assert [w.kind for w in m.waypoints] == ["start", "transit", "survey", "transit", "end"]
    assert [w.mode for w in m.waypoints] == ["surface", "depth", "altitude", "depth", "surface"]
    assert m.waypoints[1].depth_m == 5.0 and m.waypoints[2].altitude_m == 3.0
    assert m.waypoints[2].speed_m_s == 0.8 and m.waypoints[2].tolerance_m == 3.0
    assert m.waypoints[2].lat == pytest.approx(41.7781) and m.waypoints[2].lon == pytest.approx(3.0335)
    assert m.waypoints[0].lat == m.waypoints[1].lat  # start above the first step
    assert m.crs == "EPSG:32631"


def test_reads_iquaview_v2_file():
    m = formats.read(DATA / "cola2_v2_iquaview.xml")
    assert m.source_format == "cola2"
    assert [w.mode for w in m.waypoints] == ["surface", "altitude", "altitude", "depth", "depth", "surface"]
    assert [w.kind for w in m.waypoints] == ["start", "transit", "survey", "survey", "transit", "end"]
    assert m.waypoints[3].depth_m == 18.5
    assert m.length_m > 0 and m.duration_s > 0


def _v2(body_step):
    return ('<mission><version>2.0</version><mission_step><maneuver type="goto">'
            + body_step + "</maneuver></mission_step></mission>")


GOOD = ("<final_latitude>41.7</final_latitude><final_longitude>3.0</final_longitude>"
        "<final_depth>10</final_depth><final_altitude>3</final_altitude><heave_mode>0</heave_mode>"
        "<surge_velocity>0.5</surge_velocity><tolerance_xy>2</tolerance_xy>"
        "<no_altitude_goes_up>true</no_altitude_goes_up>")


@pytest.mark.parametrize("text, match", [
    (_v2(GOOD).replace("<mission_step>", "<!-- x --><mission_step>"), "comment"),
    (_v2(GOOD).replace("2.0</version>", "2.000000</version>"), "exactly '2.0'"),
    (_v2(GOOD).replace("<final_depth>10</final_depth>", ""), r"mission_step 1 .*missing <final_depth>"),
    (_v2(GOOD).replace(">true<", ">True<"), "lowercase"),
    (_v2(GOOD).replace("<heave_mode>0", "<heave_mode>3"), "heave_mode"),
    (_v2(GOOD).replace(">10<", ">ten<"), r"final_depth.*line 1.*not a number"),
    (_v2(GOOD)[:-40], "line"),
    ("", "empty"),
    ("<mission><mission_step><maneuver type=\"waypoint\"><position><latitude>1</latitude>"
     "<longitude>2</longitude><z>3</z><altitude_mode>false</altitude_mode></position>"
     "<speed>1</speed><tolerance><x>1</x><y>1</y><z>1</z></tolerance></maneuver>"
     "</mission_step></mission>", "capitalised"),
    (_v2(GOOD).replace('type="goto"', 'type="waypoint"'), "not one of goto"),
    ("<mission><version>2.0</version></mission>", "no <mission_step>"),
])
def test_reader_errors_name_the_element(text, match):
    with pytest.raises(MissionFormatError, match=match):
        cola2.read_text(text, "bad.xml")


def test_version_must_be_first_child():
    text = _v2(GOOD).replace("<version>2.0</version>", "") .replace("</mission_step>", "</mission_step><version>2.0</version>")
    with pytest.raises(MissionFormatError, match="first child"):
        cola2.read_text(text, "bad.xml")


def test_multiline_error_reports_line_number():
    text = cola2.write_text(random_mission(0)).replace("<surge_velocity>", "<surge_velocity>x", 1)
    with pytest.raises(MissionFormatError, match=r"mission_step 1 .*surge_velocity.*line \d+"):
        cola2.read_text(text, "bad.xml")
