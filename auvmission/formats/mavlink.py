"""MAVLink missions for ArduSub: QGC WPL 110 text (``.waypoints``) and QGroundControl ``.plan`` JSON.

Items (``../shared/FORMATS.md``), all built from pymavlink's enums:
- home (line 0 of ``.waypoints``, ``plannedHomePosition`` of ``.plan``) = the mission's start, at
  the surface (frame ``MAV_FRAME_GLOBAL``, z 0); ``current`` is 1 there only.
- ``MAV_CMD_DO_CHANGE_SPEED`` (param1 1, param2 speed, param3 -1) right after the first
  ``NAV_WAYPOINT`` (ArduSub 4.1.2 ignores it before that one) and wherever the speed changes.
  ArduPilot's mission engine (``AP_Mission::advance_current_nav_cmd``) runs the DO items between
  two NAV items when the first of the two is reached, just before it starts the second: a change
  written before waypoint k sets the speed of the leg to k. The leg to the first waypoint keeps
  the speed the vehicle starts the mission with (its ``WPNAV_SPEED``), which no item can set.
- depth legs: ``MAV_CMD_NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL_RELATIVE_ALT`` with z = -depth;
  altitude legs: frame ``MAV_FRAME_GLOBAL_TERRAIN_ALT`` with z = +altitude, only for a vehicle
  whose profile has ``terrain_frame``; param2 is the acceptance radius (the waypoint tolerance).
- the imaging payload, only where the autopilot's camera library triggers it (``[payload]
  camera_control = "autopilot"``, ``mavlink_command = "DO_SET_CAM_TRIGG_DIST"``):
  ``MAV_CMD_DO_SET_CAM_TRIGG_DIST`` in frame 3 after the waypoint where a run of imaged legs
  starts (param1 the trigger spacing in whole metres, as the camera library reads it; param3 1:
  an image at once) and with distance 0 after the one where it ends. A camera on its own timer,
  or none, gets no command: the official ArduSub 4.1 build has no camera library and would log
  the command and do nothing.
- surfacing (the end, or any surface waypoint): ``MAV_CMD_NAV_LAND``. No z = 0 waypoint, no
  command ArduSub rejects (RTL, CONDITION_*), no ``_INT`` frames.
- coordinates with 9 decimals, other numbers with 6.
- a ``.plan`` carries the dive's ends where QGroundControl keeps them: the launch is
  ``plannedHomePosition`` (the start), the recovery point its one rally point
  (``rallyPoints.points``, [lat, lon, 0]), read back by :func:`plan_recovery_point` for the
  validator. The recovery radius has no place in the file. A ``.waypoints`` holds the launch
  as its home and no recovery point.

Readers accept QGroundControl, MAVProxy and pymavlink files (6 decimals, ``#`` comment lines
that pymavlink writes; QGroundControl's frame 2 on DO_ commands). The home is the start; ``NAV_LOITER_*`` are read as waypoints (their hold
is not part of a Mission), ``NAV_TAKEOFF``, ``NAV_DELAY`` and ``DO_SET_SERVO`` are skipped; a
commanded speed applies from that item on (NaN before the first; the leg to the first waypoint,
which flies at the vehicle's own speed, is given the speed commanded right after it). Kinds are not
stored: the first waypoint is the transit (the descent), the rest survey legs, a final
``NAV_LAND`` the end; in a file with camera commands the legs flown before the camera first
starts and after it last stops are transits, and each leg is imaged where the trigger distance in
force is above 0. Errors
name the line (``.waypoints``) or the item (``.plan``).

Format rules (:func:`lint_waypoints`, :func:`lint_plan`): what QGroundControl or ArduSub refuses
(RTL and CONDITION_* commands, _INT frames, blank or comment lines), skips (NAV_TAKEOFF, a speed
change before the first waypoint) or flies otherwise (z = 0 underwater, a camera command the
vehicle's camera does not run, a trigger distance that is not whole metres).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from ..core.errors import MissionFormatError
from ..motion.field import plan_geofence_field, qgc_geofence
from ..mission.findings import WARNING, Finding
from ..mission.model import Mission
from ..vehicle.payload import firmware_trigger_distance_m, leg_imaging, trigger_spacing_m
from ._common import (Format, check_lat_lon, fail, format_finding, json_float, load_json, short,
                      stem)

ML = mavutil.mavlink
CMD_WAYPOINT = ML.MAV_CMD_NAV_WAYPOINT
CMD_LAND = ML.MAV_CMD_NAV_LAND
CMD_SPEED = ML.MAV_CMD_DO_CHANGE_SPEED
CMD_CAM_TRIGG_DIST = ML.MAV_CMD_DO_SET_CAM_TRIGG_DIST
CMD_LOITERS = (ML.MAV_CMD_NAV_LOITER_UNLIM, ML.MAV_CMD_NAV_LOITER_TURNS, ML.MAV_CMD_NAV_LOITER_TIME)
CMD_SKIPPED = (ML.MAV_CMD_NAV_TAKEOFF, ML.MAV_CMD_NAV_DELAY, ML.MAV_CMD_DO_SET_SERVO)
CMD_REJECTED = (ML.MAV_CMD_NAV_RETURN_TO_LAUNCH, ML.MAV_CMD_CONDITION_YAW,
                ML.MAV_CMD_CONDITION_DELAY, ML.MAV_CMD_CONDITION_DISTANCE)
FRAME_GLOBAL = ML.MAV_FRAME_GLOBAL
FRAME_RELATIVE = ML.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_TERRAIN = ML.MAV_FRAME_GLOBAL_TERRAIN_ALT
FRAMES = (FRAME_GLOBAL, FRAME_RELATIVE, FRAME_TERRAIN)
FRAME_GLOBAL_INT = ML.MAV_FRAME_GLOBAL_INT
FRAME_RELATIVE_INT = ML.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
FRAME_MISSION = ML.MAV_FRAME_MISSION  # QGroundControl's frame for DO_ commands; read, never written
FIRMWARE_ARDUPILOT = ML.MAV_AUTOPILOT_ARDUPILOTMEGA
VEHICLE_SUBMARINE = ML.MAV_TYPE_SUBMARINE
HEADER = "QGC WPL 110"


def _cmd_name(cmd: int) -> str:
    e = ML.enums["MAV_CMD"].get(cmd)
    return e.name.replace("MAV_CMD_", "") if e is not None else str(cmd)


def _frame_name(frame: int) -> str:
    e = ML.enums["MAV_FRAME"].get(frame)
    return e.name if e is not None else str(frame)


# ---------------------------------------------------------------------- writing
def mission_items(mission: Mission, vehicle=None):
    """``(home, items)``: home = (lat, lon, alt); items = [(frame, command, [7 params])]."""
    wps = mission.waypoints
    if not wps:
        raise MissionFormatError("the mission has no waypoints; nothing to write")
    first = 1 if wps[0].kind == "start" else 0
    if first >= len(wps):
        raise MissionFormatError("the mission has only a start; nothing for the vehicle to fly")
    home = (wps[0].lat, wps[0].lon, 0.0)
    items = []
    speed = None
    pending = None  # the first speed change: ArduSub ignores it before the first NAV_WAYPOINT
    camera = _camera_items(mission, vehicle)
    for i in range(first, len(wps)):
        w = wps[i]
        if w.speed_m_s is None or not math.isfinite(w.speed_m_s) or w.speed_m_s <= 0:
            raise MissionFormatError(f"waypoint {i} has no valid speed ({w.speed_m_s}); set it first")
        if speed is None or abs(w.speed_m_s - speed) > 1e-9:
            change = (FRAME_RELATIVE, CMD_SPEED, [1.0, float(w.speed_m_s), -1.0, 0.0, 0.0, 0.0, 0.0])
            if any(c == CMD_WAYPOINT for _, c, _ in items):
                items.append(change)
            else:
                pending = change
            speed = w.speed_m_s
        if w.mode == "surface":
            items.append((FRAME_RELATIVE, CMD_LAND, [0.0, 0.0, 0.0, 0.0, w.lat, w.lon, 0.0]))
            continue
        tol = float(w.tolerance_m) if w.tolerance_m is not None and math.isfinite(w.tolerance_m) else 0.0
        if w.mode == "altitude":
            if vehicle is not None and not getattr(vehicle, "terrain_frame", False):
                raise MissionFormatError(
                    f"waypoint {i} is an altitude leg but vehicle {vehicle.name} has no MAVLink "
                    "terrain frame (10); plan it in depth mode")
            if not w.altitude_m > 0:
                raise MissionFormatError(f"waypoint {i}: altitude {w.altitude_m} m is not positive")
            items.append((FRAME_TERRAIN, CMD_WAYPOINT, [0.0, tol, 0.0, 0.0, w.lat, w.lon, float(w.altitude_m)]))
        else:
            if not w.depth_m > 0:
                raise MissionFormatError(
                    f"waypoint {i}: depth {w.depth_m} m is not below the surface; ArduSub reads "
                    "z = 0 as 'keep depth' or 'surface': surface explicitly instead")
            items.append((FRAME_RELATIVE, CMD_WAYPOINT, [0.0, tol, 0.0, 0.0, w.lat, w.lon, -float(w.depth_m)]))
        if pending is not None and items[-1][1] == CMD_WAYPOINT:
            items.append(pending)
            pending = None
        items.extend(camera.get(i, ()))
    if pending is not None:  # no NAV_WAYPOINT at all: nothing would apply it later either
        items.insert(0, pending)
    return home, items


def _camera_items(mission: Mission, vehicle) -> dict:
    """``{waypoint: items}``: DO_SET_CAM_TRIGG_DIST at the trigger spacing (whole metres;
    param3 1: one image at once) after the waypoint that starts a run of imaged legs, distance 0
    after the one that ends it; only for a vehicle whose autopilot's camera library triggers
    the camera with that command."""
    payload = getattr(vehicle, "payload", None) if vehicle is not None else None
    if payload is None or payload.camera_control != "autopilot" \
            or payload.mavlink_command != "DO_SET_CAM_TRIGG_DIST":
        return {}
    img = list(leg_imaging(mission, vehicle)) + [False]
    d = trigger_spacing_m(payload, vehicle)
    out = {}
    for i in range(len(mission.waypoints)):
        if img[i + 1] and not img[i]:
            out[i] = [(FRAME_RELATIVE, CMD_CAM_TRIGG_DIST, [d, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])]
        elif img[i] and not img[i + 1]:
            out[i] = [(FRAME_RELATIVE, CMD_CAM_TRIGG_DIST, [0.0] * 7)]
    return out


def _line(seq, current, frame, command, params):
    p = [f"{float(v):.6f}" for v in params[:4]]
    lat, lon, z = params[4], params[5], params[6]
    fields = [str(seq), str(current), str(frame), str(command), *p, f"{lat:.9f}", f"{lon:.9f}",
              f"{float(z):.6f}", "1"]
    return "\t".join(fields)


def write_waypoints(mission: Mission, vehicle=None) -> str:
    home, items = mission_items(mission, vehicle)
    return waypoints_text(home, items)


def waypoints_text(home, items, home_frame=FRAME_GLOBAL) -> str:
    """QGC WPL 110 text of ``home`` (lat, lon, alt) and ``items`` [(frame, command, [7 params])]
    (a mission's, or the items a vehicle holds)."""
    lines = [HEADER, _line(0, 1, home_frame, CMD_WAYPOINT, [0, 0, 0, 0, home[0], home[1], home[2]])]
    for seq, (frame, cmd, params) in enumerate(items, start=1):
        lines.append(_line(seq, 0, frame, cmd, params))
    return "\n".join(lines) + "\n"


def write_plan(mission: Mission, vehicle=None, field=None, recover=None) -> str:
    """QGroundControl .plan JSON of ``mission``; with ``field`` (a
    :class:`~auvmission.motion.field.FieldGeometry`) its geofence holds the operating area and the
    no-go zones (:func:`~auvmission.motion.field.qgc_geofence`); with ``recover`` (lat, lon in
    degrees) its one rally point is the recovery point (:func:`plan_recovery_point`)."""
    home, items = mission_items(mission, vehicle)
    rally = None if recover is None else [[round(float(recover[0]), 9),
                                           round(float(recover[1]), 9), 0.0]]
    return plan_text(home, items, vehicle, fence=qgc_geofence(field), rally=rally)


def plan_recovery_point(path):
    """``(lat, lon, n)``: the recovery point a QGroundControl ``.plan`` carries as its one rally
    point (``rallyPoints.points``, [lat, lon, alt] each), and how many rally points it has;
    ``(None, None, n)`` unless it has exactly one (with several, which is the recovery is not
    written down anywhere, and none is guessed). MissionFormatError names a malformed point."""
    source = str(path)
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8-sig"))
    except (OSError, ValueError, RecursionError):
        return None, None, 0  # the mission reader reports an unreadable file
    rally = doc.get("rallyPoints") if isinstance(doc, dict) else None
    points = rally.get("points") if isinstance(rally, dict) else None
    if not isinstance(points, list) or len(points) != 1:
        return None, None, len(points) if isinstance(points, list) else 0
    p = points[0]
    if not (isinstance(p, list) and len(p) >= 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in p)):
        raise fail(source, "rallyPoints.points[0]", f"{str(p)[:40]!r} is not [lat, lon, alt]",
                   "fix or remove the rally point in QGroundControl")
    lat, lon = json_float(p[0]), json_float(p[1])
    check_lat_lon(lat, lon, source, "rallyPoints.points[0]")
    return lat, lon, 1


