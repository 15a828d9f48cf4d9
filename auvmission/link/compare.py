"""Read-back comparison: does the vehicle hold the items the file gave it?

Item by item: command, frame, params, lat/lon to 1e-7 degrees, z to 1 mm (params and z are
float32 on the wire, compared at float32 precision). What ArduSub 4.1.2 changes on its own
(``FORMATS.md``), which is not a difference when ``ardusub`` is set:

* item 0, the home, is the vehicle's own (not the file's): not compared;
* param2 (acceptance radius) of ``NAV_WAYPOINT`` is not stored: it reads back 0;
* the frame of ``DO_*`` items reads back 0;
* z is kept to whole centimetres;
* param4 of ``NAV_LAND`` may read back 1.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..formats import mavlink

LATLON_TOL_DEG = 1e-7
Z_TOL_M = 1e-3
#: Relative precision of a float32 param.
PARAM_RTOL = 1e-6

ARDUSUB_CHANGES = ("home replaced by the vehicle's own", "param2 of NAV_WAYPOINT not stored",
                   "frame of DO_ items 0", "z kept to whole centimetres", "NAV_LAND param4 1")


def _f32(v) -> float:
    return float(np.float32(v))


def _same(a, b, rtol=PARAM_RTOL) -> bool:
    a, b = _f32(a), _f32(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= rtol * max(1.0, abs(a))


def _is_do(command) -> bool:
    e = mavlink.ML.enums["MAV_CMD"].get(command)
    return e is not None and e.name.startswith("MAV_CMD_DO_")


def ardusub_normalised(item):
    """The item as ArduSub 4.1.2 gives it back (home aside): what an exact round trip yields."""
    params = list(item.params)
    frame = item.frame
    if item.command == mavlink.CMD_WAYPOINT:
        params[1] = 0.0
    if _is_do(item.command):
        frame = 0
    z = round(_f32(item.z) * 100.0) / 100.0
    return replace(item, frame=frame, params=tuple(params), z=z)


def differences(sent, held, ardusub: bool = True) -> list:
    """One line per difference between the items ``sent`` and the items the vehicle ``held``
    (both with item 0 the home); empty when the vehicle holds the file's mission."""
    out = []
    if len(held) != len(sent):
        out.append(f"the vehicle holds {len(held)} items, the file has {len(sent)}")
    for s, h in zip(sent, held):
        if s.seq == 0 and ardusub:
            continue  # the vehicle's own home
        where = s.describe()
        if h.command != s.command:
            out.append(f"{where}: command {h.command} ({h.name}) on the vehicle, {s.command} in "
                       "the file")
            continue
        if h.frame != s.frame and not (ardusub and _is_do(s.command) and h.frame == 0):
            out.append(f"{where}: frame {h.frame} on the vehicle, {s.frame} in the file")
        for k in range(4):
            a, b = s.params[k], h.params[k]
            if _same(a, b):
                continue
            if ardusub and k == 1 and s.command == mavlink.CMD_WAYPOINT and b == 0:
                continue
            if ardusub and k == 3 and s.command == mavlink.CMD_LAND and b == 1:
                continue
            out.append(f"{where}: param{k + 1} {b:g} on the vehicle, {a:g} in the file")
        if abs(h.lat - s.lat) > LATLON_TOL_DEG + 1e-12 or abs(h.lon - s.lon) > LATLON_TOL_DEG + 1e-12:
            out.append(f"{where}: position {h.lat:.7f}, {h.lon:.7f} on the vehicle, "
                       f"{s.lat:.7f}, {s.lon:.7f} in the file")
        dz = abs(_f32(h.z) - _f32(s.z))
        cm = abs(round(_f32(s.z) * 100.0) / 100.0 - _f32(h.z))
        if dz > Z_TOL_M + 1e-6 and not (ardusub and cm <= Z_TOL_M):
            out.append(f"{where}: z {h.z:.3f} m on the vehicle, {s.z:.3f} m in the file")
    return out


def holds(items) -> str:
    """What a vehicle's mission is, in words."""
    if items is None:
        return "what the vehicle now holds could not be read back"
    if not items:
        return "the vehicle now holds no mission"
    if len(items) == 1:
        return "the vehicle now holds only its home (no mission to fly)"
    names = {}
    for it in items[1:]:
        names[it.name] = names.get(it.name, 0) + 1
    parts = ", ".join(f"{n} {k}" for k, n in names.items())
    return f"the vehicle now holds {len(items)} items (home and {parts})"
