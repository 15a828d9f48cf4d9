"""COLA2 mission XML (Sparus II, Girona 500): version 2 (COLA2 20.10+, default) and version 1 (3.x).

Writing (``../shared/FORMATS.md``):
- v2: ``<mission>`` whose first child is ``<version>2.0</version>``; one ``<mission_step>`` per
  waypoint after the start (the vehicle starts at the surface above the first waypoint, so the
  start is not a step). Survey legs are ``section`` maneuvers from the previous waypoint; every
  other waypoint (the descent to the first waypoint, transits, the final surfacing) is a ``goto``.
  ``heave_mode`` is 0 for depth and surface legs and 1 for altitude legs; the value the heave mode
  does not use is written as ``0.0`` (depth) or the vehicle's survey altitude (altitude) and is
  ignored by the vehicle. ``no_altitude_goes_up`` is ``true``. Booleans are lowercase.
- v1: maneuvers ``waypoint`` / ``section`` with nested positions, ``altitude_mode`` capitalised.
- No comments anywhere; coordinates with 9 decimals; actions only from the vehicle profile: its
  ``actions`` after each survey leg, and its payload's ``start_actions`` after the step that
  reaches the start of a run of imaged legs and ``stop_actions`` after the step that ends it; a leg longer than ``max_distance_to_waypoint`` (750 m v2, 300 m v1) is
  refused, because the vehicle would refuse it.

Reading accepts files of either version written by hand or by IQUAview. A start at the surface
above the first step's position is added (the vehicle starts there). A section whose initial
point is not the previous waypoint gets a waypoint at its initial point. ``park`` steps are read
as transit waypoints (their hold time is not part of a Mission). ``heave_mode`` 2 ("both") is read
as altitude mode. The actions of each step are kept on its waypoint (``(id, params)``). Errors
name the element and its line.

Format rules (:func:`lint_cola2`): what makes COLA2 refuse a file, load zero steps (a comment)
or read a value otherwise (booleans in the other version's case, a missing tag).
"""

from __future__ import annotations

import math

from lxml import etree

from ..core.errors import MissionFormatError
from ..mission.model import Mission
from ..vehicle.payload import leg_imaging
from ._common import (Format, approx_distance_m, check_lat_lon, fail, fdeg, fnum, format_finding,
                      stem, xml_root)

#: COLA2's max_distance_to_waypoint (metres): 20.10 configuration and 3.x.
MAX_DISTANCE_TO_WAYPOINT_M = {2: 750.0, 1: 300.0}
GOTO_TAGS = ("final_latitude", "final_longitude", "final_depth", "final_altitude", "heave_mode",
             "surge_velocity", "tolerance_xy", "no_altitude_goes_up")
SECTION_TAGS = ("initial_latitude", "initial_longitude", "initial_depth") + GOTO_TAGS
PARK_TAGS = tuple(t for t in GOTO_TAGS if t != "tolerance_xy") + ("final_yaw", "use_yaw", "time")
V2_TAGS = {"goto": GOTO_TAGS, "section": SECTION_TAGS, "park": PARK_TAGS}
V1_TYPES = ("waypoint", "section", "park")
#: Offset (metres) beyond which a section's initial point is a waypoint of its own.
INITIAL_POINT_TOLERANCE_M = 0.5


def _bool(value: bool, version: int) -> str:
    if version == 2:
        return "true" if value else "false"
    return "True" if value else "False"


def _sub(parent, tag, text=None):
    el = etree.SubElement(parent, tag)
    if text is not None:
        el.text = text
    return el


