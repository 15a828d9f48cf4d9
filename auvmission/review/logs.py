"""Flown-dive logs, read into one :class:`FlownDive`: ArduPilot telemetry logs (``.tlog``),
ArduPilot dataflash logs (``.BIN``), both read with pymavlink, and navigation-log CSVs; any of
them may be gzipped (``.BIN.gz``, ``.tlog.gz``, ``.csv.gz``: decompressed, streamed, to a
temporary file that is removed after reading).

Clocks
------
Every time of a FlownDive is in seconds on the log's own clock:

* ``.tlog``: the autopilot's time since boot. Messages that carry ``time_boot_ms``
  (GLOBAL_POSITION_INT, ATTITUDE, SYSTEM_TIME) give it directly; any other message (HEARTBEAT,
  MISSION_ITEM_REACHED, STATUSTEXT, CAMERA_FEEDBACK, BATTERY_STATUS) gets it by interpolating its
  tlog timestamp (the 8-byte receive time before each message) between the nearest messages that
  carry it. The receive times themselves are not used as times: a simulation run faster than
  real time, or a link that buffers, would stretch them.
* ``.BIN``: ``TimeUS``, the autopilot's time since boot.
* CSV: the time column (see :func:`read_csv`).

What is read
------------
* positions: GLOBAL_POSITION_INT (tlog); POS, else GPS (dataflash); lat, lon in degrees and the
  depth in metres below the home (ArduSub keeps its home at the surface): ``-relative_alt``,
  ``-RelHomeAlt``. Positions without a fix (0, 0) are dropped.
* AUTO: the periods the vehicle was armed in its AUTO mode, from HEARTBEAT (tlog: custom mode
  through pymavlink's mode table of the vehicle type, the armed flag of ``base_mode``) or MODE and
  the EV arming events (dataflash: a log that starts armed, as one logged from arming, counts as
  armed until an EV disarm).
* mission progress: MISSION_ITEM_REACHED (tlog), the STATUSTEXT / MSG texts "Reached command
  #N" (reached) and "Mission: N ..." (started), CMD entries written as commands start and MISE
  (dataflash), MISSION_CURRENT (tlog, started).
* the mission the vehicle holds, where the log has it: MISSION_COUNT and the MISSION_ITEM_INT /
  MISSION_ITEM the vehicle sent in a download (tlog), the CMD list written when logging starts
  (dataflash: ``CNum`` 0 to ``CTot - 1``).
* images: CAMERA_FEEDBACK (tlog), CAM, else TRIG (dataflash): where and when each was taken.
* energy: BATTERY_STATUS ``current_consumed`` (mAh) and ``energy_consumed`` (hJ) of battery 0,
  else SYS_STATUS voltage and current integrated over time (tlog); BAT ``CurrTot`` (mAh) and
  ``EnrgTot`` (Wh) of instance 0, else CURR (dataflash).
"""

from __future__ import annotations

import contextlib
import csv as _csv
import gzip
import io
import math
import re
import shutil
import tempfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from ..core.errors import InputError
from ..core.geo import from_lonlat