def plan_text(home, items, vehicle=None, fence=None, rally=None) -> str:
    """QGroundControl .plan JSON of ``home`` and ``items``, as :func:`waypoints_text`; ``fence``
    the ``geoFence`` object (default: an empty one), ``rally`` the rally points ([lat, lon,
    alt] each; default: none)."""
    speeds = [p[1] for f, c, p in items if c == CMD_SPEED]
    cruise = float(getattr(vehicle, "cruise_speed_m_s", 0.0) or (speeds[0] if speeds else 1.0))
    out_items = []
    for n, (frame, cmd, params) in enumerate(items, start=1):
        ps = [float(v) for v in params]
        ps[4], ps[5] = round(ps[4], 9), round(ps[5], 9)
        out_items.append({"autoContinue": True, "command": int(cmd), "doJumpId": n,
                          "frame": int(frame), "params": ps, "type": "SimpleItem"})
    doc = {
        "fileType": "Plan",
        "geoFence": qgc_geofence(None) if fence is None else fence,
        "groundStation": "auvmission",
        "mission": {
            "cruiseSpeed": cruise,
            "firmwareType": int(FIRMWARE_ARDUPILOT),
            "hoverSpeed": cruise,
            "items": out_items,
            "plannedHomePosition": [round(home[0], 9), round(home[1], 9), float(home[2])],
            "vehicleType": int(VEHICLE_SUBMARINE),
            "version": 2,
        },
        "rallyPoints": {"points": list(rally or []), "version": 2},
        "version": 1,
    }
    return json.dumps(doc, indent=4) + "\n"


