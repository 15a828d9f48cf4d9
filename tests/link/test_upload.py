"""Upload, read-back and download against a MAVLink vehicle that behaves like ArduSub 4.1.2
(``ardusub_responder``), over a real UDP socket, through the real commands."""

from __future__ import annotations

import re

import numpy as np
import pytest
from ardusub_responder import ArduSubResponder, free_udp_port
from click.testing import CliRunner
from conftest import export_bluerov2_dive
from pymavlink import mavutil, mavwp

from auvmission.cli.main import cli
from auvmission.core.errors import LinkError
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


def with_z(dive, folder, zs):
    """A copy of ``dive`` with the z of items ``zs`` ({seq: text}) replaced."""
    lines = dive.read_text().splitlines()
    for k, line in enumerate(lines[1:], start=1):
        f = line.split("\t")
        if int(f[0]) in zs:
            assert f[3] == "16"
            f[10] = zs[int(f[0])]
            lines[k] = "\t".join(f)
    out = folder / "trunc.waypoints"
    out.write_text("\n".join(lines) + "\n")
    return out


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_z_truncated_by_the_vehicle_reads_back_identical(dive, crop_path, tmp_path, transport):
    """ArduSub keeps -18.469999 and -18.47 as -18.46 m (whole centimetres, truncated toward
    zero): the read-back allows exactly that."""
    f = with_z(dive, tmp_path, {3: "-18.469999", 4: "-18.470000"})
    port = free_udp_port()
    with ArduSubResponder(port, transport=transport) as veh:
        url = f"udpin:127.0.0.1:{port}" if transport == "udp" else f"tcp:127.0.0.1:{port}"
        res = run("upload", f, "--connect", url, "--bathy", crop_path, "--vehicle", "bluerov2",
                  "--timeout", 5)
    assert res.exit_code == 0, res.output
    assert "read them back: identical" in res.output
    assert "z kept to whole centimetres, truncated toward zero" in res.output
    assert veh.held_z(3) == veh.held_z(4) == pytest.approx(-18.46, abs=1e-6)


def test_a_z_the_vehicle_keeps_a_centimetre_off_is_a_difference(dive, crop_path, tmp_path,
                                                                  monkeypatch):
    """A vehicle that rounds -18.469999 to -18.47 instead of truncating it is caught."""
    import ardusub_responder

    f = with_z(dive, tmp_path, {3: "-18.469999"})
    monkeypatch.setattr(ardusub_responder.ArduSubResponder, "_keep", _rounding_keep)
    port = free_udp_port()
    with ArduSubResponder(port):
        res = upload(f, crop_path, port)
    assert_error(res, 4, "item 3 (NAV_WAYPOINT): z -18.47 m on the vehicle, -18.469999 m in the "
                 "file (ArduSub 4.1.2 keeps -18.46 m)", "as validated")


_truncating_keep = ArduSubResponder._keep


def _rounding_keep(self, msg):
    kept = _truncating_keep(self, msg)
    kept["alt_cm"] = int(round(float(np.float32(msg.z)) * 100.0))
    return kept


def test_before_the_gps_home_item_0_reads_0_0_0(dive, crop_path, tmp_path):
    """Until its GPS home is set ArduSub sends 0, 0, 0 as item 0: the upload still reads back
    identical, and a download says its line 0 is no home."""
    port = free_udp_port()
    with ArduSubResponder(port, home=(0.0, 0.0, 0.0)):
        res = upload(dive, crop_path, port)
        assert res.exit_code == 0, res.output
        assert "read them back: identical" in res.output
        out = tmp_path / "held.waypoints"
        res = run("download", "--connect", f"udpin:127.0.0.1:{port}", "-o", out, "--timeout", 5)
    assert res.exit_code == 0, res.output
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("warning: ")]
    assert len(warn) == 1 and "no home yet" in warn[0] and str(out) in warn[0], res.stderr
    assert read_items(out)[0].lat == 0.0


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
    assert re.search(r"uploading \S+ despite \d+ validation error\(s\) \(--force\)", res.output)


def failing_file(dive, folder):
    """``dive`` with its first waypoint far below the seafloor: one validation error."""
    lines = dive.read_text().splitlines()
    f = lines[2].split("\t")
    f[10] = "-500.000000"
    lines[2] = "\t".join(f)
    bad = folder / "deep.waypoints"
    bad.write_text("\n".join(lines) + "\n")
    return bad


FORCED = re.compile(r"the upload was forced despite \d+ validation error\(s\) \(--force\)$")