# ---------------------------------------------------------------------- writing
def write_text(mission: Mission, vehicle=None, version: int = 2,
               max_distance_to_waypoint_m: float | None = None) -> str:
    if version not in (1, 2):
        raise MissionFormatError(f"COLA2 mission version {version!r} is not 1 or 2")
    wps = mission.waypoints
    if not wps:
        raise MissionFormatError("the mission has no waypoints; nothing to write")
    limit = float(max_distance_to_waypoint_m or MAX_DISTANCE_TO_WAYPOINT_M[version])
    first = 1 if wps[0].kind == "start" else 0
    if first >= len(wps):
        raise MissionFormatError("the mission has only a start; nothing for the vehicle to fly")
    root = etree.Element("mission")
    if version == 2:
        _sub(root, "version", "2.0")
    actions = tuple(getattr(vehicle, "actions", ()) or ()) if vehicle is not None else ()
    switch = _payload_switching(mission, vehicle)
    for i in range(first, len(wps)):
        w = wps[i]
        prev = wps[i - 1] if i > 0 else None
        for what, v in (("speed", w.speed_m_s), ("tolerance", w.tolerance_m)):
            if v is None or not math.isfinite(v) or v <= 0:
                raise MissionFormatError(
                    f"waypoint {i} has no valid {what} ({v}); set it before writing COLA2")
        if prev is not None and i > first:
            leg = math.hypot(w.x - prev.x, w.y - prev.y)
            if leg > limit:
                raise MissionFormatError(
                    f"leg to waypoint {i} is {leg:.0f} m, longer than COLA2's "
                    f"max_distance_to_waypoint ({limit:g} m, v{version}); the vehicle would refuse "
                    f"it: use a vehicle profile with max_leg_length_m <= {limit:g}")
        section = w.kind == "survey" and prev is not None
        step = _sub(root, "mission_step")
        if version == 2:
            _maneuver_v2(step, w, prev if section else None, vehicle)
        else:
            _maneuver_v1(step, w, prev if section else None)
        step_actions = (actions if section else ()) + switch.get(i, ())
        if step_actions:
            _actions(step, step_actions, i)
    body = etree.tostring(root, pretty_print=True, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body


def _heave(w, vehicle):
    if w.mode == "altitude":
        return "1", 0.0, w.altitude_m
    unused_alt = float(getattr(vehicle, "survey_altitude_m", 0.0)) if vehicle is not None else 0.0
    return "0", (w.depth_m or 0.0), unused_alt


def _maneuver_v2(step, w, prev, vehicle):
    man = _sub(step, "maneuver")
    man.set("type", "section" if prev is not None else "goto")
    heave, depth, alt = _heave(w, vehicle)
    if prev is not None:
        init_depth = prev.depth_m if prev.depth_m is not None else depth
        _sub(man, "initial_latitude", fdeg(prev.lat))
        _sub(man, "initial_longitude", fdeg(prev.lon))
        _sub(man, "initial_depth", fnum(init_depth))
    _sub(man, "final_latitude", fdeg(w.lat))
    _sub(man, "final_longitude", fdeg(w.lon))
    _sub(man, "final_depth", fnum(depth))
    _sub(man, "final_altitude", fnum(alt))
    _sub(man, "heave_mode", heave)
    _sub(man, "surge_velocity", fnum(w.speed_m_s))
    _sub(man, "tolerance_xy", fnum(w.tolerance_m))
    _sub(man, "no_altitude_goes_up", _bool(True, 2))


def _position_v1(parent, tag, w):
    pos = _sub(parent, tag)
    _sub(pos, "latitude", fdeg(w.lat))
    _sub(pos, "longitude", fdeg(w.lon))
    alt_mode = w.mode == "altitude"
    _sub(pos, "z", fnum(w.altitude_m if alt_mode else (w.depth_m or 0.0)))
    _sub(pos, "altitude_mode", _bool(alt_mode, 1))


def _maneuver_v1(step, w, prev):
    man = _sub(step, "maneuver")
    if prev is not None:
        man.set("type", "section")
        _position_v1(man, "initial_position", prev)
        _position_v1(man, "final_position", w)
    else:
        man.set("type", "waypoint")
        _position_v1(man, "position", w)
    _sub(man, "speed", fnum(w.speed_m_s))
    tol = _sub(man, "tolerance")
    _sub(tol, "x", fnum(w.tolerance_m))
    _sub(tol, "y", fnum(w.tolerance_m))
    _sub(tol, "z", fnum(min(w.tolerance_m, 1.0)))


def _payload_switching(mission, vehicle) -> dict:
    """``{waypoint: actions}``: the payload's start actions on arrival at the start of each run
    of imaged legs, its stop actions on arrival at the end of each run."""
    payload = getattr(vehicle, "payload", None) if vehicle is not None else None
    if payload is None or not (payload.start_actions and payload.stop_actions):
        return {}
    img = list(leg_imaging(mission, vehicle)) + [False]
    out = {}
    for i in range(len(mission.waypoints)):
        if img[i + 1] and not img[i]:
            out[i] = tuple(payload.start_actions)
        elif img[i] and not img[i + 1]:
            out[i] = tuple(payload.stop_actions)
    return out


def _actions(step, actions, i):
    al = _sub(step, "actions_list")
    for a in actions:
        aid = str(getattr(a, "id", "") or "")
        if not aid:
            raise MissionFormatError(f"a vehicle action for waypoint {i} has an empty id")
        act = _sub(al, "action")
        _sub(act, "action_id", aid)
        params = _sub(act, "parameters")
        for p in getattr(a, "params", ()) or ():
            text = str(p)
            if not text:
                raise MissionFormatError(f"vehicle action {aid} has an empty parameter")
            _sub(params, "param", text)


# ---------------------------------------------------------------------- reading
def _where(el, label=None) -> str:
    label = label or f"<{el.tag}>"
    return f"{label} (line {el.sourceline})"


def _child(el, tag, source, label):
    found = [c for c in el if isinstance(c.tag, str) and c.tag == tag]
    if not found:
        raise fail(source, _where(el, label), f"missing <{tag}>", "every tag of the maneuver type is required")
    if len(found) > 1:
        raise fail(source, _where(found[1], f"{label} <{tag}>"), f"<{tag}> given twice")
    return found[0]


def _float(el, tag, source, label) -> float:
    c = _child(el, tag, source, label)
    text = (c.text or "").strip()
    try:
        v = float(text)
    except ValueError:
        raise fail(source, _where(c, f"{label} <{tag}>"), f"{text!r} is not a number") from None
    if not math.isfinite(v):
        raise fail(source, _where(c, f"{label} <{tag}>"), f"{text!r} is not a finite number")
    return v


def _boolean(el, tag, version, source, label) -> bool:
    c = _child(el, tag, source, label)
    text = (c.text or "").strip()
    good = ("true", "false") if version == 2 else ("True", "False")
    if text not in good:
        why = ("COLA2 v2 booleans are lowercase (one of its parsers reads 'True' as false)"
               if version == 2 else
               "COLA2 v1 booleans are capitalised (one of its parsers reads 'false' as true)")
        raise fail(source, _where(c, f"{label} <{tag}>"), f"{text!r} is not {good[0]} or {good[1]}", why)
    return text == good[0]


def _read_actions(step, source, label):
    """The step's actions as ``(id, params)``, checked against COLA2's schema."""
    found = []
    for al in (c for c in step if isinstance(c.tag, str) and c.tag == "actions_list"):
        for act in (c for c in al if isinstance(c.tag, str)):
            if act.tag != "action":
                raise fail(source, _where(act, f"{label} <{act.tag}>"), "expected <action>")
            kids = [c for c in act if isinstance(c.tag, str)]
            if not kids or kids[0].tag != "action_id":
                raise fail(source, _where(act, f"{label} <action>"), "<action_id> must be its first child")
            if not (kids[0].text or "").strip():
                raise fail(source, _where(kids[0], f"{label} <action_id>"), "empty action id")
            values = []
            for params in (c for c in kids if c.tag == "parameters"):
                for p in (c for c in params if isinstance(c.tag, str)):
                    if not (p.text or "").strip():
                        raise fail(source, _where(p, f"{label} <{p.tag}>"), "empty action parameter")
                    values.append(p.text.strip())
            found.append((kids[0].text.strip(), tuple(values)))
    return tuple(found)


def _mode_of(heave, depth, altitude, source, where):
    if heave == 0:
        if depth < 0:
            raise fail(source, where, f"depth {depth:g} m is above the surface", "depths are positive down")
        return ("surface", 0.0, None) if depth == 0 else ("depth", depth, None)
    if altitude <= 0:
        raise fail(source, where, f"altitude {altitude:g} m is not above the seabed")
    return "altitude", None, altitude


def _read_v2_step(man, mtype, source, label, notes):
    for tag in V2_TAGS[mtype]:
        _child(man, tag, source, label)
    f = lambda t: _float(man, t, source, label)  # noqa: E731
    heave_el = _child(man, "heave_mode", source, label)
    heave_text = (heave_el.text or "").strip()
    if heave_text not in ("0", "1", "2"):
        raise fail(source, _where(heave_el, f"{label} <heave_mode>"),
                   f"{heave_text!r} is not 0 (depth), 1 (altitude) or 2 (both)")
    heave = int(heave_text)
    if heave == 2:
        notes.append(f"{label}: heave_mode 2 (both) read as altitude mode")
    _boolean(man, "no_altitude_goes_up", 2, source, label)
    if mtype == "park":
        _boolean(man, "use_yaw", 2, source, label)
        f("final_yaw")
        f("time")
    final = dict(lat=f("final_latitude"), lon=f("final_longitude"), depth=f("final_depth"),
                 alt=f("final_altitude"), speed=f("surge_velocity"),
                 tol=f("tolerance_xy") if mtype != "park" else None, heave=heave)
    initial = None
    if mtype == "section":
        initial = dict(lat=f("initial_latitude"), lon=f("initial_longitude"),
                       depth=f("initial_depth"), alt=final["alt"], heave=heave)
    return final, initial


def _position(man, tag, source, label):
    pos = _child(man, tag, source, label)
    plabel = f"{label} <{tag}>"
    alt_mode = _boolean(pos, "altitude_mode", 1, source, plabel)
    z = _float(pos, "z", source, plabel)
    return dict(lat=_float(pos, "latitude", source, plabel), lon=_float(pos, "longitude", source, plabel),
                depth=0.0 if alt_mode else z, alt=z if alt_mode else 0.0, heave=1 if alt_mode else 0)


def _read_v1_step(man, mtype, source, label):
    if mtype == "section":
        initial = _position(man, "initial_position", source, label)
        final = _position(man, "final_position", source, label)
    else:
        initial = None
        final = _position(man, "position", source, label)
    if mtype == "park":
        _float(man, "time", source, label)
    final["speed"] = _float(man, "speed", source, label)
    tols = [c for c in man if isinstance(c.tag, str) and c.tag == "tolerance"]
    if tols:
        final["tol"] = max(_float(tols[0], "x", source, f"{label} <tolerance>"),
                           _float(tols[0], "y", source, f"{label} <tolerance>"))
        _float(tols[0], "z", source, f"{label} <tolerance>")
    elif mtype == "park":
        final["tol"] = None
    else:
        _child(man, "tolerance", source, label)
    return final, initial


def read_text(text: str, source: str = "mission.xml", expect_version: int | None = None) -> Mission:
    data = text.encode("utf-8") if isinstance(text, str) else text
    if not data.strip():
        raise fail(source, "", "empty file", "expected a COLA2 mission XML")
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=False,
                             huge_tree=False)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        line = getattr(exc, "lineno", None) or (exc.position[0] if getattr(exc, "position", None) else "?")
        msg = str(exc.msg if hasattr(exc, "msg") else exc).replace("\n", "")  # libxml2: "...\n, line 6"
        raise fail(source, f"line {line}", f"malformed XML ({msg})",
                   "the file may be truncated; re-export it") from None
    for node in list(root.itersiblings(preceding=True)) + list(root.iter()):
        if isinstance(node, etree._Comment):
            raise fail(source, f"line {node.sourceline}", "XML comment",
                       "COLA2 loads zero steps from a file with comments: remove it")
    if root.tag != "mission":
        raise fail(source, _where(root), "root element is not <mission>", "expected a COLA2 mission")
    kids = [c for c in root if isinstance(c.tag, str)]
    version = 2 if any(c.tag == "version" for c in kids) else 1
    if expect_version is not None and version != expect_version:
        raise fail(source, _where(root), f"this is a COLA2 v{version} mission, not v{expect_version}",
                   f"read it as {'cola2' if version == 2 else 'cola2-v1'}")
    if version == 2:
        if kids[0].tag != "version":
            raise fail(source, _where(kids[0]), "<version> must be the first child of <mission>")
        if (kids[0].text or "").strip() != "2.0":
            raise fail(source, _where(kids[0]), f"version {kids[0].text!r} is not exactly '2.0'",
                       "COLA2 rejects any other text")
    steps = [c for c in kids if c.tag == "mission_step"]
    if not steps:
        raise fail(source, _where(root), "no <mission_step>", "the file may be truncated")
    notes: list[str] = []
    records: list[dict] = []
    types = V2_TAGS if version == 2 else V1_TYPES
    for n, step in enumerate(steps, start=1):
        label = f"mission_step {n}"
        mans = [c for c in step if isinstance(c.tag, str) and c.tag == "maneuver"]
        if len(mans) != 1:
            raise fail(source, _where(step, label), f"{len(mans)} <maneuver> elements, expected exactly one")
        man = mans[0]
        mtype = man.get("type")
        if mtype not in types:
            raise fail(source, _where(man, f"{label} <maneuver>"),
                       f"maneuver type {mtype!r} is not one of {', '.join(types)} (COLA2 v{version})")
        label = f"{label} <maneuver type={mtype}>"
        if version == 2:
            final, initial = _read_v2_step(man, mtype, source, label, notes)
        else:
            final, initial = _read_v1_step(man, mtype, source, label)
        step_actions = _read_actions(step, source, f"mission_step {n}")
        where = _where(man, label)
        for p in (final, initial):
            if p is not None:
                check_lat_lon(p["lat"], p["lon"], source, where)
        if final["speed"] <= 0:
            raise fail(source, where, f"speed {final['speed']:g} m/s is not positive")
        tol = final.get("tol")
        if tol is None:
            tol = records[-1]["tolerance_m"] if records else math.nan
        if not records:
            first = initial or final
            records.append(dict(lat=first["lat"], lon=first["lon"], mode="surface", depth_m=0.0,
                                altitude_m=None, speed_m_s=final["speed"], tolerance_m=tol,
                                kind="start"))
        if initial is not None:
            prev = records[-1]
            off = approx_distance_m(prev["lat"], prev["lon"], initial["lat"], initial["lon"])
            if off > INITIAL_POINT_TOLERANCE_M or prev["kind"] == "start":
                mode, dep, alt = _mode_of(initial["heave"], initial["depth"], initial["alt"], source, where)
                records.append(dict(lat=initial["lat"], lon=initial["lon"], mode=mode, depth_m=dep,
                                    altitude_m=alt, speed_m_s=final["speed"], tolerance_m=tol,
                                    kind="transit", item=n))
        mode, dep, alt = _mode_of(final["heave"], final["depth"], final["alt"], source, where)
        records.append(dict(lat=final["lat"], lon=final["lon"], mode=mode, depth_m=dep,
                            altitude_m=alt, speed_m_s=final["speed"], tolerance_m=tol,
                            kind="survey" if mtype == "section" else "transit",
                            actions=step_actions, item=n))  # the vehicle's step number
    if len(records) > 1 and records[-1]["mode"] == "surface" and records[-1]["kind"] == "transit":
        records[-1]["kind"] = "end"
    fmt = "cola2" if version == 2 else "cola2-v1"
    return Mission.from_lonlat(records, name=stem(source), source_format=fmt, notes=notes)


