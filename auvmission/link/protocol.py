"""The MAVLink mission protocol, ground-station side, with pymavlink's ``mavutil``.

Upload: ``MISSION_CLEAR_ALL`` (acknowledged), ``MISSION_COUNT``, then each ``MISSION_REQUEST_INT``
or older ``MISSION_REQUEST`` answered with ``MISSION_ITEM_INT`` (a request repeated or out of
order is answered again), until the vehicle's ``MISSION_ACK``. Download: ``MISSION_REQUEST_LIST``,
``MISSION_COUNT``, a ``MISSION_REQUEST_INT`` per item, our ``MISSION_ACK``. Each message waits at
most ``item_timeout_s`` for its answer and is sent again up to ``retries`` times (the protocol's
1.5 s and 5); ``MAV_MISSION_INVALID_SEQUENCE`` (the vehicle saw an item it had not asked for yet)
is not fatal; any other error ACK is (:class:`~auvmission.core.errors.VehicleRefused`, naming the
result and the item). No answer at all is a :class:`~auvmission.core.errors.LinkError`.

A lost link is one :class:`~auvmission.core.errors.LinkError` and nothing on the terminal, the same
words on every transport ("the link to the vehicle on URL was lost after item N (why): check the
link"). pymavlink prints on its own when a TCP link ends ("EOF on TCP socket" on every read
that returns nothing, so a closed link floods the terminal until the timeouts run out) and
between its connection attempts; the connection's EOF and disconnect handlers are replaced on
the instance to raise at the first EOF instead, its reads turn a socket error into the
``LinkError``, and a TCP connection is attempted once at a time, quietly, until the heartbeat
timeout. On UDP nothing says the vehicle went away: the retries and timeouts find it.

We speak as a ground station: system 255, component 190 (``MAV_COMP_ID_MISSIONPLANNER``).
"""

from __future__ import annotations

import socket
import time

from pymavlink import mavutil

from ..core.errors import InputError, LinkError, VehicleRefused
from .items import Item, item_from_message
from .urls import FORMS, check_url

ML = mavutil.mavlink
GCS_SYSTEM = 255
GCS_COMPONENT = ML.MAV_COMP_ID_MISSIONPLANNER
ITEM_TIMEOUT_S = 1.5
RETRIES = 5
HEARTBEAT_EVERY_S = 1.0
#: Pause between two attempts to open a TCP connection nothing accepts yet.
CONNECT_RETRY_S = 0.5
#: URL prefixes of the stream sockets pymavlink connects to (``mavtcp``, ``mavuds``).
_STREAM = ("tcp:", "uds:", "unix:")


def result_name(code: int) -> str:
    e = ML.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e is not None else f"MAV_MISSION_RESULT {code}"