ML = mavutil.mavlink
#: Kinds of log, as :attr:`FlownDive.kind` names them.
KINDS = ("tlog", "dataflash", "navlog")
#: A vehicle shallower than this (m) is at the surface (ArduSub's depth at the surface reads
#: 0.1-0.4 m in GLOBAL_POSITION_INT and POS).
SURFACE_M = 0.5
#: tlog messages read (the others are skipped).
TLOG_TYPES = ("HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYSTEM_TIME", "MISSION_ITEM_REACHED",
              "MISSION_CURRENT", "STATUSTEXT", "CAMERA_FEEDBACK", "BATTERY_STATUS", "SYS_STATUS",
              "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "HOME_POSITION")
#: dataflash messages read.
DATAFLASH_TYPES = ("MODE", "EV", "POS", "GPS", "CMD", "MISE", "MSG", "CAM", "TRIG", "BAT", "CURR")
#: dataflash EV ids of arming and disarming (AP_Logger LogEvent).
EV_ARMED, EV_DISARMED = 10, 11
#: The autopilot's texts of mission progress.
REACHED_TEXT = re.compile(r"^\s*Reached command #\s*(\d+)")
STARTED_TEXT = re.compile(r"^\s*Mission:\s*(\d+)\b")
#: CSV column names, first match wins (case-insensitive).
CSV_TIME = (("t_auto_s", 1.0), ("time_s", 1.0), ("t_s", 1.0), ("time", 1.0),
            ("time_boot_ms", 1e-3), ("time_usec", 1e-6))
CSV_LAT = ("lat", "latitude", "lat_deg")
CSV_LON = ("lon", "lng", "long", "longitude", "lon_deg")
CSV_DEPTH = (("depth_m", 1.0), ("depth", 1.0), ("relative_alt_m", -1.0))
CSV_ITEM = ("mission_current", "current_item", "item")
CSV_MODE = ("mode",)
CSV_ARMED = ("armed",)
#: The gzip magic, the dataflash message header, the MAVLink start bytes.
_GZIP = b"\x1f\x8b"
_DATAFLASH = b"\xa3\x95"
_MAVLINK = (0xFE, 0xFD)


@dataclass
class FlownDive:
    """One flown dive as its log tells it (every time in seconds on the log's clock, see the
    module notes)."""

    source: str
    kind: str  # one of KINDS
    clock: str  # what the times are
    t_s: np.ndarray  # position samples, increasing
    lat: np.ndarray
    lon: np.ndarray
    depth_m: np.ndarray  # below the surface (home), positive down
    #: per sample, the mission item being flown where the log says (a CSV's mission_current)
    item: np.ndarray | None = None
    #: [(start_s, end_s or None)]: the periods armed in AUTO (None: still at the log's end)
    auto: list = field(default_factory=list)
    #: [(t_s, item, how)] mission items the vehicle reported reached, in time order
    reached: list = field(default_factory=list)
    #: [(t_s, item, how)] mission items the vehicle reported starting
    started: list = field(default_factory=list)
    #: (n, 4): t_s, lat, lon, depth_m of every image the camera reported
    images: np.ndarray = field(default_factory=lambda: np.empty((0, 4)))
    #: whether the log can report images at all (a CSV cannot)
    has_camera_events: bool = True
    #: (n, 3): t_s, consumed mAh, consumed Wh (NaN where not known); None: no battery data
    battery: np.ndarray | None = None
    battery_source: str | None = None
    #: the mission the vehicle holds: {seq: (command, frame, lat, lon, z, param1)}; None: not in
    #: the log
    vehicle_mission: dict | None = None
    vehicle_mission_count: int | None = None
    home: tuple | None = None  # (lat, lon)
    texts: list = field(default_factory=list)  # [(t_s, severity or None, text)]
    firmware: str | None = None
    notes: list = field(default_factory=list)

    @property
    def auto_start_s(self) -> float | None:
        """The first switch into AUTO (armed), None when the log has none."""
        return float(self.auto[0][0]) if self.auto else None

    @property
    def end_s(self) -> float:
        """The last position sample's time."""
        return float(self.t_s[-1])

    def in_auto(self, t) -> np.ndarray:
        """Whether each time in ``t`` lies in a period armed in AUTO."""
        t = np.asarray(t, dtype=float)
        out = np.zeros(t.shape, dtype=bool)
        for a, b in self.auto:
            out |= (t >= a) & (t <= (math.inf if b is None else b))
        return out

    def xy(self, crs) -> np.ndarray:
        """The positions projected to ``crs``, (n, 2) (x = lon, y = lat for a geographic CRS)."""
        x, y = from_lonlat(crs, self.lon, self.lat)
        return np.column_stack([np.asarray(x, float), np.asarray(y, float)])


# ---------------------------------------------------------------------------- which log
def _stem_kind(name: str) -> str | None:
    low = name.lower()
    if low.endswith(".gz"):
        low = low[:-3]
    for ext, kind in ((".tlog", "tlog"), (".bin", "dataflash"), (".csv", "navlog")):
        if low.endswith(ext):
            return kind
    return None


def _sniff(head: bytes) -> str | None:
    """The kind of an uncompressed log from its first bytes."""
    if head[:2] == _DATAFLASH:
        return "dataflash"
    if _tlog_frames(head):
        return "tlog"
    try:
        text = head.decode("utf-8-sig")
    except UnicodeDecodeError:
        return None
    first = text.splitlines()[0].lower() if text.strip() else ""
    cols = [c.strip() for c in first.split(",")]
    if _column(cols, CSV_LAT) is not None and _column(cols, CSV_LON) is not None \
            and _column(cols, [n for n, _ in CSV_TIME]) is not None:
        return "navlog"
    return None


def _tlog_frames(head: bytes) -> bool:
    """Whether ``head`` starts as a telemetry log: an 8-byte timestamp before each MAVLink
    packet, the packets' lengths leading from one to the next (up to three, as far as ``head``
    holds them)."""
    at, seen = 0, 0
    while seen < 3 and at + 10 <= len(head):
        magic = head[at + 8]
        if magic not in _MAVLINK:
            return False
        n = head[at + 9]
        if magic == 0xFE:
            size = 6 + n + 2
        else:
            signed = bool(head[at + 10] & 0x01) if at + 10 < len(head) else False
            size = 10 + n + 2 + (13 if signed else 0)
        at += 8 + size
        seen += 1
    return seen > 0


def _head(path: Path, n: int = 4096) -> bytes:
    with open(path, "rb") as fh:
        raw = fh.read(n)
    if raw[:2] == _GZIP:
        try:
            with gzip.open(path, "rb") as fh:
                return fh.read(n)
        except (OSError, EOFError, zlib.error) as exc:
            raise InputError(f"{path}: a damaged gzip file ({exc}); give the log as written, "
                             "or gunzip it and check it") from None
    return raw


def log_kind(path) -> str | None:
    """The kind of flight log ``path`` is (one of :data:`KINDS`) from its name and first bytes;
    None when it is none of them (a mission file, a plan, a plain lat/lon CSV)."""
    p = Path(path)
    if not p.is_file():
        return None
    try:
        kind = _sniff(_head(p))
    except (InputError, OSError):
        return None
    return kind


def is_flight_log(path) -> bool:
    """Whether ``path`` is a flight log :func:`read_log` reads: a telemetry log, a dataflash log
    or a navigation-log CSV (a time column besides lat and lon), gzipped or not."""
    return log_kind(path) is not None


@contextlib.contextmanager
def _plain_file(p: Path, kind: str):
    """The log as an uncompressed file with the extension pymavlink opens it by (a gzipped log
    is streamed to a temporary file, removed afterwards)."""
    with open(p, "rb") as fh:
        gz = fh.read(2) == _GZIP
    if not gz:
        yield p
        return
    ext = {"tlog": ".tlog", "dataflash": ".BIN", "navlog": ".csv"}[kind]
    with tempfile.TemporaryDirectory(prefix="auvmission-log-") as tmp:
        out = Path(tmp) / ("log" + ext)
        try:
            with gzip.open(p, "rb") as src, open(out, "wb") as dst:
                shutil.copyfileobj(src, dst, 1 << 20)
        except (OSError, EOFError, zlib.error) as exc:
            raise InputError(f"{p}: a damaged gzip file ({exc}); give the log as written") \
                from None
        yield out


def read_log(path) -> FlownDive:
    """Read a flight log (the kind from its content, the name where the content allows either;
    see the module notes). InputError, naming the file, for anything that is not one."""
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such log file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder; give a log file (.tlog, .BIN, .BIN.gz or a "
                         "navigation-log CSV)")
    if p.stat().st_size == 0:
        raise InputError(f"{p}: the file is empty; give the flight log")
    named = _stem_kind(p.name)
    found = _sniff(_head(p))
    if found is None:
        what = {"tlog": "a MAVLink telemetry log (no MAVLink message at its start)",
                "dataflash": "an ArduPilot dataflash log (no dataflash header at its start)",
                "navlog": "a navigation-log CSV (its header names no time, lat and lon columns)",
                None: "a flight log"}[named]
        raise InputError(f"{p}: not {what}; give a .tlog, a .BIN (or .BIN.gz) or a "
                         "navigation-log CSV with time_s, lat, lon and depth_m columns")
    with _plain_file(p, found) as plain:
        if found == "tlog":
            dive = read_tlog(plain, source=str(p))
        elif found == "dataflash":
            dive = read_dataflash(plain, source=str(p))
        else:
            dive = read_csv(plain, source=str(p))
    return dive


# ---------------------------------------------------------------------------- helpers
def _auto_number(mav_type) -> int | None:
    mapping = mavutil.mode_mapping_bynumber(mav_type) if mav_type is not None else None
    for num, name in (mapping or {}).items():
        if name == "AUTO":
            return int(num)
    return None


def _periods(states) -> list:
    """``states``: [(t, in_auto_and_armed)] in time order -> [(start, end or None)]."""
    out, start = [], None
    for t, on in states:
        if on and start is None:
            start = t
        elif not on and start is not None:
            out.append((start, t))
            start = None
    if start is not None:
        out.append((start, None))
    return out


def _progress_from_texts(texts) -> tuple[list, list]:
    reached, started = [], []
    for t, _, text in texts:
        m = REACHED_TEXT.match(text)
        if m:
            reached.append((t, int(m.group(1)), "text"))
            continue
        m = STARTED_TEXT.match(text)
        if m:
            started.append((t, int(m.group(1)), "text"))
    return reached, started


def _finish(dive: FlownDive) -> FlownDive:
    """Sort the samples by time, drop positions without a fix, check that something is left."""
    t = np.asarray(dive.t_s, dtype=float)
    ok = np.isfinite(t) & np.isfinite(dive.lat) & np.isfinite(dive.lon) & np.isfinite(dive.depth_m)
    ok &= ~((np.abs(dive.lat) < 1e-9) & (np.abs(dive.lon) < 1e-9))
    if not ok.any():
        what = {"tlog": "GLOBAL_POSITION_INT", "dataflash": "POS or GPS"}.get(dive.kind, "row")
        raise InputError(f"{dive.source}: the log holds no position (no {what} with a fix); "
                         "give the log of the dive")
    order = np.argsort(t[ok], kind="stable")
    dive.t_s = t[ok][order]
    dive.lat = np.asarray(dive.lat, float)[ok][order]
    dive.lon = np.asarray(dive.lon, float)[ok][order]
    dive.depth_m = np.asarray(dive.depth_m, float)[ok][order]
    if dive.item is not None:
        dive.item = np.asarray(dive.item)[ok][order]
    dive.reached.sort(key=lambda r: r[0])
    dive.started.sort(key=lambda r: r[0])
    if len(dive.images):
        dive.images = dive.images[np.argsort(dive.images[:, 0], kind="stable")]
    return dive


# ---------------------------------------------------------------------------- tlog
def read_tlog(path, source: str | None = None) -> FlownDive:
    """An ArduPilot telemetry log (pymavlink's ``mavlink_connection``; see the module notes)."""
    source = source or str(path)
    try:
        conn = mavutil.mavlink_connection(str(path), dialect="ardupilotmega")
    except Exception as exc:  # pymavlink raises what its parser meets
        raise InputError(f"{source}: cannot open it as a MAVLink telemetry log ({exc})") from None
    rows = {k: [] for k in TLOG_TYPES}
    try:
        while True:
            try:
                msg = conn.recv_match(type=list(TLOG_TYPES))
            except Exception as exc:  # a truncated or damaged message pymavlink cannot decode
                raise InputError(f"{source}: a damaged telemetry log ({exc})") from None
            if msg is None:
                break
            rows[msg.get_type()].append((float(getattr(msg, "_timestamp", 0.0) or 0.0),
                                         msg.get_srcSystem(), msg))
    finally:
        with contextlib.suppress(Exception):
            conn.close()
    n = sum(len(v) for v in rows.values())
    if n == 0:
        raise InputError(f"{source}: no MAVLink message read; not a telemetry log (.tlog), or "
                         "written in a dialect pymavlink does not know")

    # the vehicle: the system whose heartbeats name an autopilot (not a ground station)
    beats = [(ts, s, m) for ts, s, m in rows["HEARTBEAT"]
             if m.autopilot != ML.MAV_AUTOPILOT_INVALID and m.type != ML.MAV_TYPE_GCS]
    if beats:
        ids = [s for _, s, _ in beats]
    else:
        ids = [s for _, s, _ in rows["GLOBAL_POSITION_INT"]]
    if not ids:
        raise InputError(f"{source}: no vehicle heartbeat and no GLOBAL_POSITION_INT; the log "
                         "holds nothing of a dive")
    sysid = max(set(ids), key=ids.count)
    for k in rows:
        rows[k] = [(ts, m) for ts, s, m in rows[k] if s == sysid]

    # the clock: time_boot_ms where a message carries it, interpolated in between
    anchors = sorted((ts, m.time_boot_ms / 1000.0) for k in ("GLOBAL_POSITION_INT", "ATTITUDE",
                                                             "SYSTEM_TIME")
                     for ts, m in rows[k])
    notes = []
    if anchors:
        a_ts = np.maximum.accumulate(np.array([a for a, _ in anchors]))
        a_tb = np.maximum.accumulate(np.array([b for _, b in anchors]))

        def boot(ts):
            return float(np.interp(ts, a_ts, a_tb))
        clock = "seconds since the autopilot's boot (time_boot_ms)"
    else:
        t0 = min(ts for k in rows for ts, _ in rows[k])

        def boot(ts):
            return float(ts - t0)
        clock = "seconds since the log's first message (its receive times)"
        notes.append("no message with time_boot_ms: times are the log's receive times")

    pos = rows["GLOBAL_POSITION_INT"]
    dive = FlownDive(
        source=source, kind="tlog", clock=clock,
        t_s=np.array([m.time_boot_ms / 1000.0 for _, m in pos], dtype=float),
        lat=np.array([m.lat / 1e7 for _, m in pos], dtype=float),
        lon=np.array([m.lon / 1e7 for _, m in pos], dtype=float),
        depth_m=np.array([-m.relative_alt / 1000.0 for _, m in pos], dtype=float),
        notes=notes)

    # AUTO, armed
    states = []
    for ts, m in rows["HEARTBEAT"]:
        if m.autopilot == ML.MAV_AUTOPILOT_INVALID or m.type == ML.MAV_TYPE_GCS:
            continue
        auto = _auto_number(m.type)
        is_auto = (m.custom_mode == auto) if auto is not None else \
            bool(m.base_mode & ML.MAV_MODE_FLAG_AUTO_ENABLED)
        armed = bool(m.base_mode & ML.MAV_MODE_FLAG_SAFETY_ARMED)
        states.append((boot(ts), is_auto and armed))
    dive.auto = _periods(states)

    dive.texts = [(boot(ts), int(m.severity), str(m.text).rstrip("\x00"))
                  for ts, m in rows["STATUSTEXT"]]
    reached, started = _progress_from_texts(dive.texts)
    dive.reached = [(boot(ts), int(m.seq), "MISSION_ITEM_REACHED")
                    for ts, m in rows["MISSION_ITEM_REACHED"]] + reached
    current, last = [], None
    for ts, m in rows["MISSION_CURRENT"]:
        if m.seq != last:
            current.append((boot(ts), int(m.seq), "MISSION_CURRENT"))
            last = m.seq
    dive.started = started + current

    # images, unique by camera and image number (a message relayed twice counts once)
    seen, imgs = set(), []
    for ts, m in rows["CAMERA_FEEDBACK"]:
        key = (int(m.cam_idx), int(m.img_idx))
        if key in seen:
            continue
        seen.add(key)
        imgs.append((boot(ts), m.lat / 1e7, m.lng / 1e7, -float(m.alt_rel)))
    dive.images = np.array(imgs, dtype=float).reshape(-1, 4)

    # energy
    bat = [(boot(ts), m) for ts, m in rows["BATTERY_STATUS"] if int(m.id) == 0]
    if bat:
        mah = np.array([m.current_consumed if m.current_consumed >= 0 else np.nan for _, m in bat],
                       dtype=float)
        wh = np.array([m.energy_consumed / 36.0 if m.energy_consumed >= 0 else np.nan
                       for _, m in bat], dtype=float)  # hJ -> Wh
        dive.battery = np.column_stack([[t for t, _ in bat], mah, wh])
        dive.battery_source = "BATTERY_STATUS current_consumed and energy_consumed (battery 0)"
    else:
        sys_rows = [(boot(ts), m.voltage_battery / 1000.0, m.current_battery / 100.0)
                    for ts, m in rows["SYS_STATUS"]
                    if m.current_battery >= 0 and m.voltage_battery not in (0, 65535)]
        if len(sys_rows) > 1:
            dive.battery = _integrated(np.array(sys_rows, dtype=float))
            dive.battery_source = "SYS_STATUS voltage x current, integrated over time"

    # the mission the vehicle holds (a download in the log)
    counts = [(ts, m) for ts, m in rows["MISSION_COUNT"] if getattr(m, "mission_type", 0) == 0]
    items = {}
    for k, scale in (("MISSION_ITEM", 1.0), ("MISSION_ITEM_INT", 1e-7)):
        for ts, m in rows[k]:
            if getattr(m, "mission_type", 0) != 0:
                continue
            items[int(m.seq)] = (int(m.command), int(m.frame), m.x * scale, m.y * scale,
                                 float(m.z), float(m.param1))
    if items:
        dive.vehicle_mission = items
        dive.vehicle_mission_count = int(counts[-1][1].count) if counts else None
    homes = rows["HOME_POSITION"]
    if homes:
        dive.home = (homes[-1][1].latitude / 1e7, homes[-1][1].longitude / 1e7)
    return _finish(dive)


def _integrated(vi: np.ndarray) -> np.ndarray:
    """(t, V, A) rows -> (t, consumed mAh, consumed Wh), trapezoids from the first row."""
    t, v, a = vi[:, 0], vi[:, 1], vi[:, 2]
    dt = np.diff(t)
    amp_s = np.concatenate([[0.0], np.cumsum(dt * (a[1:] + a[:-1]) / 2)])
    watt_s = np.concatenate([[0.0], np.cumsum(dt * (v[1:] * a[1:] + v[:-1] * a[:-1]) / 2)])
    return np.column_stack([t, amp_s / 3.6, watt_s / 3600.0])


# ---------------------------------------------------------------------------- dataflash
def _open_dataflash(path: Path):
    if path.suffix.lower() == ".bin":
        return mavutil.mavlink_connection(str(path))
    from pymavlink.DFReader import DFReader_binary  # a dataflash log under another name

    return DFReader_binary(str(path))


def read_dataflash(path, source: str | None = None) -> FlownDive:
    """An ArduPilot dataflash log (pymavlink's ``mavlink_connection`` on a ``.BIN``; see the
    module notes)."""
    source = source or str(path)
    p = Path(path)
    try:
        conn = _open_dataflash(p)
    except Exception as exc:  # pymavlink's reader raises what it meets in a damaged file
        raise InputError(f"{source}: cannot read it as an ArduPilot dataflash log ({exc})") \
            from None
    rows = {k: [] for k in DATAFLASH_TYPES}
    firmware = None
    try:
        while True:
            try:
                msg = conn.recv_match(type=list(DATAFLASH_TYPES))
            except Exception as exc:  # a message cut short or a damaged format table
                raise InputError(f"{source}: a damaged dataflash log ({exc})") from None
            if msg is None:
                break
            k = msg.get_type()
            if k == "MSG" and firmware is None and str(msg.Message).startswith("Ardu"):
                firmware = str(msg.Message)
            rows[k].append(msg)
        mav_type = getattr(conn, "mav_type", None)
    finally:
        with contextlib.suppress(Exception):
            conn.close()
    if not any(rows.values()):
        raise InputError(f"{source}: no dataflash message read; not an ArduPilot dataflash log")

    def t(m):
        return m.TimeUS / 1e6

    notes = []
    if rows["POS"]:
        pos = rows["POS"]
        if all(hasattr(m, "RelHomeAlt") for m in pos[:1]):
            depth = [-m.RelHomeAlt for m in pos]
        else:
            home_alt = _home_alt(rows["CMD"])
            depth = [home_alt - m.Alt for m in pos]
            notes.append("POS has no RelHomeAlt: depth from its altitude below the home's")
        lat = [m.Lat for m in pos]
        lon = [m.Lng for m in pos]
        ts = [t(m) for m in pos]
    else:
        gps = [m for m in rows["GPS"] if getattr(m, "I", 0) == 0 and m.Status >= 3]
        home_alt = _home_alt(rows["CMD"])
        ts = [t(m) for m in gps]
        lat = [m.Lat for m in gps]
        lon = [m.Lng for m in gps]
        depth = [home_alt - m.Alt for m in gps]
        notes.append("no POS messages: positions from GPS, depth from its altitude below the home")
    dive = FlownDive(source=source, kind="dataflash",
                     clock="seconds since the autopilot's boot (TimeUS)",
                     t_s=np.array(ts, float), lat=np.array(lat, float),
                     lon=np.array(lon, float), depth_m=np.array(depth, float), notes=notes,
                     firmware=firmware)

    # AUTO, armed: MODE changes and EV arming events in time order
    auto = _auto_number(mav_type)
    events = sorted([(t(m), "mode", int(m.ModeNum if hasattr(m, "ModeNum") else m.Mode))
                     for m in rows["MODE"]]
                    + [(t(m), "ev", int(m.Id)) for m in rows["EV"]
                       if int(m.Id) in (EV_ARMED, EV_DISARMED)], key=lambda e: e[0])
    # a log written from arming starts armed; one that logs its arming starts disarmed
    arms = [v for _, what, v in events if what == "ev"]
    armed, mode, states = not (arms and arms[0] == EV_ARMED), None, []
    for when, what, value in events:
        if what == "ev":
            armed = value == EV_ARMED
        else:
            mode = value
        states.append((when, armed and auto is not None and mode == auto))
    dive.auto = _periods(states)

    dive.texts = [(t(m), None, str(m.Message)) for m in rows["MSG"]]
    reached, started = _progress_from_texts(dive.texts)
    dive.reached = reached
    listing, executed, expect = {}, [], None
    count = None
    for m in rows["CMD"]:
        num, tot = int(m.CNum), int(m.CTot)
        if num == 0 or (expect is not None and num == expect):
            if num == 0:
                listing, count = {}, tot
            listing[num] = (int(m.CId), int(getattr(m, "Frame", 0)), float(m.Lat), float(m.Lng),
                            float(m.Alt), float(m.Prm1))
            expect = num + 1 if num + 1 < tot else None
            continue
        expect = None
        executed.append((t(m), num, "CMD"))
    executed += [(t(m), int(m.CNum), "MISE") for m in rows["MISE"]]
    dive.started = started + executed
    if listing:
        dive.vehicle_mission = listing
        dive.vehicle_mission_count = count

    cams = rows["CAM"] or rows["TRIG"]
    if cams:
        dive.images = np.array([(t(m), m.Lat, m.Lng, -float(getattr(m, "RelAlt", np.nan)))
                                for m in cams], dtype=float).reshape(-1, 4)
    bat = [m for m in rows["BAT"] if int(getattr(m, "Instance", getattr(m, "Inst", 0))) == 0] \
        or rows["CURR"]
    if bat:
        dive.battery = np.array([(t(m), float(getattr(m, "CurrTot", np.nan)),
                                  float(getattr(m, "EnrgTot", np.nan))) for m in bat], dtype=float)
        dive.battery_source = ("BAT CurrTot and EnrgTot (instance 0)" if rows["BAT"] else
                               "CURR CurrTot and EnrgTot")
    if 0 in (dive.vehicle_mission or {}):
        home = dive.vehicle_mission[0]
        dive.home = (home[2], home[3])
    return _finish(dive)


def _home_alt(cmds) -> float:
    for m in cmds:
        if int(m.CNum) == 0:
            return float(m.Alt)
    return 0.0


# ---------------------------------------------------------------------------- CSV
def _column(names, wanted):
    low = [str(n).strip().lower() for n in names]
    for w in wanted:
        if w in low:
            return low.index(w)
    return None


def read_csv(path, source: str | None = None) -> FlownDive:
    """A navigation-log CSV: one header row, then one position per row.

    Columns (any order, names case-insensitive, unknown columns ignored):

    * a time: ``t_auto_s`` (seconds since the AUTO start; AUTO then starts at 0), ``time_s``
      (``t_s``, ``time``: seconds from any origin), ``time_boot_ms`` or ``time_usec``; the first
      of these the header has is used;
    * ``lat`` and ``lon`` (``latitude``, ``longitude``, ``lng``): WGS 84 degrees;
    * ``depth_m`` (``depth``; metres below the surface, positive down), or ``relative_alt_m``
      (metres above the home at the surface: the depth negated);
    * optional: ``mission_current`` (the mission item being flown), ``mode`` (rows in ``AUTO``
      are the mission; without it every row is), ``armed`` (1/0, true/false).

    The flight harness's ``track.csv`` (``time_boot_ms, t_auto_s, lat, lon, relative_alt_m,
    depth_m, alt_msl_m, mission_current, mode, armed``) is one. A CSV has no camera events.
    """
    source = source or str(path)
    try:
        text = Path(path).read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{source}: not UTF-8 text (byte {exc.start}); expected a "
                         "navigation-log CSV") from None
    rows = [r for r in _csv.reader(io.StringIO(text)) if any(c.strip() for c in r)]
    if len(rows) < 2:
        raise InputError(f"{source}: no rows under the header; give the navigation log")
    head = rows[0]
    ti = next(((i, s, n) for n, s in CSV_TIME
               for i in [_column(head, (n,))] if i is not None), None)
    la, lo = _column(head, CSV_LAT), _column(head, CSV_LON)
    di = next(((i, s) for n, s in CSV_DEPTH for i in [_column(head, (n,))] if i is not None), None)
    missing = [what for what, c in (("a time (time_s, t_auto_s or time_boot_ms)", ti),
                                    ("lat", la), ("lon", lo),
                                    ("depth_m (or relative_alt_m)", di)) if c is None]
    if missing:
        raise InputError(f"{source}: the header {','.join(head)[:80]!r} has no "
                         f"{', '.join(missing)} column; a navigation log needs time_s, lat, lon "
                         "and depth_m")
    ii, mi, ai = _column(head, CSV_ITEM), _column(head, CSV_MODE), _column(head, CSV_ARMED)
    t, lat, lon, depth, item, on = [], [], [], [], [], []
    for n, r in enumerate(rows[1:], start=2):
        try:
            tv = float(r[ti[0]]) * ti[1]
            a, b = float(r[la]), float(r[lo])
            d = float(r[di[0]]) * di[1]
            it = int(float(r[ii])) if ii is not None and r[ii].strip() else -1
        except (IndexError, ValueError):
            raise InputError(f"{source}, line {n}: {','.join(r)[:60]!r}: the time, lat, lon and "
                             "depth must be numbers") from None
        if not all(math.isfinite(v) for v in (tv, a, b, d)):
            raise InputError(f"{source}, line {n}: a time, position or depth that is not finite")
        if not (abs(a) <= 90 and abs(b) <= 180):
            raise InputError(f"{source}, line {n}: lat {a:g}, lon {b:g} are not degrees")
        mode_ok = True if mi is None or mi >= len(r) else r[mi].strip().upper() == "AUTO"
        armed_ok = True if ai is None or ai >= len(r) else \
            r[ai].strip().lower() in ("1", "true", "yes", "1.0")
        for column, value in ((t, tv), (lat, a), (lon, b), (depth, d), (item, it),
                              (on, mode_ok and armed_ok)):
            column.append(value)
    name = ti[2]
    dive = FlownDive(source=source, kind="navlog", clock=f"the CSV's {name} column, in seconds",
                     t_s=np.array(t), lat=np.array(lat), lon=np.array(lon), depth_m=np.array(depth),
                     item=np.array(item) if ii is not None else None, has_camera_events=False)
    order = np.argsort(dive.t_s, kind="stable")
    states = [(dive.t_s[k], on[k]) for k in order]
    dive.auto = _periods(states)
    if name == "t_auto_s" and dive.auto:
        dive.auto[0] = (0.0, dive.auto[0][1])  # the column's origin is the AUTO start
    return _finish(dive)


# ---------------------------------------------------------------------------- the track
def flown_track(log_path, crs) -> np.ndarray:
    """The flown survey track of a flight log (:func:`read_log`), projected to ``crs``: (n, 2)
    x, y (lon, lat for a geographic CRS such as ``"EPSG:4326"``), in time order.

    The track is the positions while armed in AUTO (every position of a log never in AUTO: a
    dive flown by hand; of a CSV without mode columns) and under water (deeper than
    :data:`SURFACE_M`): what the vehicle flew of its mission, the dive in place and the
    surfacing included, without the time at the surface before and after. InputError when no
    such position is left."""
    dive = read_log(log_path)
    keep = dive.depth_m > SURFACE_M
    if dive.auto:
        keep &= dive.in_auto(dive.t_s)
    if not keep.any():
        raise InputError(f"{log_path}: no position under water "
                         f"{'in AUTO ' if dive.auto else ''}in the log; give the log of a dive")
    x, y = from_lonlat(crs, dive.lon[keep], dive.lat[keep])
    return np.column_stack([np.asarray(x, float), np.asarray(y, float)])
