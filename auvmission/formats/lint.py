"""Format rules the vehicles' own software enforces (``FORMATS.md``), checked on the raw file.

The readers are lenient so that any file can be replayed; this module says where a file breaks a
rule that would make the vehicle refuse it, ignore part of it, or fly it differently.
Each problem becomes a validator finding with rule id ``format``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from pymavlink import mavutil

from ..findings import ERROR, WARNING, Finding
from ..payload import firmware_trigger_distance_m

M = mavutil.mavlink

#: Commands ArduSub runs in AUTO (FORMATS.md). NAV_TAKEOFF is accepted but silently skipped.
ARDUSUB_OK = {
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
    M.MAV_CMD_NAV_LOITER_TIME, M.MAV_CMD_NAV_LAND, M.MAV_CMD_NAV_DELAY, M.MAV_CMD_DO_SET_SERVO,
    M.MAV_CMD_DO_CHANGE_SPEED,
}
#: Commands ArduSub rejects ("BAD NAV AltFrame").
ARDUSUB_REJECTS = {
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: "NAV_RETURN_TO_LAUNCH",
    M.MAV_CMD_CONDITION_YAW: "CONDITION_YAW",
    M.MAV_CMD_CONDITION_DELAY: "CONDITION_DELAY",
    M.MAV_CMD_CONDITION_DISTANCE: "CONDITION_DISTANCE",
}
#: Camera commands ArduPilot's mission library runs itself, in any frame, where the firmware has
#: the camera library; they are accepted only for a vehicle whose payload names its command.
ARDUSUB_CAMERA = {
    M.MAV_CMD_DO_SET_CAM_TRIGG_DIST: "DO_SET_CAM_TRIGG_DIST",
    M.MAV_CMD_DO_DIGICAM_CONTROL: "DO_DIGICAM_CONTROL",
}
NAV_WITH_POSITION = {
    M.MAV_CMD_NAV_WAYPOINT, M.MAV_CMD_NAV_LOITER_UNLIM, M.MAV_CMD_NAV_LOITER_TURNS,
    M.MAV_CMD_NAV_LOITER_TIME,
}
FRAME_MISSION = M.MAV_FRAME_MISSION
FRAME_GLOBAL = M.MAV_FRAME_GLOBAL
FRAME_REL = M.MAV_FRAME_GLOBAL_RELATIVE_ALT
FRAME_TERRAIN = M.MAV_FRAME_GLOBAL_TERRAIN_ALT
ARDUSUB_FRAMES = {FRAME_GLOBAL, FRAME_REL, FRAME_TERRAIN, FRAME_MISSION}

COLA2_GOTO_TAGS = ("final_latitude", "final_longitude", "final_depth", "final_altitude",
                   "heave_mode", "surge_velocity", "tolerance_xy", "no_altitude_goes_up")
COLA2_SECTION_TAGS = COLA2_GOTO_TAGS + ("initial_latitude", "initial_longitude", "initial_depth")
COLA2_PARK_TAGS = tuple(t for t in COLA2_GOTO_TAGS if t != "tolerance_xy") + (
    "final_yaw", "use_yaw", "time")


def _finding(message, item=None):
    """A ``format`` finding; ``item``: the vehicle's number of the item (MAVLink seq)."""
    return Finding("format", ERROR, message, item=item)


def _speed_before_first_waypoint(items) -> list:
    """``items``: (seq, command, where) after the home. ArduSub 4.1.2 silently ignores a
    DO_CHANGE_SPEED before the first NAV_WAYPOINT (the same item after it is applied)."""
    out = []
    for seq, command, where in items:
        if command == M.MAV_CMD_NAV_WAYPOINT:
            break
        if command == M.MAV_CMD_DO_CHANGE_SPEED:
            out.append(Finding("ignored_item", WARNING,
                               f"{where}: DO_CHANGE_SPEED before the first NAV_WAYPOINT is ignored "
                               "by ArduSub without a message (it flies its default speed); move it "
                               "after the first waypoint", item=seq))
    return out