# ---------------------------------------------------------------------- reading
def _mission_from_items(home, items, source, fmt, notes):
    """``home`` = (lat, lon, where); items = [(where, frame, command, params7)]."""
    records = []
    speed = math.nan
    tol = math.nan
    switches = []  # (index of the first record it applies to, trigger distance as written)
    # Items the vehicle would refuse are read leniently (noted and skipped, or read as ArduSub
    # newer firmware would) so the file can still be replayed; the validator's format rules
    # (formats.lint) report each of them as an error at its line.
    for seq, (where, frame, cmd, p) in enumerate(items, start=1):  # the vehicle's item numbers
        if cmd in CMD_REJECTED:
            notes.append(f"{where}: {_cmd_name(cmd)} is rejected by ArduSub; skipped")
            continue
        positional = cmd in (CMD_WAYPOINT, CMD_LAND) + CMD_LOITERS
        if frame not in FRAMES and (positional or frame != FRAME_MISSION):
            if frame in (FRAME_GLOBAL_INT, FRAME_RELATIVE_INT):
                notes.append(f"{where}: frame {frame} ({_frame_name(frame)}) is refused by ArduSub "
                             "4.0; read as its non-_INT twin")
                frame = FRAME_RELATIVE if frame == FRAME_RELATIVE_INT else FRAME_GLOBAL
            else:
                notes.append(f"{where}: frame {frame} ({_frame_name(frame)}) is not one ArduSub "
                             "takes; item skipped")
                continue
        if cmd == CMD_CAM_TRIGG_DIST:
            switches.append((len(records), float(p[0])))
            continue
        if cmd == CMD_SPEED:
            if p[0] != 1 or p[2] != -1 or not p[1] > 0:
                notes.append(f"{where}: DO_CHANGE_SPEED not in the form ArduSub accepts; skipped")
                continue
            speed = p[1]
            if len(records) == 1 and not math.isfinite(records[0]["speed_m_s"]):
                # the leg to the first waypoint flies at the vehicle's own speed (WPNAV_SPEED),
                # which the file does not hold: the first commanded speed stands in for it
                records[0]["speed_m_s"] = speed
            continue
        if cmd in CMD_SKIPPED:
            notes.append(f"{where}: {_cmd_name(cmd)} skipped")
            continue
        if not positional:
            notes.append(f"{where}: command {cmd} ({_cmd_name(cmd)}) is not one ArduSub flies in "
                         "AUTO; skipped")
            continue
        lat, lon, z = p[4], p[5], p[6]
        check_lat_lon(lat, lon, source, where)
        if cmd == CMD_LAND:
            records.append(dict(item=seq, lat=lat, lon=lon, mode="surface", depth_m=0.0, altitude_m=None,
                                speed_m_s=speed, tolerance_m=tol))
            continue
        if cmd == CMD_WAYPOINT and p[1] > 0:
            tol = p[1]
        if frame == FRAME_TERRAIN:
            if not z > 0:
                raise fail(source, where, f"terrain-frame altitude {z:g} m is not above the seabed")
            records.append(dict(item=seq, lat=lat, lon=lon, mode="altitude", depth_m=None, altitude_m=z,
                                speed_m_s=speed, tolerance_m=tol))
        else:
            if z >= 0:
                # z = 0: older ArduSub keeps the depth, newer surfaces; z > 0 is above the
                # surface. Replayed as a surfacing.
                notes.append(f"{where}: z = {z:g} on an underwater waypoint; replayed as the surface")
                records.append(dict(item=seq, lat=lat, lon=lon, mode="surface", depth_m=0.0, altitude_m=None,
                                    speed_m_s=speed, tolerance_m=tol))
                continue
            records.append(dict(item=seq, lat=lat, lon=lon, mode="depth", depth_m=-z, altitude_m=None,
                                speed_m_s=speed, tolerance_m=tol))
    if not records:
        raise fail(source, "", "no waypoints after the home position", "the file may be truncated")
    hlat, hlon, hwhere = home
    if hlat == 0 and hlon == 0:
        notes.append(f"{hwhere}: home at (0, 0); the start is placed above the first waypoint")
        hlat, hlon = records[0]["lat"], records[0]["lon"]
    check_lat_lon(hlat, hlon, source, hwhere)
    under = next((r for r in records if r["mode"] != "surface"), records[0])
    start = dict(item=0, lat=hlat, lon=hlon, mode="surface", depth_m=0.0, altitude_m=None,
                 speed_m_s=under["speed_m_s"], tolerance_m=under["tolerance_m"], kind="start")
    for i, r in enumerate(records):  # a surfacing keeps the tolerance of the waypoint before it
        if r["mode"] == "surface" and i > 0:
            r["tolerance_m"] = records[i - 1]["tolerance_m"]
    first = True
    for i, r in enumerate(records):
        if r["mode"] == "surface":
            r["kind"] = "end" if i == len(records) - 1 else "transit"
        else:
            r["kind"] = "transit" if first else "survey"
            first = False
    if switches:
        # the camera: on from the record after the command that starts it; legs before the
        # first start and after the last stop are the transits to and from the survey
        for i, r in enumerate(records):
            on = [d for at, d in switches if at <= i]
            r["imaging"] = bool(on and on[-1] > 0)
            if r["imaging"]:
                r["trigger_distance_m"] = on[-1]
        ons = [at for at, d in switches if d > 0]
        offs = [at for at, d in switches if not d > 0]
        first_on = ons[0] if ons else len(records)
        last_off = offs[-1] if offs and (not ons or offs[-1] > ons[-1]) else len(records)
        for i, r in enumerate(records):
            if r["kind"] == "survey" and (i < first_on or i >= last_off):
                r["kind"] = "transit"
        start["imaging"] = False
    return Mission.from_lonlat([start] + records, name=stem(source), source_format=fmt, notes=notes)