def read_v1(text: str, source: str = "mission.xml") -> Mission:
    return read_text(text, source, expect_version=1)


def write_v1(mission: Mission, vehicle=None, max_distance_to_waypoint_m: float | None = None) -> str:
    return write_text(mission, vehicle, version=1, max_distance_to_waypoint_m=max_distance_to_waypoint_m)


def write_v2(mission: Mission, vehicle=None, max_distance_to_waypoint_m: float | None = None) -> str:
    return write_text(mission, vehicle, version=2, max_distance_to_waypoint_m=max_distance_to_waypoint_m)


# ---------------------------------------------------------------------- format rules
#: The tags each v2 maneuver type needs, in the order the rules name them.
_RULE_TAGS = {"goto": GOTO_TAGS, "section": GOTO_TAGS + ("initial_latitude", "initial_longitude",
                                                          "initial_depth"),
              "park": PARK_TAGS}


def lint_cola2(raw: bytes, fmt: str, source="mission") -> list:
    """The findings for a COLA2 mission's bytes ``raw`` read as ``fmt`` (``cola2`` for v2, else
    v1): what makes COLA2 refuse the file, load zero steps, or read a value otherwise."""
    return _lint(raw, 2 if fmt == "cola2" else 1, source)


def _lint(raw: bytes, version: int, source="mission") -> list:
    out = []
    try:
        root = etree.fromstring(raw, etree.XMLParser(remove_comments=False, resolve_entities=False))
    except etree.XMLSyntaxError as exc:
        return [format_finding(f"{source}: not well-formed XML ({exc})")]
    if root.tag != "mission":
        return [format_finding(f"{source}: root element is <{root.tag}>, not <mission>")]
    for c in root.iter():
        if isinstance(c, etree._Comment):
            out.append(format_finding(f"{source} line {c.sourceline}: XML comment; the COLA2 parser "
                                      "then loads zero steps without an error"))
    children = [c for c in root if isinstance(c.tag, str)]
    if version == 2:
        if not children or children[0].tag != "version":
            out.append(format_finding(f"{source}: first child of <mission> must be "
                                      "<version>2.0</version>"))
        elif (children[0].text or "").strip() != "2.0":
            out.append(format_finding(f"{source} line {children[0].sourceline}: <version> must be "
                                      f"exactly '2.0', not {children[0].text!r}"))
    steps = [c for c in children if c.tag == "mission_step"]
    if not steps:
        out.append(format_finding(f"{source}: no <mission_step>; the vehicle would do nothing"))
    for i, step in enumerate(steps, start=1):
        where = f"{source} mission_step {i} (line {step.sourceline})"
        mans = step.findall("maneuver")
        if len(mans) != 1:
            out.append(format_finding(f"{where}: needs exactly one <maneuver>, has {len(mans)}", i))
            continue
        man = mans[0]
        kind = man.get("type")
        if version == 2:
            need = _RULE_TAGS.get(kind)
            if need is None:
                out.append(format_finding(f"{where}: maneuver type {kind!r}; COLA2 v2 takes goto, "
                                          "section or park", i))
                continue
            for tag in need:
                el = man.find(tag)
                if el is None or not (el.text or "").strip():
                    out.append(format_finding(f"{where}: <{tag}> missing in {kind}", i))
            hm = man.findtext("heave_mode")
            if hm is not None and hm.strip() not in ("0", "1", "2"):
                out.append(format_finding(f"{where}: heave_mode {hm.strip()!r}; must be 0, 1 or 2", i))
            for tag in ("no_altitude_goes_up", "use_yaw"):
                v = man.findtext(tag)
                if v is not None and v.strip() not in ("true", "false"):
                    out.append(format_finding(f"{where}: <{tag}> is {v.strip()!r}; booleans are "
                                              "lowercase true/false in v2 (one parser reads 'True' "
                                              "as false)", i))
        else:
            if kind not in V1_TYPES:
                out.append(format_finding(f"{where}: maneuver type {kind!r}; COLA2 v1 takes "
                                          "waypoint, section or park", i))
            for el in man.iter("altitude_mode"):
                if (el.text or "").strip() not in ("True", "False"):
                    out.append(format_finding(f"{where}: <altitude_mode> is {el.text!r}; booleans "
                                              "are capitalised True/False in v1", i))
        for act in step.iter("action"):
            kids = [c for c in act if isinstance(c.tag, str)]
            if not kids or kids[0].tag != "action_id" or not (kids[0].text or "").strip():
                out.append(format_finding(f"{where}: <action> must start with a non-empty "
                                          "<action_id>", i))
    return out


