"""Software-in-the-loop harness: the real ArduSub SITL binary as a process, and a small ground
station (pymavlink) that prepares it, flies a mission in AUTO and records what the vehicle did.

Times recorded from the vehicle are *simulated* milliseconds (``time_boot_ms`` of the messages
that carry it), never wall time: SITL runs ``--speedup`` times faster than real time when the
machine keeps up, and slower when it does not. Wall time only bounds how long anything may take
(``wall_cap_s`` everywhere), so a stuck vehicle fails with a message instead of hanging.

What ArduSub 4.1.2 does at start-up and to a mission is in ``../shared/sitl/README.md``; the
waits here follow it: GPS fix (about 8 s simulated), EKF origin and home (about 18 s; arming is
accepted from there), horizontal position from the EKF (about 41 s; AUTO is accepted from there).
"""

from __future__ import annotations

import atexit
import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink import mavutil, mavwp

ML = mavutil.mavlink
GCS_SYSTEM = 255
GCS_COMPONENT = ML.MAV_COMP_ID_MISSIONPLANNER
MODE = {name: number for number, name in mavutil.mode_mapping_sub.items()}  # ArduSub's modes
BASE_PORT = 5760  # instance N serves MAVLink on TCP 5760 + 10 N (and 5762, 5763 + 10 N)
#: Instances tried in order. 5-7 are kept free for people running SITL by hand on the same host.
INSTANCES = (0, 1, 2, 3, 4, 8, 9, 10, 11, 12, 13, 14)
#: ``EKF_STATUS_REPORT.flags``: the EKF has an absolute horizontal position (AUTO needs it).
EKF_POS_HORIZ_ABS = ML.EKF_POS_HORIZ_ABS
REACHED_TEXT = re.compile(r"Reached command #(\d+)")


class SitlError(AssertionError):
    """The vehicle did not do what a step waited for (an assertion failure in a test)."""


def instance_ports(n: int) -> tuple:
    """The ports SITL instance ``n`` binds: TCP for serial 0, 1 and 2; UDP for RC input and the
    IR-lock sensor."""
    return (("tcp", BASE_PORT + 10 * n), ("tcp", BASE_PORT + 2 + 10 * n),
            ("tcp", BASE_PORT + 3 + 10 * n), ("udp", 5501 + 10 * n), ("udp", 9015 + 10 * n))


def ports_free(n: int) -> bool:
    """Whether every port instance ``n`` needs can be bound now (found by binding them, with
    SO_REUSEADDR as SITL binds: a connection of an earlier run in TIME_WAIT does not count)."""
    for kind, port in instance_ports(n):
        s = socket.socket(socket.AF_INET,
                          socket.SOCK_STREAM if kind == "tcp" else socket.SOCK_DGRAM)
        try:
            if kind == "tcp":
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind(("0.0.0.0", port))
        except OSError:
            return False
        finally:
            s.close()
    return True


