"""Upload, read-back and download against a MAVLink vehicle that behaves like ArduSub 4.1.2
(``ardusub_responder``), over a real UDP socket, through the real commands."""

from __future__ import annotations

import numpy as np
import pytest
from ardusub_responder import ArduSubResponder, free_udp_port
from click.testing import CliRunner
from conftest import export_bluerov2_dive
from pymavlink import mavutil, mavwp

from auvmission.cli.main import cli
from auvmission.errors import LinkError
from auvmission.link.compare import ardusub_normalised, differences
from auvmission.link.items import read_items
from auvmission.link.protocol import Link

ML = mavutil.mavlink


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_error(res, code, *fragments):
    assert res.exit_code == code, res.output
    err = res.stderr.strip().splitlines()
    assert err and err[-1].startswith("error: "), res.stderr
    assert "Traceback" not in res.output
    for f in fragments:
        assert f in err[-1], err[-1]


@pytest.fixture(scope="module")
def dive(crop_path, tmp_path_factory):
    return export_bluerov2_dive(crop_path, tmp_path_factory.mktemp("link"))


def upload(dive, crop_path, port, *extra):
    return run("upload", dive, "--connect", f"udpin:127.0.0.1:{port}", "--bathy", crop_path,
               "--vehicle", "bluerov2", "--timeout", 5, *extra)


def sent_items(responder):
    return [seq for t, seq in responder.received if t == "MISSION_ITEM_INT"]


@pytest.mark.parametrize("request_kind", ["plain", "int"])
def test_round_trip_is_exact_after_ardusub_normalisation(dive, crop_path, tmp_path, request_kind):
    port = free_udp_port()
    items = read_items(dive)
    # the vehicle's own home: its surface fix by the boat, a metre from the file's
    own_home = (items[0].lat + 1e-5, items[0].lon, 0.0)
    with ArduSubResponder(port, request=request_kind, home=own_home) as veh:
        res = upload(dive, crop_path, port)
        assert res.exit_code == 0, res.output + res.stderr
        assert "read them back: identical" in res.output
        out = tmp_path / "held.waypoints"
        res = run("download", "--connect", f"udpin:127.0.0.1:{port}", "-o", out, "--timeout", 5)
        assert res.exit_code == 0, res.output + res.stderr
    want = "MISSION_REQUEST_INT" if request_kind == "int" else "MISSION_REQUEST"
    assert veh.requests_sent and {k for k, _ in veh.requests_sent} == {want}
    # the ground station: clear, count, every item once in order, answered with MISSION_ITEM_INT
    assert veh.received[:2] == [("MISSION_CLEAR_ALL", None), ("MISSION_COUNT", None)]
    assert sent_items(veh)[:len(items)] == list(range(len(items)))
    # pymavlink's own reader loads the download; it is the file as ArduSub keeps it, exactly
    wp = mavwp.MAVWPLoader()
    assert wp.load(str(out)) == len(items)
    home = wp.wp(0)
    assert abs(home.x - own_home[0]) < 1e-7 and abs(home.y - own_home[1]) < 1e-7
    held = read_items(out)
    assert len(held) == len(items)
    for a, b in zip(items[1:], held[1:]):
        n = ardusub_normalised(a)
        assert (b.command, b.frame) == (n.command, n.frame)
        assert np.allclose(b.params, np.float32(n.params), rtol=0, atol=1e-6)
        assert abs(b.lat - a.lat) <= 1e-7 and abs(b.lon - a.lon) <= 1e-7
        assert b.z == pytest.approx(n.z, abs=1e-6)
    assert any(a.params[1] > 0 for a in items if a.command == ML.MAV_CMD_NAV_WAYPOINT)
    assert all(b.params[1] == 0 for b in held if b.command == ML.MAV_CMD_NAV_WAYPOINT)
    # and the download is a mission file like any other
    res = run("validate", out, "--bathy", crop_path, "--vehicle", "bluerov2")
    assert res.exit_code == 0, res.output


@pytest.mark.parametrize("at", [0, 3])
def test_a_dropped_request_is_recovered_by_resending(dive, crop_path, at):
    port = free_udp_port()
    with ArduSubResponder(port, fault="drop", at=at) as veh:
        res = upload(dive, crop_path, port)
    assert res.exit_code == 0, res.output + res.stderr
    if at == 0:  # nothing asked after the count: the count is sent again
        assert [t for t, _ in veh.received].count("MISSION_COUNT") == 2
    else:  # the last item is sent again; the vehicle says INVALID_SEQUENCE and asks again
        assert sent_items(veh).count(at - 1) == 2
        assert ML.MAV_MISSION_INVALID_SEQUENCE in veh.acks_sent
    assert "identical" in res.output


def test_a_repeated_request_is_answered_again(dive, crop_path):
    port = free_udp_port()
    with ArduSubResponder(port, fault="repeat", at=2) as veh:
        res = upload(dive, crop_path, port)
    assert res.exit_code == 0, res.output + res.stderr
    assert veh.requests_sent.count(("MISSION_REQUEST", 2)) == 2
    assert sent_items(veh).count(2) == 2


def test_an_out_of_order_request_is_answered(dive, crop_path):
    port = free_udp_port()
    with ArduSubResponder(port, fault="out_of_order", at=2) as veh:
        res = upload(dive, crop_path, port)
    assert res.exit_code == 0, res.output + res.stderr
    assert sent_items(veh)[:5] == [0, 1, 3, 2, 4]