def _parse_num(text, kind, source, where, what):
    try:
        return kind(text) if kind is float else int(float(text)) if "." in text else int(text)
    except (ValueError, OverflowError):  # OverflowError: int(float("1.0e999")), infinity
        raise fail(source, where, f"{what} {short(text)} is not a number") from None


def read_waypoints(text: str, source: str = "mission.waypoints") -> Mission:
    lines = text.splitlines()
    lines = [ln.lstrip("\ufeff") if i == 0 else ln for i, ln in enumerate(lines)]
    body = [(i + 1, ln) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise fail(source, "", "empty file", f"expected a '{HEADER}' mission")
    n0, head = body[0]
    if head.strip() != HEADER:
        raise fail(source, f"line {n0}", f"first line {head.strip()[:30]!r} is not '{HEADER}'",
                   "only QGC WPL 110 files are read")
    if len(body) < 2:
        raise fail(source, "", "no home line", "the file may be truncated")
    home = None
    items = []
    for seq_expected, (n, ln) in enumerate(body[1:]):
        where = f"line {n}"
        a = ln.split()
        if len(a) != 12:
            raise fail(source, where, f"{len(a)} fields, expected 12 tab-separated fields",
                       "the file may be truncated or hand-edited")
        seq = _parse_num(a[0], int, source, where, "seq")
        if seq != seq_expected:
            raise fail(source, where, f"seq {seq}, expected {seq_expected}", "number items 0, 1, 2, ...")
        frame = _parse_num(a[2], int, source, where, "frame")
        cmd = _parse_num(a[3], int, source, where, "command")
        params = []
        for k, t in enumerate(a[4:11]):
            v = _parse_num(t, float, source, where, f"field {k + 5}")
            if not math.isfinite(v) and k >= 4:
                raise fail(source, where, f"field {k + 5} {t!r} is not a finite number")
            params.append(v if math.isfinite(v) else 0.0)
        if seq == 0:
            home = (params[4], params[5], where)
        else:
            items.append((where, frame, cmd, params))
    notes = []
    return _mission_from_items(home, items, source, "mavlink", notes)


def _key(obj, key, typ, source, path):
    if not isinstance(obj, dict) or key not in obj:
        raise fail(source, path, f"missing key {key!r}", "QGroundControl requires it")
    v = obj[key]
    if typ is float:
        ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    elif typ is int:
        ok = isinstance(v, int) and not isinstance(v, bool)
    else:
        ok = isinstance(v, typ)
    if not ok:
        raise fail(source, f"{path}.{key}", f"{type(v).__name__} {str(v)[:30]!r} is not a {getattr(typ, '__name__', typ)}")
    return v


def read_plan(text: str, source: str = "mission.plan") -> Mission:
    doc = load_json(text, source, "the file may be truncated; re-export it")
    if not isinstance(doc, dict):
        raise fail(source, "", "not a JSON object", "expected a QGroundControl .plan")
    if doc.get("fileType") != "Plan":
        raise fail(source, "fileType", f"{doc.get('fileType')!r} is not 'Plan'", "expected a QGroundControl .plan")
    if "geoFence" in doc and not isinstance(doc["geoFence"], dict):
        # said as the zone reader (auvmission.motion.field) says it, which reads the fence's contents
        raise fail(source, "geoFence", f"{json.dumps(doc['geoFence'])[:30]} is not an object",
                   'QGroundControl writes {"circles": [], "polygons": [], "version": 2}')
    for k in ("version", "groundStation", "mission", "geoFence", "rallyPoints"):
        _key(doc, k, (int, str, dict, dict, dict)[("version", "groundStation", "mission", "geoFence",
                                                  "rallyPoints").index(k)], source, "plan")
    mis = doc["mission"]
    for k, t in (("version", int), ("firmwareType", int), ("vehicleType", int), ("cruiseSpeed", float),
                 ("hoverSpeed", float), ("plannedHomePosition", list), ("items", list)):
        _key(mis, k, t, source, "mission")
    hp = mis["plannedHomePosition"]
    if len(hp) != 3 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in hp):
        raise fail(source, "mission.plannedHomePosition", "expected [lat, lon, alt]")
    items = []
    for n, it in enumerate(mis["items"]):
        path = f"mission.items[{n}]"
        if not isinstance(it, dict):
            raise fail(source, path, "not an object")
        typ = _key(it, "type", str, source, path)
        if typ != "SimpleItem":
            raise fail(source, f"{path}.type", f"{typ!r} items are not supported",
                       "flatten complex items (surveys) into waypoints in QGroundControl first")
        for k, t in (("frame", int), ("command", int), ("params", list), ("autoContinue", bool),
                     ("doJumpId", int)):
            _key(it, k, t, source, path)
        ps = it["params"]
        if len(ps) != 7:
            raise fail(source, f"{path}.params", f"{len(ps)} params, expected exactly 7")
        vals = []
        for k, v in enumerate(ps):
            if v is None:  # QGroundControl writes null for NaN ("unchanged")
                v = 0.0 if k < 4 else math.nan
            if not isinstance(v, (int, float)) or isinstance(v, bool):
                raise fail(source, f"{path}.params[{k}]", f"{v!r} is not a number")
            vals.append(json_float(v))
        if any(not math.isfinite(v) for v in vals[4:]) and it["command"] not in (CMD_SPEED,) + CMD_SKIPPED:
            missing = all(math.isnan(v) for v in vals[4:] if not math.isfinite(v))  # null: NaN
            raise fail(source, f"{path}.params", "latitude, longitude or altitude is "
                       + ("missing" if missing else "not a finite number"))
        items.append((path, it["frame"], it["command"], vals))
    notes = []
    if mis["vehicleType"] != VEHICLE_SUBMARINE:
        notes.append(f"mission.vehicleType {mis['vehicleType']} is not a submarine ({VEHICLE_SUBMARINE})")
    m = _mission_from_items((json_float(hp[0]), json_float(hp[1]), "mission.plannedHomePosition"), items,
                            source, "qgc-plan", notes)
    return m