# ---------------------------------------------------------------------------- the process
class SitlProcess:
    """One ArduSub SITL process, started headless in ``workdir`` (it writes ``eeprom.bin`` and
    ``logs/`` there) with its console output in ``workdir / "sitl.log"``."""

    def __init__(self, binary, workdir, home, defaults, speedup=10, instances=INSTANCES):
        self.binary = Path(binary)
        self.workdir = Path(workdir)
        self.home = home  # (lat, lon)
        self.defaults = Path(defaults)
        self.speedup = speedup
        self.instances = instances
        self.proc = None
        self.instance = None
        self.log_path = self.workdir / "sitl.log"
        self.started_wall = None  # time.monotonic() when the process was started
        self.listening_s = None  # wall seconds from the start to the MAVLink port listening

    @property
    def port(self) -> int:
        return BASE_PORT + 10 * self.instance

    def command(self, instance) -> list:
        lat, lon = self.home
        return [str(self.binary), "-S", "-w", "--model", "vectored", "--speedup", str(self.speedup),
                "--defaults", str(self.defaults), "--home", f"{lat:.9f},{lon:.9f},0,0",
                f"-I{instance}"]

    def start(self, wall_cap_s=20.0):
        """Start on the first instance whose ports are free; another process can take a port
        between the check and the bind, so an instance that fails to listen is given up and the
        next one tried."""
        self.workdir.mkdir(parents=True, exist_ok=True)
        tried = []
        for n in self.instances:
            if not ports_free(n):
                tried.append(f"{n} (ports in use)")
                continue
            if self._start_instance(n, wall_cap_s):
                return self
            tried.append(f"{n} (did not listen: {self.log_tail(5)!r})")
            self.stop()
        raise SitlError(f"could not start {self.binary.name} on any instance: " + "; ".join(tried))

    def _start_instance(self, n, wall_cap_s) -> bool:
        self.instance = n
        # Appended: the log of an instance given up stays in front of the one that ran.
        with open(self.log_path, "ab") as log:
            log.write(f"$ {' '.join(self.command(n))}\n".encode())
            log.flush()
            self.started_wall = time.monotonic()
            self.proc = subprocess.Popen(self.command(n), cwd=self.workdir, stdout=log,
                                         stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
        _RUNNING.add(self)
        # SITL prints "Serial port 0 on TCP port P" once it listens there; when some other
        # process holds the port it prints "bind failed" and exits. (Connecting to find out would
        # start SITL's clock before our ground station is there.)
        want = f"Serial port 0 on TCP port {self.port}"
        end = self.started_wall + wall_cap_s
        while time.monotonic() < end:
            if self.proc.poll() is not None:
                return False
            if want in self.log_text():
                self.listening_s = time.monotonic() - self.started_wall
                return True
            time.sleep(0.02)
        return False

    def log_text(self) -> str:
        try:
            return self.log_path.read_text(errors="replace")
        except FileNotFoundError:
            return ""

    def log_tail(self, lines=40) -> str:
        return "\n".join(self.log_text().splitlines()[-lines:])

    def stop(self, term_wait_s=5.0):
        """SIGTERM, then SIGKILL if it has not gone after ``term_wait_s``."""
        _RUNNING.discard(self)
        p, self.proc = self.proc, None
        if p is None or p.poll() is not None:
            return
        try:
            os.kill(p.pid, signal.SIGTERM)
            p.wait(timeout=term_wait_s)
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait(timeout=term_wait_s)
        except ProcessLookupError:
            pass


#: Started and not yet stopped: stopped at interpreter exit too, should a test's own clean-up
#: never run (the fixtures stop them in any case, a failing test included).
_RUNNING = set()


@atexit.register
def _stop_all():
    for proc in list(_RUNNING):
        proc.stop(term_wait_s=2.0)


# ---------------------------------------------------------------------------- the record
@dataclass
class Flight:
    """What the vehicle reported, times in simulated milliseconds since its boot."""

    t_auto_ms: int | None = None  # the vehicle reported AUTO
    t_done_ms: int | None = None  # the NAV_LAND item reached: at the surface
    reached: dict = field(default_factory=dict)  # MISSION_ITEM_REACHED seq -> first time
    reached_text: dict = field(default_factory=dict)  # "Reached command #N" N -> first time
    statustext: list = field(default_factory=list)  # (t_ms, severity, text)
    # GLOBAL_POSITION_INT as (t_ms, lat, lon, depth_m, heading_deg)
    track: list = field(default_factory=list)
    camera_feedback: list = field(default_factory=list)  # (t_ms, img_idx, lat, lon)
    mission_current: list = field(default_factory=list)  # (t_ms, seq) on each change
    wall_s: float | None = None  # wall seconds AUTO -> done

    @property
    def duration_s(self) -> float:
        """AUTO to surfaced, simulated seconds."""
        return (self.t_done_ms - self.t_auto_ms) / 1000.0

    def reached_any(self, seq) -> bool:
        return seq in self.reached or seq in self.reached_text

    def reached_at(self, seq):
        """Simulated ms when item ``seq`` was reached, by either report (the earlier)."""
        ts = [d[seq] for d in (self.reached, self.reached_text) if seq in d]
        return min(ts) if ts else None

    def position_at(self, t_ms):
        """The last track row at or before ``t_ms``."""
        best = None
        for row in self.track:
            if row[0] > t_ms:
                break
            best = row
        return best


def distance_m(lat1, lon1, lat2, lon2) -> float:
    """Horizontal distance, flat over a dive site on a spherical Earth (within 0.5 %)."""
    r = 6378137.0
    dy = math.radians(lat2 - lat1) * r
    dx = math.radians(lon2 - lon1) * r * math.cos(math.radians((lat1 + lat2) / 2))
    return math.hypot(dx, dy)


# ---------------------------------------------------------------------------- ground station
class GroundStation:
    """A pymavlink ground station on one of SITL's MAVLink ports. Every wait pumps the link: it
    records the messages into :attr:`last` and :attr:`flight`, and sends our heartbeat at 1 Hz."""

    def __init__(self, port, wall_cap_s=30.0):
        self.port = port
        self.conn = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=GCS_SYSTEM,
                                               source_component=GCS_COMPONENT, autoreconnect=False,
                                               retries=3)
        self.last = {}  # message type -> latest message from the vehicle
        self.now_ms = 0  # latest time_boot_ms seen: the vehicle's simulated clock
        self.flight = Flight()
        self.recording = False
        self._hb_wall = 0.0
        self._hb_sim = 0
        self.target = None
        try:
            hb = self.wait(self._vehicle_heartbeat, wall_cap_s, "heartbeat from the vehicle")
        except BaseException:
            self.close()
            raise
        self.first_heartbeat_wall = time.monotonic()
        self.target = (hb.get_srcSystem(), hb.get_srcComponent())

    def close(self):
        try:
            self.conn.close()
        except Exception:
            pass

    @property
    def mav(self):
        return self.conn.mav

    def _vehicle_heartbeat(self):
        hb = self.last.get("HEARTBEAT")
        return hb if hb is not None and hb.type == ML.MAV_TYPE_SUBMARINE else None

    # -------------------------------------------------------------- the pump
    def _heartbeat(self):
        # 1 Hz of the vehicle's clock, and at least once a wall second while its clock stands
        # still (before it has started, or when the machine cannot keep up)
        wall = time.monotonic()
        if self.now_ms - self._hb_sim >= 1000 or wall - self._hb_wall >= 1.0:
            self.mav.heartbeat_send(ML.MAV_TYPE_GCS, ML.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._hb_sim, self._hb_wall = self.now_ms, wall

    def pump(self, timeout_s=0.05):
        """Take in what has arrived (waiting up to ``timeout_s`` for the first message)."""
        self._heartbeat()
        msg = self.conn.recv_match(blocking=True, timeout=timeout_s)
        while msg is not None:
            self._take(msg)
            msg = self.conn.recv_match(blocking=False)
        self._heartbeat()

    def _take(self, msg):
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if self.target is not None and msg.get_srcSystem() != self.target[0]:
            return
        t = getattr(msg, "time_boot_ms", None)
        if t is not None and t > self.now_ms:
            self.now_ms = t
        self.last[kind] = msg
        f = self.flight
        if kind == "STATUSTEXT":
            f.statustext.append((self.now_ms, msg.severity, msg.text))
        if not self.recording:
            return
        if kind == "GLOBAL_POSITION_INT":
            f.track.append((msg.time_boot_ms, msg.lat * 1e-7, msg.lon * 1e-7,
                            -msg.relative_alt / 1000.0, msg.hdg / 100.0))
        elif kind == "MISSION_ITEM_REACHED":
            f.reached.setdefault(msg.seq, self.now_ms)
        elif kind == "STATUSTEXT":
            # ArduSub's own report of a NAV_WAYPOINT reached; it comes even where the
            # MISSION_ITEM_REACHED does not (a waypoint followed by a DO_ item it verifies)
            m = REACHED_TEXT.search(msg.text)
            if m:
                f.reached_text.setdefault(int(m.group(1)), self.now_ms)
        elif kind == "CAMERA_FEEDBACK":
            f.camera_feedback.append((self.now_ms, msg.img_idx, msg.lat * 1e-7, msg.lng * 1e-7))
        elif kind == "MISSION_CURRENT":
            if not f.mission_current or f.mission_current[-1][1] != msg.seq:
                f.mission_current.append((self.now_ms, msg.seq))

    def wait(self, condition, wall_cap_s, what, every=None, every_s=1.0):
        """Pump until ``condition()`` is truthy and return it; ``every()`` (a request to repeat)
        is called at once and then every ``every_s`` wall seconds."""
        end = time.monotonic() + wall_cap_s
        next_every = 0.0
        while True:
            got = condition()
            if got:
                return got
            now = time.monotonic()
            if now > end:
                raise SitlError(f"no {what} within {wall_cap_s:g} s wall (vehicle clock "
                                f"{self.now_ms / 1000:.1f} s); last STATUSTEXT: "
                                f"{[t for _, _, t in self.flight.statustext[-5:]]}")
            if every is not None and now >= next_every:
                every()
                next_every = now + every_s
            self.pump()

    # -------------------------------------------------------------- commands
    def command(self, cmd, *params, wall_cap_s=10.0):
        """COMMAND_LONG, repeated until its COMMAND_ACK; returns the ACK's result."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        self.last.pop("COMMAND_ACK", None)

        def acked():
            a = self.last.get("COMMAND_ACK")
            return a if a is not None and a.command == cmd else None

        ack = self.wait(acked, wall_cap_s, f"COMMAND_ACK for command {cmd}",
                        every=lambda: self.mav.command_long_send(*self.target, cmd, 0, *p))
        return ack.result

    def command_accepted(self, cmd, *params, what, wall_cap_s=30.0, every_s=0.5):
        """The command, sent again every ``every_s`` until the vehicle accepts it (ArduSub
        refuses to arm, or to go to AUTO, until its EKF is ready)."""
        end = time.monotonic() + wall_cap_s
        while True:
            result = self.command(cmd, *params, wall_cap_s=max(end - time.monotonic(), 0.1))
            if result == ML.MAV_RESULT_ACCEPTED:
                return
            if time.monotonic() > end:
                raise SitlError(f"the vehicle did not accept {what} within {wall_cap_s:g} s wall "
                                f"(last result {result}, vehicle clock {self.now_ms / 1000:.1f} "
                                f"s); last STATUSTEXT: "
                                f"{[t for _, _, t in self.flight.statustext[-5:]]}")
            self._idle(every_s)

    def _idle(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.pump()

    def set_param(self, name, value, wall_cap_s=10.0):
        self.last.pop("PARAM_VALUE", None)

        def echoed():
            pv = self.last.get("PARAM_VALUE")
            return pv is not None and pv.param_id == name and abs(pv.param_value - value) < 1e-6

        self.wait(echoed, wall_cap_s, f"PARAM_VALUE {name} = {value}",
                  every=lambda: self.mav.param_set_send(*self.target, name.encode(), float(value),
                                                        ML.MAV_PARAM_TYPE_REAL32))

    def get_param(self, name, wall_cap_s=10.0) -> float:
        self.last.pop("PARAM_VALUE", None)

        def got():
            pv = self.last.get("PARAM_VALUE")
            return pv if pv is not None and pv.param_id == name else None

        return self.wait(got, wall_cap_s, f"PARAM_VALUE {name}",
                         every=lambda: self.mav.param_request_read_send(
                             *self.target, name.encode(), -1)).param_value

    def streams(self, rates_hz: dict):
        """Only the messages asked for: every data stream off, then one interval per message
        (less for the vehicle to send and for us to parse at ten times real time). Event
        messages (STATUSTEXT, MISSION_ITEM_REACHED, CAMERA_FEEDBACK, acks) come regardless."""
        self.mav.request_data_stream_send(*self.target, ML.MAV_DATA_STREAM_ALL, 0, 0)
        for name, hz in rates_hz.items():
            msg_id = getattr(ML, f"MAVLINK_MSG_ID_{name}")
            res = self.command(ML.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)
            if res != ML.MAV_RESULT_ACCEPTED:
                raise SitlError(f"the vehicle refused {name} at {hz:g} Hz (result {res})")

    def prepare(self, wall_cap_s=60.0):
        """The set-up the flight harness did: no GCS failsafe (FS_GCS_ENABLE 0), the streams
        the record needs, then a GPS 3D fix and the home (about 8 and 18 s simulated); returns
        the HOME_POSITION."""
        self.set_param("FS_GCS_ENABLE", 0)
        self.streams({"GLOBAL_POSITION_INT": 4, "MISSION_CURRENT": 2, "GPS_RAW_INT": 1,
                      "EKF_STATUS_REPORT": 1, "SYSTEM_TIME": 1, "HEARTBEAT": 1})
        self.wait(lambda: (self.last.get("GPS_RAW_INT") is not None
                           and self.last["GPS_RAW_INT"].fix_type >= 3), wall_cap_s, "GPS 3D fix")
        self.last.pop("HOME_POSITION", None)
        return self.wait(lambda: self.last.get("HOME_POSITION"), wall_cap_s, "HOME_POSITION",
                         every=lambda: self.mav.command_long_send(
                             *self.target, ML.MAV_CMD_REQUEST_MESSAGE, 0,
                             ML.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0), every_s=0.5)

    def mode(self):
        hb = self._vehicle_heartbeat()
        return None if hb is None else hb.custom_mode

    def armed(self) -> bool:
        hb = self._vehicle_heartbeat()
        return hb is not None and bool(hb.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED)

    def set_mode(self, name, wall_cap_s=30.0):
        """MAV_CMD_DO_SET_MODE until accepted; returns the vehicle's clock (ms) at the ACK."""
        self.command_accepted(ML.MAV_CMD_DO_SET_MODE, ML.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                              MODE[name], what=f"mode {name}", wall_cap_s=wall_cap_s)
        t = self.now_ms
        self.wait(lambda: self.mode() == MODE[name], wall_cap_s, f"heartbeat in mode {name}")
        return t

    def arm(self, wall_cap_s=30.0):
        """Arm in MANUAL (ArduSub accepts it from about 18 s simulated, once home is set)."""
        self.set_mode("MANUAL", wall_cap_s)
        self.command_accepted(ML.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arming",
                              wall_cap_s=wall_cap_s)
        self.wait(self.armed, wall_cap_s, "heartbeat armed")

    def wait_ekf_position(self, wall_cap_s=30.0):
        """Until the EKF has an absolute horizontal position (about 41 s simulated; AUTO is
        refused before)."""
        self.wait(lambda: (self.last.get("EKF_STATUS_REPORT") is not None
                           and self.last["EKF_STATUS_REPORT"].flags & EKF_POS_HORIZ_ABS),
                  wall_cap_s, "EKF horizontal position")

    # -------------------------------------------------------------- the mission
    def upload(self, path, wall_cap_s=30.0) -> int:
        """Load the .waypoints file (pymavlink's reader) with MISSION_COUNT, answering each
        MISSION_REQUEST(_INT) with MISSION_ITEM_INT; returns the item count once the vehicle
        has accepted it."""
        loader = mavwp.MAVWPLoader()
        loader.load(str(path))
        items = [loader.wp(i) for i in range(loader.count())]
        for kind in ("MISSION_ACK", "MISSION_REQUEST", "MISSION_REQUEST_INT"):
            self.last.pop(kind, None)
        self.mav.mission_count_send(*self.target, len(items))
        end = time.monotonic() + wall_cap_s
        while True:
            if time.monotonic() > end:
                raise SitlError(f"the upload of {path} did not finish in {wall_cap_s:g} s wall")
            self.pump()
            for kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                req = self.last.pop(kind, None)
                if req is not None:
                    w = items[req.seq]
                    self.mav.mission_item_int_send(
                        *self.target, w.seq, w.frame, w.command, 0, w.autocontinue, w.param1,
                        w.param2, w.param3, w.param4, int(round(w.x * 1e7)),
                        int(round(w.y * 1e7)), w.z)
            ack = self.last.pop("MISSION_ACK", None)
            if ack is not None:
                if ack.type != ML.MAV_MISSION_ACCEPTED:
                    raise SitlError(f"the vehicle refused {path}: MISSION_ACK type {ack.type}")
                return len(items)

    def fly(self, land_seq, sim_cap_s, wall_cap_s) -> Flight:
        """AUTO, then record until item ``land_seq`` (the NAV_LAND) is reached: the vehicle has
        surfaced. Gives up after ``sim_cap_s`` of the vehicle's clock or ``wall_cap_s`` of wall
        time after AUTO, whichever comes first."""
        f = self.flight
        self.recording = True
        t0 = time.monotonic()
        f.t_auto_ms = self.set_mode("AUTO")
        end_wall = t0 + wall_cap_s
        while not f.reached_any(land_seq):
            self.pump()
            late_sim = (self.now_ms - f.t_auto_ms) / 1000.0 > sim_cap_s
            if late_sim or time.monotonic() > end_wall:
                self.recording = False
                where = f.track[-1] if f.track else None
                raise SitlError(
                    f"the mission did not reach its NAV_LAND (item {land_seq}) within "
                    f"{sim_cap_s:.0f} s simulated / {wall_cap_s:.0f} s wall: "
                    f"{(self.now_ms - f.t_auto_ms) / 1000:.1f} s simulated, "
                    f"{time.monotonic() - t0:.1f} s wall after AUTO; mode {self.mode()}, "
                    f"armed {self.armed()}, MISSION_ITEM_REACHED {sorted(f.reached)}, "
                    f"'Reached command' {sorted(f.reached_text)}, last position {where}; last "
                    f"STATUSTEXT {[t for _, _, t in f.statustext[-8:]]}")
        f.t_done_ms = f.reached_at(land_seq)
        f.wall_s = time.monotonic() - t0
        self._idle(0.2)  # anything sent in the same instant (an image, a text)
        self.recording = False
        return f


# ---------------------------------------------------------------------------- the CLI
@dataclass
class CliResult:
    args: list
    returncode: int
    stdout: str
    stderr: str
    wall_s: float

    def __str__(self):
        return (f"$ auvmission {' '.join(self.args)}\nexit {self.returncode}\n--- stdout\n"
                f"{self.stdout[-4000:]}\n--- stderr\n{self.stderr[-4000:]}")


def auvmission(*args, cwd, timeout_s=300.0, gcs=None) -> CliResult:
    """The real command line, ``python -m auvmission ARGS`` in a subprocess; with ``gcs`` (a
    :class:`GroundStation`) its link is pumped while the command runs."""
    args = [str(a) for a in args]
    t0 = time.monotonic()
    # output to files, not pipes: nothing blocks on a full pipe while we pump the link
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen([sys.executable, "-m", "auvmission", *args], cwd=cwd,
                                stdout=out, stderr=err, text=True, stdin=subprocess.DEVNULL)
        while proc.poll() is None:
            if time.monotonic() - t0 > timeout_s:
                proc.kill()
                proc.wait()
                break
            if gcs is not None:
                gcs.pump()
            else:
                time.sleep(0.05)
        wall = time.monotonic() - t0
        out.seek(0)
        err.seek(0)
        res = CliResult(args, proc.returncode, out.read(), err.read(), wall)
    if wall > timeout_s:
        raise SitlError(f"auvmission did not finish in {timeout_s:g} s wall:\n{res}")
    return res


# ---------------------------------------------------------------------------- our missions
ROOT = Path(__file__).resolve().parents[2]  # the project
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
#: The Duxbury sample's launch (the flown dive's, ../shared/data/flights/duxbury_bluerov2/).
LAUNCH = (42.24943814, -70.71768805)
#: A dive of a few hundred metres from the launch, planned fast: the raster cropped around the
#: launch (--area) plans in about half the time of the whole raster.
EXPORT_OPTIONS = ("--budget", 300, "--planner", "rrt", "--seed", 7, "--iterations", 1000,
                  "--launch", f"{LAUNCH[0]},{LAUNCH[1]}", "--recover", "launch",
                  "--area", "lonlat:-70.7222,42.2470,-70.7132,42.2520")


def cli(*args, **kw) -> CliResult:
    """``auvmission ARGS`` from the project root (the real command line)."""
    return auvmission(*args, cwd=ROOT, **kw)


def export_mission(vehicle: str, out: Path) -> CliResult:
    """``auvmission export`` of the test dive for ``vehicle`` to ``out``."""
    res = cli("export", SAMPLE, "--vehicle", vehicle, *EXPORT_OPTIONS, "-o", out)
    assert res.returncode == 0, res
    return res


def predict(mission: Path, vehicle: str, out_json: Path) -> dict:
    """The validator's totals for ``mission`` (``validate --json``): its prediction."""
    res = cli("validate", mission, "--bathy", SAMPLE, "--vehicle", vehicle, "--json", out_json)
    assert res.returncode == 0, res
    return json.loads(out_json.read_text())["totals"]


def load_items(path: Path) -> list:
    """The mission's items with pymavlink's own reader (item 0 the home)."""
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    return [loader.wp(i) for i in range(loader.count())]


def is_nav(command: int) -> bool:
    e = mavutil.mavlink.enums["MAV_CMD"].get(command)
    return e is not None and e.name.startswith("MAV_CMD_NAV_")
