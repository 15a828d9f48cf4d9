"""``--connect`` is checked before anything is opened: a URL that is none of the links a vehicle
is reached by is one line listing them (exit 2), a serial device that is not there one line
naming it (exit 5, a link problem); the valid forms still reach the vehicle."""

from __future__ import annotations

import os

import pytest
from ardusub_responder import ArduSubResponder, free_udp_port
from click.testing import CliRunner
from conftest import export_bluerov2_dive

from auvmission.cli.main import cli
from auvmission.core.errors import InputError, LinkError
from auvmission.link.protocol import Link
from auvmission.link.urls import check_url

FORMS = ("udpin:HOST:PORT", "udpout:HOST:PORT", "udp:HOST:PORT", "tcp:HOST:PORT",
         "tcpin:HOST:PORT", "/dev/ttyACM0", "COM3", "--baud")


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def one_line(res, code, *fragments):
    assert res.exit_code == code, res.output + res.stderr
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    err = res.stderr.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    assert "Traceback" not in res.output + res.stderr
    for f in fragments:
        assert f in err, err
    return err


@pytest.fixture(scope="module")
def dive(crop_path, tmp_path_factory):
    return export_bluerov2_dive(crop_path, tmp_path_factory.mktemp("url"))


BAD = [
    ("banana", "not a link nor a serial device"),
    ("tcp:host-without-port", "tcp: takes HOST:PORT"),
    ("udpin:0.0.0.0:notaport", "port 'notaport' is not a number"),
    ("udpin:0.0.0.0:70000", "port '70000' is not a number from 1 to 65535"),
    ("udpin::14550", "udpin: takes HOST:PORT"),
    ("127.0.0.1:14550", "udpin:127.0.0.1:14550 to listen"),
    ("udpn:0.0.0.0:14550", "unknown kind of link udpn:"),
    ("", "no link given"),
]


@pytest.mark.parametrize("url, why", BAD)
def test_a_bad_url_is_one_line_listing_the_forms(tmp_path, url, why):
    res = run("download", "--connect", url, "-o", tmp_path / "held.waypoints", "--timeout", 1)
    err = one_line(res, 2, f"--connect {url}:", why, *FORMS)
    assert "serial" not in err.split(";")[0] or url == "banana"  # not pyserial's words
    assert res.stdout == ""  # nothing opened, nothing waited for


@pytest.mark.parametrize("url, why", BAD[:3])
def test_upload_refuses_it_before_the_validation(dive, crop_path, url, why):
    res = run("upload", dive, "--connect", url, "--bathy", crop_path, "--vehicle", "bluerov2")
    one_line(res, 2, why, *FORMS)
    assert "validation" not in res.stdout


def test_a_serial_device_that_is_not_there(tmp_path):
    res = run("download", "--connect", "/dev/does-not-exist", "-o", tmp_path / "h.waypoints")
    one_line(res, 5, "--connect /dev/does-not-exist: no such serial device", "plugged in")


def test_a_file_is_not_a_serial_device(tmp_path):
    """pymavlink would replay an existing file as a telemetry log."""
    f = tmp_path / "flight.tlog"
    f.write_bytes(b"")
    res = run("download", "--connect", f, "-o", tmp_path / "h.waypoints")
    one_line(res, 2, "is a file, not a serial device", *FORMS)
    res = run("download", "--connect", tmp_path, "-o", tmp_path / "h.waypoints")
    one_line(res, 2, "is a folder, not a serial device")


def test_the_baud_rate_goes_in_its_option(tmp_path):
    res = run("download", "--connect", "/dev/ttyUSB9,57600", "-o", tmp_path / "h.waypoints")
    one_line(res, 2, "give the baud rate with --baud")


@pytest.mark.skipif(not hasattr(os, "openpty"), reason="no pseudo-terminals here")
def test_a_serial_device_is_opened_with_pyserial(tmp_path):
    """A pseudo-terminal stands for the vehicle's USB serial port: it is opened (pyserial),
    and with nothing on the other end it is the usual no-heartbeat line (exit 5)."""
    master, slave = os.openpty()
    try:
        dev = os.ttyname(slave)
        assert check_url(dev, 57600) == ("serial", dev)
        res = run("download", "--connect", dev, "--baud", 57600, "-o",
                  tmp_path / "h.waypoints", "--timeout", 0.5)
        one_line(res, 5, f"no heartbeat from an autopilot on {dev}")
        res = run("download", "--connect", dev, "--baud", 0, "-o", tmp_path / "h.waypoints")
        one_line(res, 2, "--baud 0: give the serial link's baud rate")
    finally:
        os.close(master)
        os.close(slave)


def test_check_url_kinds():
    assert check_url("udpin:0.0.0.0:14550") == ("udp", "udpin:0.0.0.0:14550")
    assert check_url(" UDPOUT:10.0.0.2:14550 ") == ("udp", "udpout:10.0.0.2:14550")
    assert check_url("TCP:localhost:5760") == ("tcp", "tcp:localhost:5760")
    assert check_url("tcpin:0.0.0.0:5760")[0] == "tcp"
    assert check_url("uds:/run/mav.sock") == ("local", "uds:/run/mav.sock")
    with pytest.raises(LinkError):
        check_url("/dev/ttyACM-none")
    with pytest.raises(InputError):
        check_url("COM3" if os.name != "nt" else "banana")


def test_the_link_checks_it_too():
    """Library users of Link get the same line, before pymavlink is given the URL."""
    with pytest.raises(InputError, match="not a link nor a serial device"):
        Link("banana", heartbeat_timeout_s=0.1)


@pytest.mark.parametrize("transport", ["udp", "tcp"])
def test_the_valid_forms_still_reach_the_vehicle(tmp_path, transport):
    port = free_udp_port()
    url = f"udpin:127.0.0.1:{port}" if transport == "udp" else f"TCP:127.0.0.1:{port}"
    with ArduSubResponder(port, transport=transport):
        out = tmp_path / "held.waypoints"
        res = run("download", "--connect", url, "-o", out, "--timeout", 5)
    assert res.exit_code == 0, res.output + res.stderr
    assert out.exists() and "saved to" in res.output
