"""The MAVLink mission protocol, ground-station side, with pymavlink's ``mavutil``.

Upload: ``MISSION_CLEAR_ALL`` (acknowledged), ``MISSION_COUNT``, then each ``MISSION_REQUEST_INT``
or older ``MISSION_REQUEST`` answered with ``MISSION_ITEM_INT`` (a request repeated or out of
order is answered again), until the vehicle's ``MISSION_ACK``. Download: ``MISSION_REQUEST_LIST``,
``MISSION_COUNT``, a ``MISSION_REQUEST_INT`` per item, our ``MISSION_ACK``. Each message waits at
most ``item_timeout_s`` for its answer and is sent again up to ``retries`` times (the protocol's
1.5 s and 5); ``MAV_MISSION_INVALID_SEQUENCE`` (the vehicle saw an item it had not asked for yet)
is not fatal; any other error ACK is (:class:`~auvmission.errors.VehicleRefused`, naming the
result and the item). No answer at all is a :class:`~auvmission.errors.LinkError`.

We speak as a ground station: system 255, component 190 (``MAV_COMP_ID_MISSIONPLANNER``).
"""

from __future__ import annotations

import time

from pymavlink import mavutil

from ..errors import InputError, LinkError, VehicleRefused
from .items import Item, item_from_message

ML = mavutil.mavlink
GCS_SYSTEM = 255
GCS_COMPONENT = ML.MAV_COMP_ID_MISSIONPLANNER
ITEM_TIMEOUT_S = 1.5
RETRIES = 5
HEARTBEAT_EVERY_S = 1.0


def result_name(code: int) -> str:
    e = ML.enums["MAV_MISSION_RESULT"].get(code)
    return e.name if e is not None else f"MAV_MISSION_RESULT {code}"


class Link:
    """A connection to one autopilot, found by its heartbeat."""

    def __init__(self, url: str, heartbeat_timeout_s: float = 10.0, baud: int = 115200,
                 item_timeout_s: float = ITEM_TIMEOUT_S, retries: int = RETRIES):
        self.url = url
        self.item_timeout_s = item_timeout_s
        self.retries = retries
        try:
            self.conn = mavutil.mavlink_connection(url, baud=baud, source_system=GCS_SYSTEM,
                                                   source_component=GCS_COMPONENT,
                                                   autoreconnect=False)
        except Exception as exc:  # pymavlink raises OSError, ValueError, serial errors, ...
            raise InputError(f"--connect {url}: cannot open the link ({exc}); give a pymavlink "
                             "URL such as udpin:0.0.0.0:14550, tcp:HOST:PORT or /dev/ttyACM0")
        self._last_hb = 0.0
        self.target_system = self.target_component = None
        self.autopilot = self.vehicle_type = None
        try:
            self._wait_heartbeat(heartbeat_timeout_s)
        except BaseException:
            self.close()
            raise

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

    def _wait_heartbeat(self, timeout_s):
        end = time.monotonic() + timeout_s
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
    def clear(self):
        """``MISSION_CLEAR_ALL``, until acknowledged."""
        for _ in range(self.retries + 1):
            self.mav.mission_clear_all_send(self.target_system, self.target_component)
            ack = self._recv("MISSION_ACK", self.item_timeout_s)
            if ack is None:
                continue
            if ack.type != ML.MAV_MISSION_ACCEPTED:
                raise VehicleRefused(f"the vehicle refused to clear its mission: "
                                     f"{result_name(ack.type)}")
            return
        raise LinkError(f"no answer to MISSION_CLEAR_ALL on {self.url} after {self.retries + 1} "
                        "tries: check the link")

    def _send_item(self, it: Item):
        self.mav.mission_item_int_send(
            self.target_system, self.target_component, it.seq, it.frame, it.command,
            it.current, it.autocontinue, *[float(p) for p in it.params], it.x_int, it.y_int,
            float(it.z))

    def upload(self, items, progress=None):
        """Send ``items`` (item 0 the home); ``progress(n_sent)`` after each new item."""
        count = len(items)
        self.clear()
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
                    what = "MISSION_COUNT" if last is None else f"item {last}"
                    raise LinkError(f"the vehicle stopped answering after {what} "
                                    f"({self.retries + 1} tries of {self.item_timeout_s:g} s): "
                                    "check the link")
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
            self._send_item(items[seq])
            last, tries = seq, 0
            if seq > highest:
                highest = seq
                if progress is not None:
                    progress(seq + 1)

    def download(self, progress=None) -> list:
        """The items the vehicle holds (item 0 its home)."""
        count = None
        for _ in range(self.retries + 1):
            self.mav.mission_request_list_send(self.target_system, self.target_component)
            msg = self._recv("MISSION_COUNT", self.item_timeout_s)
            if msg is not None:
                count = int(msg.count)
                break
        if count is None:
            raise LinkError(f"no answer to MISSION_REQUEST_LIST on {self.url} after "
                            f"{self.retries + 1} tries: check the link")
        out = []
        for seq in range(count):
            got = None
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
                raise LinkError(f"the vehicle did not send item {seq} of {count} "
                                f"({self.retries + 1} tries): check the link")
            out.append(got)
            if progress is not None:
                progress(seq + 1)
        self.mav.mission_ack_send(self.target_system, self.target_component,
                                  ML.MAV_MISSION_ACCEPTED)
        return out