# ---------------------------------------------------------------------- format rules
#: Commands ArduSub runs in AUTO (FORMATS.md). NAV_TAKEOFF is accepted but silently skipped.
ARDUSUB_OK = {
    ML.MAV_CMD_NAV_WAYPOINT, ML.MAV_CMD_NAV_LOITER_UNLIM, ML.MAV_CMD_NAV_LOITER_TURNS,
    ML.MAV_CMD_NAV_LOITER_TIME, ML.MAV_CMD_NAV_LAND, ML.MAV_CMD_NAV_DELAY, ML.MAV_CMD_DO_SET_SERVO,
    ML.MAV_CMD_DO_CHANGE_SPEED,
}
#: Commands ArduSub rejects ("BAD NAV AltFrame").
ARDUSUB_REJECTS = {
    ML.MAV_CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    ML.MAV_CMD_CONDITION_YAW: "CONDITION_YAW",
    ML.MAV_CMD_CONDITION_DELAY: "CONDITION_DELAY",
    ML.MAV_CMD_CONDITION_DISTANCE: "CONDITION_DISTANCE",
}
#: Camera commands ArduPilot's mission library runs itself, in any frame, where the firmware has
#: the camera library; they are accepted only for a vehicle whose payload names its command.
ARDUSUB_CAMERA = {
    ML.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "DO_SET_CAM_TRIGG_DIST",
    ML.MAV_CMD_DO_DIGICAM_CONTROL: "DO_DIGICAM_CONTROL",
}
NAV_WITH_POSITION = {
    ML.MAV_CMD_NAV_WAYPOINT, ML.MAV_CMD_NAV_LOITER_UNLIM, ML.MAV_CMD_NAV_LOITER_TURNS,
    ML.MAV_CMD_NAV_LOITER_TIME,
}
ARDUSUB_FRAMES = set(FRAMES) | {FRAME_MISSION}
#: The camera commands a mission of these formats switches the camera with, where the
#: autopilot's camera library runs them (``[payload] mavlink_command``).
CAMERA_COMMANDS = ("DO_SET_CAM_TRIGG_DIST",)


