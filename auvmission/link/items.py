"""Mission items as the MAVLink mission protocol carries them, read from and written to files.

An :class:`Item` is one ``MISSION_ITEM_INT``: item 0 is the home position (ArduPilot's
convention), then the file's items in order. Latitude and longitude are degrees here and integers
of 1e-7 degrees on the wire; params and z are float32 on the wire.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import formats
from ..core.errors import InputError, MissionFormatError
from ..formats import mavlink
from ..core.io import atomic_write

#: Commands whose x/y are a position (sent as integers of 1e-7 degrees).
NAV = (mavlink.CMD_WAYPOINT, mavlink.CMD_LAND) + mavlink.CMD_LOITERS


@dataclass(frozen=True)
class Item:
    seq: int
    frame: int
    command: int
    params: tuple  # param1..param4
    lat: float  # x (degrees)
    lon: float  # y (degrees)
    z: float
    current: int = 0
    autocontinue: int = 1

    @property
    def name(self) -> str:
        return mavlink._cmd_name(self.command)

    @property
    def x_int(self) -> int:
        return int(round(self.lat * 1e7))

    @property
    def y_int(self) -> int:
        return int(round(self.lon * 1e7))

    def describe(self) -> str:
        return f"item {self.seq} ({self.name})"


def wire_f32(v) -> float:
    """A float32 from the wire as the shortest decimal that is that float32 (-19.96, not
    -19.959999084)."""
    return float(str(np.float32(v)))


def item_from_message(msg) -> Item:
    """An :class:`Item` from a received ``MISSION_ITEM_INT`` (or the older ``MISSION_ITEM``)."""
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x / 1e7, msg.y / 1e7
    else:
        lat, lon = wire_f32(msg.x), wire_f32(msg.y)
    return Item(int(msg.seq), int(msg.frame), int(msg.command),
                tuple(wire_f32(p) for p in (msg.param1, msg.param2, msg.param3, msg.param4)),
                lat, lon, wire_f32(msg.z), int(msg.current), int(msg.autocontinue))


def read_items(path) -> list:
    """The items of a ``.waypoints`` or ``.plan`` file as the vehicle is sent them (item 0 the
    home). The file is assumed readable (the validation gate has read it already)."""
    p = Path(path)
    text = p.read_text(encoding="utf-8-sig")
    head = text.lstrip()
    if head.startswith(mavlink.HEADER):
        return _items_waypoints(text, str(p))
    if head.startswith("{"):
        return _items_plan(text, str(p))
    raise InputError(f"{p}: only MAVLink mission files (.waypoints, .plan) are uploaded; "
                     "write one with `auvmission export ... -o dive.waypoints`")


def _items_waypoints(text, source):
    items = []
    for n, line in enumerate(text.splitlines(), start=1):
        if n == 1 or not line.strip() or line.lstrip().startswith("#"):
            continue
        a = line.split()
        if len(a) != 12:
            raise MissionFormatError(f"{source} line {n}: {len(a)} fields, expected 12")
        try:
            v = [float(t) for t in a]
        except ValueError:
            raise MissionFormatError(f"{source} line {n}: a field is not a number") from None
        items.append(Item(len(items), int(v[2]), int(v[3]), tuple(v[4:8]), v[8], v[9], v[10],
                          int(v[1]), int(v[11])))
    if not items:
        raise MissionFormatError(f"{source}: no items")
    return items


def _items_plan(text, source):
    try:
        mis = json.loads(text)["mission"]
        hp = mis["plannedHomePosition"]
        items = [Item(0, mavlink.FRAME_GLOBAL, mavlink.CMD_WAYPOINT, (0.0, 0.0, 0.0, 0.0),
                      float(hp[0]), float(hp[1]), float(hp[2]), 1, 1)]
        for it in mis["items"]:
            ps = [0.0 if v is None else float(v) for v in it["params"]]
            if any(not math.isfinite(v) for v in ps):
                ps = [v if math.isfinite(v) else 0.0 for v in ps]
            items.append(Item(len(items), int(it["frame"]), int(it["command"]), tuple(ps[:4]),
                              ps[4], ps[5], ps[6], 0, int(bool(it.get("autoContinue", True)))))
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise MissionFormatError(f"{source}: not a QGroundControl mission ({exc})") from None
    return items


def write_items(items, path, vehicle=None, overwrite=False) -> str:
    """Write what a vehicle holds (item 0 its home) in the format of the extension of ``path``
    (``.waypoints`` or ``.plan``: a registered format that holds MAVLink items, its
    ``items_text``); returns the format."""
    if not items:
        raise MissionFormatError("the vehicle holds no mission (not even a home); nothing to save")
    ext = Path(str(path)).suffix.lower()
    home = (items[0].lat, items[0].lon, items[0].z)
    rest = [(it.frame, it.command, [*it.params, it.lat, it.lon, it.z]) for it in items[1:]]
    holders = {e: f for f in formats.FORMATS.values() if f.items_text is not None
               for e in f.extensions}
    if ext not in holders:
        raise InputError(f"{path}: save the vehicle's mission as {' or '.join(holders)}")
    f = holders[ext]
    text = f.items_text(home, rest, vehicle, home_frame=items[0].frame)
    with atomic_write(path, overwrite) as fh:
        fh.write(text)
    return f.name
