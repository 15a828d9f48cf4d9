"""A MAVLink mission-protocol vehicle for the tests, written with pymavlink, that behaves like
ArduSub 4.1.2 as it was seen in software-in-the-loop (``FORMATS.md``), over a real UDP socket.

It sends heartbeats (submarine, ArduPilot) to the ground station's port, as a BlueROV2's
companion computer does to ``udpin:0.0.0.0:14550`` (or listens on TCP, ``transport="tcp"``, as
SITL does); item 0 is home and reads back as its own home (``home=(0.0, 0.0, 0.0)``: as before
the GPS home is set). It stores items as ArduSub's ``AP_Mission`` does, written here from the
firmware's rules rather than from ``auvmission.link.compare`` so that the tests check one against
the other: param2 of NAV_WAYPOINT dropped, the frame of DO_ items 0, param4 of NAV_LAND 1, z kept
as an int32 of centimetres (``packet.z * 100.0f``, a float32 product, truncated toward zero) and
sent back as ``alt / 100.0f``. It asks for items with ``MISSION_REQUEST`` (``request="int"``:
``MISSION_REQUEST_INT``). An item it has not asked for gets ``MAV_MISSION_INVALID_SEQUENCE`` and
the request again, as ArduPilot answers it.

Fault modes (``fault``, at item ``at``): ``drop`` (the request for the item is lost once),
``repeat`` (the item is asked for twice), ``out_of_order`` (items ``at + 1`` and ``at`` are asked
for in that order), ``invalid_sequence`` (a spurious INVALID_SEQUENCE ACK after the item),
``refuse`` (the item is refused with ``refuse_with``, MAV_MISSION_UNSUPPORTED by default; items
before it stay stored, as ArduPilot writes each item when it arrives), ``mute_after`` (stops
answering anything after the item, heartbeats go on), ``close_after`` (the vehicle goes away
after storing the item: on TCP it closes the connection, as a killed SITL does; on UDP it closes
its socket and sends nothing more, heartbeats included), ``corrupt`` (stores the item 1 m further
north: the read-back must catch it).
"""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
from pymavlink import mavutil

ML = mavutil.mavlink
HOME = (42.2401234, -70.7012345, 0.0)


def free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _is_do(cmd):
    e = ML.enums["MAV_CMD"].get(cmd)
    return e is not None and e.name.startswith("MAV_CMD_DO_")