def _lint_v2(raw: bytes, vehicle=None, source="mission") -> list:
    return _lint(raw, 2, source)


def _lint_v1(raw: bytes, vehicle=None, source="mission") -> list:
    return _lint(raw, 1, source)


def sniff(head: str) -> bool:
    """A COLA2 mission of either version: XML whose root element is ``<mission>``."""
    return head.startswith("<") and xml_root(head) == "mission"


#: What COLA2 vehicles can have: the payload switched by the mission's start and stop actions
#: (the default), its own timer, or none; steps numbered from 1 in the order of the file.
_COLA2_CAPABILITIES = dict(
    family="cola2", camera_controls=("actions", "interval", "none"), camera_default="actions",
    camera_actions=True, numbering_word="step")
COLA2 = Format("cola2", (".xml",), 
               "COLA2 mission XML v2 (COLA2 20.10 and later; Sparus II, Girona 500)",
               write_v2, read_text, options=("max_distance_to_waypoint_m",), sniff=sniff,
               lint=_lint_v2, order=10, **_COLA2_CAPABILITIES)
# v1 files are also found by COLA2's sniff (its reader reads either version)
COLA2_V1 = Format("cola2-v1", (".xml",),  "COLA2 mission XML v1 (COLA2 3.x)",
                  write_v1, read_v1, options=("max_distance_to_waypoint_m",), lint=_lint_v1,
                  order=11, **_COLA2_CAPABILITIES)

#: The registry's entries from this module (:mod:`auvmission.formats` finds them).
REGISTERED = (COLA2, COLA2_V1)
