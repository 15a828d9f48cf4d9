"""A link lost mid-upload, on TCP and on UDP: one ``error:`` line, exit code 5, nothing printed by
pymavlink (which on its own prints "EOF on TCP socket" on every read of a closed TCP link, until
the timeouts run out), and at once where the transport says so (a TCP EOF)."""

from __future__ import annotations

import errno
import re
import socket
import threading
import time

import pytest
from ardusub_responder import ArduSubResponder, free_udp_port
from click.testing import CliRunner
from conftest import export_bluerov2_dive

from auvmission.cli.main import cli
from auvmission.core.errors import LinkError
from auvmission.link import protocol
from auvmission.link.items import read_items
from auvmission.link.protocol import Link

#: The words of a lost link, on every transport.
LOST = re.compile(r"^error: the link to the vehicle on (?P<url>\S+) was lost after item "
                  r"(?P<item>\d+) \((?P<why>[^)]+)\): check the link; what the vehicle now holds "
                  r"is unknown \(part of the mission may be on it\): upload again before the dive$")
#: tqdm's progress bar: a label, then a percentage and a bar up to the next \r or \n.
BAR = re.compile(r"(upload|read back|download):\s+\d+%\|[^\r\n]*|[ \t]*\r")


@pytest.fixture(scope="module")
def dive(crop_path, tmp_path_factory):
    return export_bluerov2_dive(crop_path, tmp_path_factory.mktemp("lost"))


def run(*args):
    return CliRunner().invoke(cli, [str(a) for a in args])


def assert_quiet_link_error(res, limit=2000):
    """Exit 5, one error line (the last), no traceback, no pymavlink output, and little output
    besides the progress bar."""
    assert res.exit_code == 5, res.output[-3000:]
    out = res.output  # stdout and stderr, as on the terminal
    assert "EOF on TCP socket" not in out and "Connection reset" not in out
    assert "sleeping" not in out and "Traceback" not in out
    assert len(BAR.sub("", out)) < limit, len(out)
    err = [ln for ln in res.stderr.splitlines() if ln.strip() and not BAR.fullmatch(ln.strip())]
    errors = [ln for ln in res.stderr.splitlines() if "error:" in ln]
    assert len(errors) == 1 and errors[0].startswith("error: "), errors
    assert err[-1] == errors[0]
    return errors[0]


def upload(dive, crop_path, url, *extra):
    return run("upload", dive, "--connect", url, "--bathy", crop_path, "--vehicle", "bluerov2",
               "--timeout", 5, *extra)


def test_tcp_link_closed_mid_upload_is_one_error_at_once(dive, crop_path):
    port = free_udp_port()
    with ArduSubResponder(port, transport="tcp", fault="close_after", at=3):
        t0 = time.monotonic()
        res = upload(dive, crop_path, f"tcp:127.0.0.1:{port}")
        took = time.monotonic() - t0
    line = assert_quiet_link_error(res)
    m = LOST.match(line)
    assert m, line
    assert m["url"] == f"tcp:127.0.0.1:{port}" and m["item"] == "3"
    assert m["why"] in ("the vehicle closed the connection", "the connection was reset")
    # the timeouts (6 tries of 1.5 s for the next request) were not waited for
    assert took < 8.0, took


def test_tcp_eof_raises_without_waiting_for_the_timeouts(dive):
    items = read_items(dive)
    port = free_udp_port()
    with ArduSubResponder(port, transport="tcp", fault="close_after", at=2):
        with Link(f"tcp:127.0.0.1:{port}", heartbeat_timeout_s=5, item_timeout_s=5.0) as link:
            t0 = time.monotonic()
            with pytest.raises(LinkError, match=r"was lost after item 2 \(the (vehicle closed "
                                                r"the connection|connection was reset)\)"):
                link.upload(items)
            assert time.monotonic() - t0 < 2.0  # one item timeout is 5 s


def test_udp_vehicle_gone_mid_upload_is_the_same_one_error(dive, crop_path, monkeypatch):
    monkeypatch.setattr(protocol, "ITEM_TIMEOUT_S", 0.2)  # 6 tries of 0.2 s, not of 1.5 s
    port = free_udp_port()
    with ArduSubResponder(port, fault="close_after", at=3):
        res = upload(dive, crop_path, f"udpin:127.0.0.1:{port}")
    line = assert_quiet_link_error(res)
    m = LOST.match(line)
    assert m, line
    assert m["url"] == f"udpin:127.0.0.1:{port}" and m["item"] == "3"
    assert m["why"] == "no answer to 6 tries of 0.2 s"


def test_tcp_closed_while_waiting_for_the_heartbeat(dive, crop_path):
    """A TCP port that accepts and closes at once (no vehicle behind it): no flood there
    either."""
    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = srv.getsockname()[1]

    def accept_and_close():
        try:
            conn, _ = srv.accept()
            conn.close()
        except OSError:
            pass

    th = threading.Thread(target=accept_and_close, daemon=True)
    th.start()
    try:
        t0 = time.monotonic()
        res = upload(dive, crop_path, f"tcp:127.0.0.1:{port}")
        took = time.monotonic() - t0
    finally:
        srv.close()
        th.join(2)
    line = assert_quiet_link_error(res)
    assert line.startswith(f"error: the link to an autopilot on tcp:127.0.0.1:{port} was lost "
                           "while waiting for its heartbeat (the other end closed the connection)"
                           ": check the link"), line
    assert took < 5.0, took  # --timeout 5 was not waited for


def test_tcp_port_nobody_listens_on(dive, crop_path):
    port = free_udp_port()  # nothing listens there on TCP
    res = run("upload", dive, "--connect", f"tcp:127.0.0.1:{port}", "--bathy", crop_path,
              "--vehicle", "bluerov2", "--timeout", 1)
    line = assert_quiet_link_error(res)
    assert line.startswith(f"error: nothing accepted a connection on tcp:127.0.0.1:{port} in "
                           "1 s (Connection refused): check that the vehicle"), line


def test_download_link_closed_is_one_error():
    port = free_udp_port()
    with ArduSubResponder(port, transport="tcp") as veh:
        with Link(f"tcp:127.0.0.1:{port}", heartbeat_timeout_s=5) as link:
            veh.leave()
            with pytest.raises(LinkError, match=r"^the link to the vehicle on tcp:\S+ was lost "
                                                r"at MISSION_REQUEST_LIST \(the (vehicle closed "
                                                r"the connection|connection was reset)\): "
                                                r"check the link$"):
                link.download()


class _FailingSocket:
    """A UDP socket whose reads fail as when the tether's network interface goes down."""

    def __init__(self, sock):
        self._sock = sock

    def recvfrom(self, n):
        raise OSError(errno.ENETDOWN, "Network is down")

    def __getattr__(self, name):
        return getattr(self._sock, name)


def test_udp_socket_error_is_a_link_error():
    port = free_udp_port()
    with ArduSubResponder(port):
        with Link(f"udpin:127.0.0.1:{port}", heartbeat_timeout_s=5) as link:
            link.conn.port = _FailingSocket(link.conn.port)
            with pytest.raises(LinkError, match=r"^the link to the vehicle on udpin:\S+ was lost "
                                                r"at MISSION_REQUEST_LIST \(Network is down\): "
                                                r"check the link$"):
                link.download()
            link.conn.port = link.conn.port._sock