class ArduSubResponder:
    def __init__(self, port, request="plain", fault=None, at=None,
                 refuse_with=ML.MAV_MISSION_UNSUPPORTED, system=1, component=1, home=HOME,
                 transport="udp"):
        self.port = port
        self.transport = transport
        self.request = request
        self.fault = fault
        self.at = at
        self.refuse_with = refuse_with
        self.home = home
        # udp: it sends to the ground station's port (udpin there); tcp: it listens (tcp: there)
        url = f"udpout:127.0.0.1:{port}" if transport == "udp" else f"tcpin:127.0.0.1:{port}"
        self.conn = mavutil.mavlink_connection(url, source_system=system,
                                               source_component=component)
        self.stored = [self._home_item()]
        self.received = []  # (message type, seq or None) of everything the ground station sent
        self.requests_sent = []  # (message type, seq)
        self.acks_sent = []
        self._order = []
        self._pos = 0
        self._receiving = False
        self._dropped = False
        self._spurious = False
        self._muted = False
        self._gone = False
        self._leave = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    # ------------------------------------------------------------------ life cycle
    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join(5)
        self.conn.close()

    def _run(self):
        last_hb = 0.0
        while not self._stop.is_set():
            if self._leave.is_set() and not self._gone:
                self._go_away()
            if self._gone:
                time.sleep(0.05)
                continue
            now = time.monotonic()
            if now - last_hb > 0.2:
                self._send(lambda: self.conn.mav.heartbeat_send(
                    ML.MAV_TYPE_SUBMARINE, ML.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0,
                    ML.MAV_STATE_STANDBY))
                last_hb = now
            try:
                msg = self.conn.recv_match(blocking=True, timeout=0.05)
            except OSError:  # nobody listening on the port yet
                msg = None
            if msg is not None and msg.get_type() != "BAD_DATA":
                self._handle(msg)

    def leave(self, timeout=5.0):
        """Go away now, as ``close_after`` does after an item (done by the vehicle's thread)."""
        self._leave.set()
        end = time.monotonic() + timeout
        while not self._gone and time.monotonic() < end:
            time.sleep(0.01)

    def _go_away(self):
        """Close the link as a vehicle that is switched off (or a SITL that is killed) does."""
        self._gone = True
        if self.transport == "tcp":
            if self.conn.port is not None:
                self.conn.port.close()  # the ground station reads EOF (or a reset)
                self.conn.port = None
            self.conn.listen.close()  # and cannot connect again
        else:
            self.conn.port.close()

    def _send(self, fn):
        try:
            fn()
        except OSError:
            pass

    # ------------------------------------------------------------------ the vehicle
    def _home_item(self):
        lat, lon, alt = self.home
        return dict(seq=0, frame=ML.MAV_FRAME_GLOBAL, command=ML.MAV_CMD_NAV_WAYPOINT,
                    params=[0.0, 0.0, 0.0, 0.0], x=int(round(lat * 1e7)),
                    y=int(round(lon * 1e7)), z=alt)

    def _ack(self, kind):
        self.acks_sent.append(kind)
        self._send(lambda: self.conn.mav.mission_ack_send(255, 190, kind))

    def _ask(self, seq):
        kind = "MISSION_REQUEST_INT" if self.request == "int" else "MISSION_REQUEST"
        if self.fault == "drop" and seq == self.at and not self._dropped:
            self._dropped = True  # lost on the link
            return
        self.requests_sent.append((kind, seq))
        if kind == "MISSION_REQUEST_INT":
            self._send(lambda: self.conn.mav.mission_request_int_send(255, 190, seq))
        else:
            self._send(lambda: self.conn.mav.mission_request_send(255, 190, seq))

    def _handle(self, msg):
        t = msg.get_type()
        if t == "HEARTBEAT":
            return
        self.received.append((t, getattr(msg, "seq", None)))
        if self._muted:
            return
        if t == "MISSION_CLEAR_ALL":
            self.stored = [self._home_item()]
            self._receiving = False
            self._ack(ML.MAV_MISSION_ACCEPTED)
        elif t == "MISSION_COUNT":
            n = int(msg.count)
            order = list(range(n))
            if self.fault == "out_of_order" and self.at is not None and self.at + 1 < n:
                order[self.at], order[self.at + 1] = order[self.at + 1], order[self.at]
            if self.fault == "repeat" and self.at is not None and self.at < n:
                order.insert(order.index(self.at) + 1, self.at)
            self._order, self._pos, self._receiving = order, 0, True
            self._count = n
            self.stored = self.stored[:1] + [None] * (n - 1)
            self._ask(order[0])
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            if not self._receiving:
                return
            seq = int(msg.seq)
            if seq != self._order[self._pos]:
                self._ack(ML.MAV_MISSION_INVALID_SEQUENCE)
                self._ask(self._order[self._pos])
                return
            if self.fault == "refuse" and seq == self.at:
                self._receiving = False
                self.stored = [it for it in self.stored if it is not None]
                self._ack(self.refuse_with)
                return
            if seq > 0:
                self.stored[seq] = self._keep(msg)
                if self.fault == "corrupt" and seq == self.at:
                    self.stored[seq]["x"] += 90  # 9e-6 degrees, 1 m
            self._pos += 1
            if self.fault == "close_after" and seq == self.at:
                self._go_away()
                return
            if self.fault == "mute_after" and seq == self.at:
                self._muted = True
                return
            if self.fault == "invalid_sequence" and seq == self.at and not self._spurious:
                self._spurious = True
                self._ack(ML.MAV_MISSION_INVALID_SEQUENCE)
            if self._pos == len(self._order):
                self._receiving = False
                self._ack(ML.MAV_MISSION_ACCEPTED)
            else:
                self._ask(self._order[self._pos])
        elif t == "MISSION_REQUEST_LIST":
            held = [it for it in self.stored if it is not None]
            self._send(lambda: self.conn.mav.mission_count_send(255, 190, len(held)))
        elif t in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            held = [it for it in self.stored if it is not None]
            seq = int(msg.seq)
            if not 0 <= seq < len(held):
                self._ack(ML.MAV_MISSION_INVALID_SEQUENCE)
                return
            it = held[seq]
            if t == "MISSION_REQUEST_INT":
                self._send(lambda: self.conn.mav.mission_item_int_send(
                    255, 190, seq, it["frame"], it["command"], int(seq == 0), 1, *it["params"],
                    it["x"], it["y"], self._z(it)))
            else:
                self._send(lambda: self.conn.mav.mission_item_send(
                    255, 190, seq, it["frame"], it["command"], int(seq == 0), 1, *it["params"],
                    it["x"] / 1e7, it["y"] / 1e7, self._z(it)))

    @staticmethod
    def _z(it):
        """z on the wire: the home's as given, an item's ``alt / 100.0f`` (float32)."""
        if "alt_cm" in it:
            return float(np.float32(it["alt_cm"]) / np.float32(100.0))
        return it["z"]

    def _keep(self, msg):
        """What ArduSub 4.1.2 stores of an item."""
        params = [msg.param1, msg.param2, msg.param3, msg.param4]
        if msg.command == ML.MAV_CMD_NAV_WAYPOINT:
            params[1] = 0.0  # the acceptance radius is not stored
        if msg.command == ML.MAV_CMD_NAV_LAND:
            params[3] = 1.0  # 1 on read-back whatever was sent (0 and 7 seen in SITL)
        if msg.get_type() == "MISSION_ITEM_INT":
            x, y = int(msg.x), int(msg.y)
        else:
            x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
        # cmd.content.location.alt = packet.z * 100.0f: the product in float32, its conversion
        # to int32 truncates toward zero (C++ float-to-integer conversion)
        alt_cm = int(np.float32(msg.z) * np.float32(100.0))
        return dict(seq=int(msg.seq), frame=0 if _is_do(msg.command) else int(msg.frame),
                    command=int(msg.command), params=params, x=x, y=y, alt_cm=alt_cm)

    def held_z(self, seq):
        """The z the vehicle sends back for stored item ``seq``, as the wire's float32."""
        return self._z(self.stored[seq])