def _speed_before_first_waypoint(items) -> list:
    """``items``: (seq, command, where) after the home. ArduSub 4.1.2 silently ignores a
    DO_CHANGE_SPEED before the first NAV_WAYPOINT (the same item after it is applied)."""
    out = []
    for seq, command, where in items:
        if command == CMD_WAYPOINT:
            break
        if command == CMD_SPEED:
            out.append(Finding("ignored_item", WARNING,
                               f"{where}: DO_CHANGE_SPEED before the first NAV_WAYPOINT is ignored "
                               "by ArduSub without a message (it flies its default speed); move it "
                               "after the first waypoint", item=seq))
    return out


def _item_rules(seq, frame, command, params, z, vehicle, where):
    out = []
    if command in ARDUSUB_REJECTS:
        out.append(format_finding(f"{where}: {ARDUSUB_REJECTS[command]} ({command}) is rejected by "
                                  "ArduSub (BAD NAV AltFrame); remove it (surface with NAV_LAND)",
                                  seq))
    elif command == ML.MAV_CMD_NAV_TAKEOFF:
        out.append(format_finding(f"{where}: NAV_TAKEOFF is silently skipped by ArduSub; remove it",
                                  seq))
    elif command in ARDUSUB_CAMERA:
        if vehicle is not None:
            out += _camera_rules(seq, command, params, vehicle, where)
    elif command not in ARDUSUB_OK:
        out.append(format_finding(f"{where}: command {command} is not one ArduSub runs in AUTO", seq))
    if command == CMD_SPEED and not (params[0] == 1 and params[2] == -1):
        out.append(format_finding(f"{where}: DO_CHANGE_SPEED needs param1 = 1 and param3 = -1 for "
                                  "ArduSub", seq))
    if frame in (FRAME_GLOBAL_INT, FRAME_RELATIVE_INT):
        out.append(format_finding(f"{where}: frame {frame} (_INT) is refused by ArduSub 4.0 at "
                                  "upload; use frame 3", seq))
    elif frame not in ARDUSUB_FRAMES:
        out.append(format_finding(f"{where}: frame {frame} is not one ArduSub uses (0, 3, 10)", seq))
    if frame == FRAME_TERRAIN and vehicle is not None and not vehicle.terrain_frame:
        out.append(format_finding(f"{where}: frame 10 (terrain altitude) but {vehicle.name}'s "
                                  "firmware does not support it; write depths (frame 3)", seq))
    if command in NAV_WITH_POSITION and frame in (FRAME_RELATIVE, FRAME_GLOBAL) and z == 0:
        out.append(format_finding(f"{where}: z = 0 on an underwater waypoint is read as 'keep "
                                  "depth' by older ArduSub and 'surface' by newer; give the depth "
                                  "(negative z) or surface with NAV_LAND", seq))
    if command in NAV_WITH_POSITION and frame == FRAME_RELATIVE and z > 0:
        out.append(format_finding(f"{where}: positive z in frame 3 is above the surface; depths "
                                  "are negative", seq))
    return out