def test_invalid_sequence_mid_transfer_is_not_fatal(dive, crop_path):
    port = free_udp_port()
    with ArduSubResponder(port, fault="invalid_sequence", at=2) as veh:
        res = upload(dive, crop_path, port)
    assert res.exit_code == 0, res.output + res.stderr
    assert ML.MAV_MISSION_INVALID_SEQUENCE in veh.acks_sent


def test_a_refused_item_stops_with_its_name_and_what_the_vehicle_holds(dive, crop_path):
    port = free_udp_port()
    items = read_items(dive)
    with ArduSubResponder(port, fault="refuse", at=3) as veh:
        res = upload(dive, crop_path, port)
    assert_error(res, 4, "MAV_MISSION_UNSUPPORTED", f"item 3 ({items[3].name})",
                 "the vehicle now holds 3 items")
    assert max(sent_items(veh)) == 3


def test_a_read_back_difference_names_the_item(dive, crop_path):
    port = free_udp_port()
    with ArduSubResponder(port, fault="corrupt", at=4):
        res = upload(dive, crop_path, port)
    assert_error(res, 4, "item 4", "position")


def test_no_heartbeat_says_check_the_link(dive, crop_path):
    port = free_udp_port()
    res = run("upload", dive, "--connect", f"udpin:127.0.0.1:{port}", "--bathy", crop_path,
              "--vehicle", "bluerov2", "--timeout", 0.5)
    assert_error(res, 5, "no heartbeat", "0.5 s", "check the link")


def test_the_validation_gate_comes_first(dive, crop_path, tmp_path):
    lines = dive.read_text().splitlines()
    f = lines[2].split("\t")
    assert f[3] == "16"
    f[10] = "-500.000000"  # far below the seafloor and the rating
    lines[2] = "\t".join(f)
    bad = tmp_path / "deep.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    port = free_udp_port()
    with ArduSubResponder(port) as veh:
        res = upload(bad, crop_path, port)
        assert_error(res, 3, "failed validation", "nothing was uploaded")
        assert veh.received == []
        res = upload(bad, crop_path, port, "--force")
    assert res.exit_code == 0, res.output + res.stderr
    assert "DESPITE" in res.output


def test_a_plan_file_over_tcp(crop_path, tmp_path):
    """A QGroundControl .plan, uploaded over TCP, read back and downloaded as .plan."""
    import json

    plan = tmp_path / "dive.plan"
    dive = export_bluerov2_dive(crop_path, tmp_path)
    res = run("export", tmp_path / "plan.geojson", "--bathy", crop_path, "--vehicle", "bluerov2",
              "-o", plan)
    assert res.exit_code == 0, res.output
    port = free_udp_port()
    home = read_items(plan)[0]
    with ArduSubResponder(port, transport="tcp", request="int",
                          home=(home.lat - 1e-5, home.lon, 0.0)) as veh:
        res = run("upload", plan, "--connect", f"tcp:127.0.0.1:{port}", "--bathy", crop_path,
                  "--vehicle", "bluerov2", "--timeout", 5)
        assert res.exit_code == 0, res.output + res.stderr
        out = tmp_path / "held.plan"
        res = run("download", "--connect", f"tcp:127.0.0.1:{port}", "-o", out, "--timeout", 5)
        assert res.exit_code == 0, res.output + res.stderr
    assert len(sent_items(veh)) == len(read_items(dive))
    doc = json.loads(out.read_text())
    assert doc["fileType"] == "Plan" and len(doc["mission"]["items"]) == len(read_items(dive)) - 1
    res = run("validate", out, "--bathy", crop_path, "--vehicle", "bluerov2")
    assert res.exit_code == 0, res.output


def test_link_resends_then_gives_up_when_the_vehicle_falls_silent(dive):
    port = free_udp_port()
    items = read_items(dive)
    with ArduSubResponder(port, fault="mute_after", at=2) as veh:
        with Link(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=5, item_timeout_s=0.1,
                  retries=3) as link:
            with pytest.raises(LinkError, match="after item 2"):
                link.upload(items)
    assert sent_items(veh).count(2) == 4  # sent once, then three resends


def test_comparison_rules():
    from dataclasses import replace

    from auvmission.link.items import Item

    wp = Item(1, 3, ML.MAV_CMD_NAV_WAYPOINT, (0.0, 2.0, 0.0, 0.0), 42.2, -70.7, -12.345)
    do = Item(2, 3, ML.MAV_CMD_DO_CHANGE_SPEED, (1.0, 0.8, -1.0, 0.0), 0.0, 0.0, 0.0)
    home = Item(0, 0, 16, (0.0,) * 4, 42.0, -70.0, 0.0)
    sent = [home, wp, do]
    kept = [replace(home, lat=1.0), ardusub_normalised(wp), ardusub_normalised(do)]
    assert kept[1].params[1] == 0 and kept[2].frame == 0 and kept[1].z == pytest.approx(-12.35)
    assert differences(sent, kept, ardusub=True) == []
    strict = differences(sent, kept, ardusub=False)
    assert any("item 0" in d for d in strict) and any("param2" in d for d in strict)
    assert any("frame" in d for d in strict) and any("z " in d for d in strict)
    for bad, what in ((replace(wp, z=-12.37), "z "), (replace(wp, lat=42.2000002), "position"),
                      (replace(wp, params=(1.0, 0.0, 0.0, 0.0)), "param1"),
                      (replace(wp, frame=10), "frame"),
                      (replace(wp, command=ML.MAV_CMD_NAV_LAND), "command")):
        d = differences(sent, [kept[0], bad, kept[2]], ardusub=True)
        assert len(d) == 1 and "item 1" in d[0] and what in d[0], d
    assert "holds 2 items" in differences(sent, kept[:2])[0]