class Link:
    """A connection to one autopilot, found by its heartbeat."""

    def __init__(self, url: str, heartbeat_timeout_s: float = 10.0, baud: int = 115200,
                 item_timeout_s: float | None = None, retries: int | None = None):
        self.url = url
        # the module's values at call time (not at import), so that one place sets them
        self.item_timeout_s = ITEM_TIMEOUT_S if item_timeout_s is None else item_timeout_s
        self.retries = RETRIES if retries is None else retries
        self._last_hb = 0.0
        self.target_system = self.target_component = None
        self.autopilot = self.vehicle_type = None
        self._stage = "while waiting for its heartbeat"
        # checked before pymavlink sees it: pymavlink opens what it does not recognise as a
        # serial port, or as a log file to replay
        self.kind, self._open_url = check_url(url, baud)
        end = time.monotonic() + heartbeat_timeout_s
        self.conn = self._open(baud, heartbeat_timeout_s, end)
        self._guard()
        try:
            self._wait_heartbeat(heartbeat_timeout_s, end)
        except BaseException:
            self.close()
            raise

    def _open(self, baud, timeout_s, end):
        """The pymavlink connection; a TCP port that refuses is tried again until ``end``."""
        url = self._open_url
        stream = url.startswith(_STREAM)
        # one attempt per call: between its own attempts pymavlink prints "... sleeping"
        extra = {"retries": 0} if stream else {}
        while True:
            try:
                return mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSTEM,
                                                  source_component=GCS_COMPONENT,
                                                  autoreconnect=False, **extra)
            except OSError as exc:
                if self.kind == "serial":  # pyserial's SerialException is an OSError
                    raise LinkError(f"--connect {self.url}: cannot open the serial device "
                                    f"({exc}): check that no other program (QGroundControl, "
                                    "MAVProxy) holds it and that you may use it (on Linux, the "
                                    "dialout group)") from None
                if not stream or isinstance(exc, socket.gaierror):
                    raise self._cannot_open(exc) from None
                if isinstance(exc, ConnectionRefusedError) and time.monotonic() < end:
                    time.sleep(CONNECT_RETRY_S)  # the vehicle may still be starting
                    continue
                raise LinkError(f"nothing accepted a connection on {url} in {timeout_s:g} s "
                                f"({exc.strerror or exc}): check that the vehicle (or its "
                                "simulator) is running and the URL and port") from None
            except Exception as exc:  # pymavlink raises ValueError, serial errors, ...
                raise self._cannot_open(exc) from None

    def _cannot_open(self, exc):
        return InputError(f"--connect {self.url}: cannot open the link ({exc}); give {FORMS}")

    def _lost(self, why) -> LinkError:
        """The one error of a lost link, whatever the transport."""
        who = "the vehicle" if self.target_system is not None else "an autopilot"
        return LinkError(f"the link to {who} on {self.url} was lost {self._stage} ({why}): "
                         "check the link")

    def _guard(self):
        """Make the connection raise :meth:`_lost` where pymavlink would print (and go on)."""
        conn = self.conn

        def closed():
            who = "the vehicle" if self.target_system is not None else "the other end"
            raise self._lost(f"{who} closed the connection")

        def reset():
            raise self._lost("the connection was reset")

        if hasattr(conn, "handle_eof"):  # mavtcp, mavuds: called on each read of b"" / ECONNRESET
            conn.handle_eof = closed
            conn.handle_disconnect = reset
        recv = conn.recv

        def guarded_recv(n=None):
            try:
                return recv(n)
            except LinkError:
                raise
            except OSError as exc:  # a socket or serial error pymavlink passes on
                raise self._lost(exc.strerror or exc) from None

        conn.recv = guarded_recv

    # ------------------------------------------------------------------ plumbing
    def close(self):
        try:
            self.conn.close()
        except Exception:
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def mav(self):
        return self.conn.mav

    def _heartbeat(self, force=False):
        now = time.monotonic()
        if force or now - self._last_hb >= HEARTBEAT_EVERY_S:
            self.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._last_hb = now

    def _wait_heartbeat(self, timeout_s, end):
        while True:
            left = end - time.monotonic()
            if left <= 0:
                raise LinkError(f"no heartbeat from an autopilot on {self.url} in {timeout_s:g} s: "
                                "check the link (tether, companion computer, the URL and port)")
            msg = self.conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(left, 0.5))
            if msg is None:
                continue
            if msg.type == ML.MAV_TYPE_GCS or msg.autopilot == ML.MAV_AUTOPILOT_INVALID:
                continue  # another ground station or a companion component
            self.target_system = msg.get_srcSystem()
            self.target_component = msg.get_srcComponent()
            self.autopilot, self.vehicle_type = msg.autopilot, msg.type
            self._heartbeat(force=True)
            return msg

    @property
    def is_ardusub(self) -> bool:
        return (self.autopilot == ML.MAV_AUTOPILOT_ARDUPILOTMEGA
                and self.vehicle_type == ML.MAV_TYPE_SUBMARINE)

    def _recv(self, types, timeout_s):
        """The next message of ``types`` from the autopilot addressed to us, or None."""
        end = time.monotonic() + timeout_s
        while True:
            self._heartbeat()
            left = end - time.monotonic()
            if left <= 0:
                return None
            msg = self.conn.recv_match(type=types, blocking=True, timeout=min(left, 0.25))
            if msg is None:
                continue
            if msg.get_srcSystem() != self.target_system:
                continue
            ts = getattr(msg, "target_system", GCS_SYSTEM)
            if ts not in (0, GCS_SYSTEM):
                continue
            return msg

    # ------------------------------------------------------------------ protocol
    def _silent(self) -> LinkError:
        """The vehicle answered none of the tries of one message."""
        return self._lost(f"no answer to {self.retries + 1} tries of {self.item_timeout_s:g} s")

    def clear(self):
        """``MISSION_CLEAR_ALL``, until acknowledged."""
        self._stage = "at MISSION_CLEAR_ALL"
        for _ in range(self.retries + 1):
            self.mav.mission_clear_all_send(self.target_system, self.target_component)
            ack = self._recv("MISSION_ACK", self.item_timeout_s)
            if ack is None:
                continue
            if ack.type != ML.MAV_MISSION_ACCEPTED:
                raise VehicleRefused(f"the vehicle refused to clear its mission: "
                                     f"{result_name(ack.type)}")
            return
        raise self._silent()

    def _send_item(self, it: Item):
        self.mav.mission_item_int_send(
            self.target_system, self.target_component, it.seq, it.frame, it.command,
            it.current, it.autocontinue, *[float(p) for p in it.params], it.x_int, it.y_int,
            float(it.z))

    def upload(self, items, progress=None):
        """Send ``items`` (item 0 the home); ``progress(n_sent)`` after each new item."""
        count = len(items)
        self.clear()
        self._stage = "after MISSION_COUNT"
        self.mav.mission_count_send(self.target_system, self.target_component, count)
        last = None  # seq of the last item sent; None: the count
        tries = 0
        highest = -1
        while True:
            msg = self._recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                             self.item_timeout_s)
            if msg is None:
                tries += 1
                if tries > self.retries:
                    raise self._silent()
                if last is None:
                    self.mav.mission_count_send(self.target_system, self.target_component, count)
                else:
                    self._send_item(items[last])
                continue
            if msg.get_type() == "MISSION_ACK":
                if getattr(msg, "mission_type", 0) not in (0, None):
                    continue
                if msg.type == ML.MAV_MISSION_ACCEPTED:
                    if highest < count - 1:
                        raise VehicleRefused(
                            f"the vehicle accepted the mission after item {highest} of "
                            f"{count - 1}: it did not ask for every item")
                    return
                if msg.type == ML.MAV_MISSION_INVALID_SEQUENCE:
                    continue  # it saw an item it had not asked for (yet): it asks again
                item = items[last] if last is not None else None
                where = f" at {item.describe()}" if item is not None else " at MISSION_COUNT"
                raise VehicleRefused(f"the vehicle refused the mission{where}: "
                                     f"{result_name(msg.type)}")
            seq = int(msg.seq)
            if not 0 <= seq < count:
                raise VehicleRefused(f"the vehicle asked for item {seq} of a {count}-item mission")
            self._stage = f"after item {seq}"
            self._send_item(items[seq])
            last, tries = seq, 0
            if seq > highest:
                highest = seq
                if progress is not None:
                    progress(seq + 1)

    def download(self, progress=None) -> list:
        """The items the vehicle holds (item 0 its home)."""
        count = None
        self._stage = "at MISSION_REQUEST_LIST"
        for _ in range(self.retries + 1):
            self.mav.mission_request_list_send(self.target_system, self.target_component)
            msg = self._recv("MISSION_COUNT", self.item_timeout_s)
            if msg is not None:
                count = int(msg.count)
                break
        if count is None:
            raise self._silent()
        out = []
        for seq in range(count):
            got = None
            self._stage = f"while reading item {seq} of {count} from the vehicle"
            for _ in range(self.retries + 1):
                self.mav.mission_request_int_send(self.target_system, self.target_component, seq)
                end = time.monotonic() + self.item_timeout_s
                while got is None:
                    msg = self._recv(["MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_ACK"],
                                     max(end - time.monotonic(), 0.0))
                    if msg is None:
                        break
                    if msg.get_type() == "MISSION_ACK":
                        if msg.type not in (ML.MAV_MISSION_ACCEPTED,
                                            ML.MAV_MISSION_INVALID_SEQUENCE):
                            raise VehicleRefused(f"the vehicle refused to send item {seq}: "
                                                 f"{result_name(msg.type)}")
                        continue
                    if int(msg.seq) == seq:
                        got = item_from_message(msg)
                if got is not None:
                    break
            if got is None:
                raise self._silent()
            out.append(got)
            if progress is not None:
                progress(seq + 1)
        self.mav.mission_ack_send(self.target_system, self.target_component,
                                  ML.MAV_MISSION_ACCEPTED)
        return out