def _camera_rules(seq, command, params, vehicle, where) -> list:
    """``camera_trigger``: a camera command is accepted at upload and logged in flight by every
    ArduSub build, but only the autopilot's camera library runs it (the official ArduSub 4.1
    build has none), and it takes the trigger distance as whole metres toward zero
    (``AP_Camera::set_trigger_distance(uint32_t)``), so 0.9998 switches triggering off."""
    payload = getattr(vehicle, "payload", None)
    name = ARDUSUB_CAMERA[command]
    control = getattr(payload, "camera_control", None)
    if control == "autopilot" and payload.mavlink_command != name:
        return [Finding("camera_trigger", WARNING,
                        f"{where}: {name} ({command}) is not the camera command {vehicle.name}'s "
                        f"profile uses ({payload.mavlink_command}): its images are not counted",
                        item=seq)]
    if control != "autopilot":
        why = {None: "its profile has no camera",
               "interval": "its camera takes images on its own timer",
               "none": "its profile says the camera is not triggered"}.get(
            control, f"its camera is switched by {control}")
        return [Finding("camera_trigger", WARNING,
                        f"{where}: {name} ({command}) does nothing on {vehicle.name} ({why}; the "
                        "official ArduSub 4.1 build has no camera library): no image is taken "
                        "by it", item=seq)]
    if command != CMD_CAM_TRIGG_DIST:
        return []
    written = float(params[0])
    taken = firmware_trigger_distance_m(written)
    if written > 0 and taken == 0:
        return [Finding("camera_trigger", WARNING,
                        f"{where}: trigger distance {written:g} m is taken as 0 (whole metres), "
                        "which switches distance triggering off: only "
                        + ("the one image of param3 is taken" if params[2] == 1 else
                           "no image is taken")
                        + "; write at least 1", written, 1.0, item=seq)]
    if written > 0 and taken != float(np.float32(written)):
        return [Finding("camera_trigger", WARNING,
                        f"{where}: trigger distance {written:g} m is taken as {taken:g} m (whole "
                        f"metres): images {taken:g} m apart", written, taken, item=seq)]
    return []


def lint_waypoints(text: str, vehicle=None, source="mission") -> list:
    """The findings for the text of a ``.waypoints`` file: where QGroundControl or ArduSub
    refuses it, ignores an item, or flies it otherwise."""
    out = []
    flown = []
    lines = text.splitlines()
    if not lines or not lines[0].startswith(HEADER):
        return [format_finding(f"{source} line 1: first line must be '{HEADER}'")]
    for n, line in enumerate(lines[1:], start=2):
        where = f"{source} line {n}"
        if not line.strip():
            out.append(format_finding(f"{where}: blank line; QGroundControl rejects the file"))
            continue
        if line.lstrip().startswith("#"):
            out.append(format_finding(f"{where}: comment line; QGroundControl rejects the file"))
            continue
        fields = line.split("\t")
        if len(fields) != 12:
            out.append(format_finding(f"{where}: {len(fields)} tab-separated fields; 12 are required"))
            continue
        try:
            seq, current, frame, command = (int(float(v)) for v in fields[:4])
            params = [float(v) for v in fields[4:8]]
            z = float(fields[10])
            autocontinue = int(float(fields[11]))
        except (ValueError, OverflowError):  # OverflowError: int(float("1.0e999"))
            out.append(format_finding(f"{where}: a field is not a number"))
            continue
        if n == 2:
            if current != 1:
                out.append(format_finding(f"{where}: the home item (line 0) must have current = 1",
                                          seq))
            continue  # the home position is never flown
        if current != 0:
            out.append(format_finding(f"{where}: current = 1 only on the home item", seq))
        if autocontinue != 1:
            out.append(format_finding(f"{where}: autocontinue must be 1", seq))
        out += _item_rules(seq, frame, command, params, z, vehicle, where)
        flown.append((seq, command, where))
    return out + _speed_before_first_waypoint(flown)