def test_forced_upload_that_reads_back_different_says_what_was_forced(dive, crop_path, tmp_path):
    bad = failing_file(dive, tmp_path)
    port = free_udp_port()
    with ArduSubResponder(port, fault="corrupt", at=4):
        res = upload(bad, crop_path, port, "--force")
    assert_error(res, 4, f"the vehicle does not hold {bad} as uploaded", "item 4", "position")
    assert FORCED.search(res.stderr.strip().splitlines()[-1]), res.stderr
    assert "as validated" not in res.output


def test_forced_upload_that_is_refused_says_what_was_forced(dive, crop_path, tmp_path):
    bad = failing_file(dive, tmp_path)
    port = free_udp_port()
    with ArduSubResponder(port, fault="refuse", at=3):
        res = upload(bad, crop_path, port, "--force")
    assert_error(res, 4, "MAV_MISSION_UNSUPPORTED", "the vehicle now holds 3 items")
    assert FORCED.search(res.stderr.strip().splitlines()[-1]), res.stderr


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

    # -18.47: float32 -18.4699993, times 100 -1846.99988, ArduSub keeps -1846 cm
    wp = Item(1, 3, ML.MAV_CMD_NAV_WAYPOINT, (0.0, 2.0, 0.0, 0.0), 42.2, -70.7, -18.47)
    do = Item(2, 3, ML.MAV_CMD_DO_CHANGE_SPEED, (1.0, 0.8, -1.0, 0.0), 0.0, 0.0, 0.0)
    land = Item(3, 3, ML.MAV_CMD_NAV_LAND, (0.0,) * 4, 42.2, -70.7, 0.0)
    home = Item(0, 0, 16, (0.0,) * 4, 42.0, -70.0, 0.0)
    sent = [home, wp, do, land]
    kept = [replace(home, lat=1.0), ardusub_normalised(wp), ardusub_normalised(do),
            ardusub_normalised(land)]
    assert kept[1].params[1] == 0 and kept[2].frame == 0 and kept[3].params[3] == 1
    assert kept[1].z == -18.46
    assert differences(sent, kept, ardusub=True) == []
    # the vehicle's home before its GPS home is set
    assert differences(sent, [replace(home, lat=0.0, lon=0.0, z=0.0)] + kept[1:]) == []
    strict = differences(sent, kept, ardusub=False)
    assert any("item 0" in d for d in strict) and any("param2" in d for d in strict)
    assert any("frame" in d for d in strict) and any("z " in d for d in strict)
    assert any("item 3" in d and "param4" in d for d in strict)
    for bad, what in ((replace(kept[1], z=-18.47), "z -18.47 m on the vehicle"),  # rounded
                      (replace(kept[1], z=-18.48), "z -18.48 m"),  # a centimetre deeper
                      (replace(kept[1], z=-18.45), "z -18.45 m"),  # a centimetre shallower
                      (replace(kept[1], lat=42.2000002), "position"),
                      (replace(kept[1], params=(1.0, 0.0, 0.0, 0.0)), "param1"),
                      (replace(kept[1], frame=10), "frame"),
                      (replace(kept[1], command=ML.MAV_CMD_NAV_LAND), "command")):
        d = differences(sent, [kept[0], bad, *kept[2:]], ardusub=True)
        assert len(d) == 1 and "item 1" in d[0] and what in d[0], d
    assert "ArduSub 4.1.2 keeps -18.46 m" in differences(sent, [kept[0], replace(
        kept[1], z=-18.47), *kept[2:]])[0]
    # a firmware that keeps the file's own param2, frame or param4 holds the file's mission
    assert differences(sent, [kept[0], replace(kept[1], params=wp.params),
                              replace(kept[2], frame=3), land]) == []
    for bad, what in ((replace(kept[2], frame=10), "frame 10"),
                      (replace(kept[3], params=(0.0, 0.0, 0.0, 2.0)), "param4 2")):
        d = differences(sent, [kept[0], kept[1], *(bad if i == bad.seq else kept[i]
                                                   for i in (2, 3))])
        assert len(d) == 1 and what in d[0], d
    assert "holds 3 items" in differences(sent, kept[:3])[0]


def test_ctrl_c_during_the_upload_says_the_vehicle_may_hold_part_of_it(dive, crop_path,
                                                                      monkeypatch):
    port = free_udp_port()
    sent = []

    def interrupted(self, items, progress=None):
        sent.append(len(items))
        raise KeyboardInterrupt

    monkeypatch.setattr(Link, "upload", interrupted)
    with ArduSubResponder(port):
        res = upload(dive, crop_path, port)
    assert sent and res.exit_code == 130, res.output + res.stderr
    err = res.stderr.strip().splitlines()[-1]
    assert "interrupted during the upload" in err and "nothing was written" not in err
    assert "upload again before the dive" in err and "Traceback" not in res.output