def lint_file(path, fmt: str, vehicle=None) -> list:
    """Findings for the raw file at ``path`` read as format ``fmt``."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except OSError as exc:
        return [_finding(f"{p}: cannot be read ({exc})")]
    text = raw.decode("utf-8", errors="replace")
    if fmt == "mavlink":
        return lint_waypoints(text, vehicle, str(p))
    if fmt == "qgc-plan":
        return lint_plan(text, vehicle, str(p))
    if fmt in ("cola2", "cola2-v1"):
        return lint_cola2(raw, fmt, str(p))
    return []


def _mavlink_item_rules(seq, frame, command, params, z, vehicle, where):
    out = []
    if command in ARDUSUB_REJECTS:
        out.append(_finding(f"{where}: {ARDUSUB_REJECTS[command]} ({command}) is rejected by "
                            "ArduSub (BAD NAV AltFrame); remove it (surface with NAV_LAND)", seq))
    elif command == M.MAV_CMD_NAV_TAKEOFF:
        out.append(_finding(f"{where}: NAV_TAKEOFF is silently skipped by ArduSub; remove it", seq))
    elif command in ARDUSUB_CAMERA:
        if vehicle is not None:
            out += _camera_rules(seq, command, params, vehicle, where)
    elif command not in ARDUSUB_OK:
        out.append(_finding(f"{where}: command {command} is not one ArduSub runs in AUTO", seq))
    if command == M.MAV_CMD_DO_CHANGE_SPEED and not (params[0] == 1 and params[2] == -1):
        out.append(_finding(f"{where}: DO_CHANGE_SPEED needs param1 = 1 and param3 = -1 for "
                            "ArduSub", seq))
    if frame in (M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
        out.append(_finding(f"{where}: frame {frame} (_INT) is refused by ArduSub 4.0 at upload; "
                            "use frame 3", seq))
    elif frame not in ARDUSUB_FRAMES:
        out.append(_finding(f"{where}: frame {frame} is not one ArduSub uses (0, 3, 10)", seq))
    if frame == FRAME_TERRAIN and vehicle is not None and not vehicle.terrain_frame:
        out.append(_finding(f"{where}: frame 10 (terrain altitude) but {vehicle.name}'s firmware "
                            "does not support it; write depths (frame 3)", seq))
    if command in NAV_WITH_POSITION and frame in (FRAME_REL, FRAME_GLOBAL) and z == 0:
        out.append(_finding(f"{where}: z = 0 on an underwater waypoint is read as 'keep depth' by "
                            "older ArduSub and 'surface' by newer; give the depth (negative z) or "
                            "surface with NAV_LAND", seq))
    if command in NAV_WITH_POSITION and frame == FRAME_REL and z > 0:
        out.append(_finding(f"{where}: positive z in frame 3 is above the surface; depths are "
                            "negative", seq))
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
    if command != M.MAV_CMD_DO_SET_CAM_TRIGG_DIST:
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
    out = []
    flown = []
    lines = text.splitlines()
    if not lines or not lines[0].startswith("QGC WPL 110"):
        return [_finding(f"{source} line 1: first line must be 'QGC WPL 110'")]
    for n, line in enumerate(lines[1:], start=2):
        where = f"{source} line {n}"
        if not line.strip():
            out.append(_finding(f"{where}: blank line; QGroundControl rejects the file"))
            continue
        if line.lstrip().startswith("#"):
            out.append(_finding(f"{where}: comment line; QGroundControl rejects the file"))
            continue
        fields = line.split("\t")
        if len(fields) != 12:
            out.append(_finding(f"{where}: {len(fields)} tab-separated fields; 12 are required"))
            continue
        try:
            seq, current, frame, command = (int(float(v)) for v in fields[:4])
            params = [float(v) for v in fields[4:8]]
            z = float(fields[10])
            autocontinue = int(float(fields[11]))
        except ValueError:
            out.append(_finding(f"{where}: a field is not a number"))
            continue
        if n == 2:
            if current != 1:
                out.append(_finding(f"{where}: the home item (line 0) must have current = 1", seq))
            continue  # the home position is never flown
        if current != 0:
            out.append(_finding(f"{where}: current = 1 only on the home item", seq))
        if autocontinue != 1:
            out.append(_finding(f"{where}: autocontinue must be 1", seq))
        out += _mavlink_item_rules(seq, frame, command, params, z, vehicle, where)
        flown.append((seq, command, where))
    return out + _speed_before_first_waypoint(flown)


PLAN_TOP = ("fileType", "version", "groundStation", "mission", "geoFence", "rallyPoints")
PLAN_MISSION = ("version", "firmwareType", "vehicleType", "cruiseSpeed", "hoverSpeed",
                "plannedHomePosition", "items")
PLAN_ITEM = ("type", "frame", "command", "params", "autoContinue", "doJumpId")


def lint_plan(text: str, vehicle=None, source="mission") -> list:
    out = []
    try:
        obj = json.loads(text)
    except ValueError as exc:
        return [_finding(f"{source}: not valid JSON ({exc})")]
    for k in PLAN_TOP:
        if k not in obj:
            out.append(_finding(f"{source}: top-level key '{k}' missing; QGroundControl requires it"))
    if obj.get("fileType") != "Plan":
        out.append(_finding(f"{source}: fileType must be 'Plan'"))
    mission = obj.get("mission") or {}
    flown = []
    for k in PLAN_MISSION:
        if k not in mission:
            out.append(_finding(f"{source}: mission.{k} missing; QGroundControl requires it"))
    for i, item in enumerate(mission.get("items") or []):
        where = f"{source} mission.items[{i}]"
        for k in PLAN_ITEM:
            if k not in item:
                out.append(_finding(f"{where}: key '{k}' missing", i + 1))
        params = item.get("params") or []
        if len(params) != 7:
            out.append(_finding(f"{where}: {len(params)} params; exactly 7 are required", i + 1))
            continue
        try:
            vals = [float(v) if v is not None else 0.0 for v in params]
            frame, command = int(item.get("frame", -1)), int(item.get("command", -1))
        except (TypeError, ValueError):
            out.append(_finding(f"{where}: params, frame and command must be numbers", i + 1))
            continue
        out += _mavlink_item_rules(i + 1, frame, command, vals[:4], vals[6], vehicle, where)
        flown.append((i + 1, command, where))
    return out + _speed_before_first_waypoint(flown)


def lint_cola2(raw: bytes, fmt: str, source="mission") -> list:
    from lxml import etree

    out = []
    try:
        root = etree.fromstring(raw, etree.XMLParser(remove_comments=False, resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        return [_finding(f"{source}: not well-formed XML ({exc})")]
    if root.tag != "mission":
        return [_finding(f"{source}: root element is <{root.tag}>, not <mission>")]
    for c in root.iter():
        if isinstance(c, etree._Comment):
            out.append(_finding(f"{source} line {c.sourceline}: XML comment; the COLA2 parser then "
                                "loads zero steps without an error"))
    children = [c for c in root if isinstance(c.tag, str)]
    if fmt == "cola2":
        if not children or children[0].tag != "version":
            out.append(_finding(f"{source}: first child of <mission> must be <version>2.0</version>"))
        elif (children[0].text or "").strip() != "2.0":
            out.append(_finding(f"{source} line {children[0].sourceline}: <version> must be exactly "
                                f"'2.0', not {children[0].text!r}"))
    steps = [c for c in children if c.tag == "mission_step"]
    if not steps:
        out.append(_finding(f"{source}: no <mission_step>; the vehicle would do nothing"))
    for i, step in enumerate(steps, start=1):
        where = f"{source} mission_step {i} (line {step.sourceline})"
        mans = step.findall("maneuver")
        if len(mans) != 1:
            out.append(_finding(f"{where}: needs exactly one <maneuver>, has {len(mans)}", i))
            continue
        man = mans[0]
        kind = man.get("type")
        if fmt == "cola2":
            need = {"goto": COLA2_GOTO_TAGS, "section": COLA2_SECTION_TAGS,
                    "park": COLA2_PARK_TAGS}.get(kind)
            if need is None:
                out.append(_finding(f"{where}: maneuver type {kind!r}; COLA2 v2 takes goto, section "
                                    "or park", i))
                continue
            for tag in need:
                el = man.find(tag)
                if el is None or not (el.text or "").strip():
                    out.append(_finding(f"{where}: <{tag}> missing in {kind}", i))
            hm = man.findtext("heave_mode")
            if hm is not None and hm.strip() not in ("0", "1", "2"):
                out.append(_finding(f"{where}: heave_mode {hm.strip()!r}; must be 0, 1 or 2", i))
            for tag in ("no_altitude_goes_up", "use_yaw"):
                v = man.findtext(tag)
                if v is not None and v.strip() not in ("true", "false"):
                    out.append(_finding(f"{where}: <{tag}> is {v.strip()!r}; booleans are lowercase "
                                        "true/false in v2 (one parser reads 'True' as false)", i))
        else:
            if kind not in ("waypoint", "section", "park"):
                out.append(_finding(f"{where}: maneuver type {kind!r}; COLA2 v1 takes waypoint, "
                                    "section or park", i))
            for el in man.iter("altitude_mode"):
                if (el.text or "").strip() not in ("True", "False"):
                    out.append(_finding(f"{where}: <altitude_mode> is {el.text!r}; booleans are "
                                        "capitalised True/False in v1", i))
        for act in step.iter("action"):
            kids = [c for c in act if isinstance(c.tag, str)]
            if not kids or kids[0].tag != "action_id" or not (kids[0].text or "").strip():
                out.append(_finding(f"{where}: <action> must start with a non-empty <action_id>", i))
    return out