PLAN_TOP = ("fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints")
PLAN_MISSION = ("version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                "plannedHomePosition", "items")
PLAN_ITEM = ("type", "frame", "command", "params", "autoContinue", "doJumpId")


def lint_plan(text: str, vehicle=None, source="mission") -> list:
    """The findings for the text of a QGroundControl ``.plan``, as :func:`lint_waypoints`."""
    out = []
    try:
        obj = json.loads(text)
    except ValueError as exc:
        return [format_finding(f"{source}: not valid JSON ({exc})")]
    for k in PLAN_TOP:
        if k not in obj:
            out.append(format_finding(f"{source}: top-level key '{k}' missing; QGroundControl "
                                      "requires it"))
    if obj.get("fileType") != "Plan":
        out.append(format_finding(f"{source}: fileType must be 'Plan'"))
    mission = obj.get("mission") or {}
    flown = []
    for k in PLAN_MISSION:
        if k not in mission:
            out.append(format_finding(f"{source}: mission.{k} missing; QGroundControl requires it"))
    for i, item in enumerate(mission.get("items") or []):
        where = f"{source} mission.items[{i}]"
        for k in PLAN_ITEM:
            if k not in item:
                out.append(format_finding(f"{where}: key '{k}' missing", i + 1))
        params = item.get("params") or []
        if len(params) != 7:
            out.append(format_finding(f"{where}: {len(params)} params; exactly 7 are required", i + 1))
            continue
        try:
            vals = [float(v) if v is not None else 0.0 for v in params]
            frame, command = int(item.get("frame", -1)), int(item.get("command", -1))
        except (TypeError, ValueError, OverflowError):  # OverflowError: an int beyond any float
            out.append(format_finding(f"{where}: params, frame and command must be numbers", i + 1))
            continue
        out += _item_rules(i + 1, frame, command, vals[:4], vals[6], vehicle, where)
        flown.append((i + 1, command, where))
    return out + _speed_before_first_waypoint(flown)


def _lint_waypoints_file(raw: bytes, vehicle=None, source="mission") -> list:
    return lint_waypoints(raw.decode("utf-8", errors="replace"), vehicle, source)


def _lint_plan_file(raw: bytes, vehicle=None, source="mission") -> list:
    return lint_plan(raw.decode("utf-8", errors="replace"), vehicle, source)


# ---------------------------------------------------------------------- the registry entries
def sniff_waypoints(head: str) -> bool:
    """A QGC WPL 110 file: its first line is the header."""
    return head.startswith("QGC WPL")


def sniff_plan(head: str) -> bool:
    """A QGroundControl plan: a JSON object with its ``fileType``."""
    return head.startswith("{") and ('"Plan"' in head or '"fileType"' in head)


def _waypoints_items_text(home, items, vehicle=None, home_frame=FRAME_GLOBAL) -> str:
    return waypoints_text(home, items, home_frame=home_frame)


def _plan_items_text(home, items, vehicle=None, home_frame=FRAME_GLOBAL) -> str:
    return plan_text(home, items, vehicle)


#: What ArduSub vehicles can have: a camera the autopilot's camera library triggers (the
#: official ArduSub build has none, so a profile must say), its own timer, or none; items
#: numbered as the vehicle holds them (the home 0); the vehicle's own waypoint radius.
_ARDUSUB_CAPABILITIES = dict(
    family="mavlink", needs_terrain_frame=True,
    camera_controls=("autopilot", "interval", "none"), camera_default=None,
    camera_missing_fix='say how the camera is really triggered: "autopilot" (ArduPilot built '
                       'with the camera library; the official ArduSub 4.1 build has none), '
                       '"interval" (the camera\'s own timer) or "none"',
    camera_commands=CAMERA_COMMANDS, numbering_word="item", per_waypoint_tolerance=False,
    home_is_launch=True, uploadable=True)
MAVLINK = Format("mavlink", (".waypoints",),  "MAVLink mission items, QGC WPL 110 text (ArduSub)",
                 write_waypoints, read_waypoints, sniff=sniff_waypoints, lint=_lint_waypoints_file,
                 depth_precision_m=1e-6, items_text=_waypoints_items_text, order=20,
                 **_ARDUSUB_CAPABILITIES)
QGC_PLAN = Format("qgc-plan", (".plan",),  "QGroundControl .plan JSON (ArduSub)", write_plan, read_plan,
                  options=("field", "recover"), sniff=sniff_plan, lint=_lint_plan_file,
                  depth_precision_m=1e-6, recovery_point=plan_recovery_point,
                  geofence=plan_geofence_field, items_text=_plan_items_text,
                  order=21, **_ARDUSUB_CAPABILITIES)

#: The registry's entries from this module (:mod:`auvmission.formats` finds them).
REGISTERED = (MAVLINK, QGC_PLAN)
