"""Read-back comparison: does the vehicle hold the items the file gave it?

Item by item: command, frame, params, lat/lon to 1e-7 degrees, z to 1 mm, or exactly when
``ardusub`` is set (params and z are float32 on the wire, compared at float32 precision). What
ArduSub 4.1.2 changes on its own (``FORMATS.md``; each rule checked against the firmware in
software-in-the-loop) is not a difference when ``ardusub`` is set:

* item 0, the home, is the vehicle's own (not the file's; 0, 0, 0 until its GPS home is set):
  not compared;
* param2 (acceptance radius) of ``NAV_WAYPOINT`` is not stored: it reads back 0;
* the frame of ``DO_*`` items reads back 0;
* z is kept as whole centimetres, truncated toward zero, in float32 arithmetic
  (``alt = packet.z * 100.0f`` into an int32, read back as ``alt / 100.0f``): -18.469999 and
  -18.47 both read back -18.46;
* param4 of ``NAV_LAND`` reads back 1.

z must be exactly ArduSub's value (ArduPilot keeps a position's altitude as integer centimetres,
so a z rounded instead, or any other, is not what this firmware holds); for the frame and params
the file's own value is accepted too (a firmware that keeps it holds the file's mission).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..formats import mavlink
from .items import wire_f32

LATLON_TOL_DEG = 1e-7
Z_TOL_M = 1e-3
#: Relative precision of a float32 param.
PARAM_RTOL = 1e-6
#: Beyond this |z| (m) the centimetres overflow an int32 (the C++ conversion is undefined).
_Z_INT32_M = 2 ** 31 / 100.0

ARDUSUB_CHANGES = ("home replaced by the vehicle's own", "param2 of NAV_WAYPOINT not stored",
                   "frame of DO_ items 0", "z kept to whole centimetres, truncated toward zero",
                   "NAV_LAND param4 1")


def _f32(v) -> float:
    return float(np.float32(v))


def _same(a, b, rtol=PARAM_RTOL) -> bool:
    a, b = _f32(a), _f32(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= rtol * max(1.0, abs(a))


def _same_f32(a, b) -> bool:
    """The same float32 on the wire."""
    return np.float32(a) == np.float32(b)


def _is_do(command) -> bool:
    e = mavlink.ML.enums["MAV_CMD"].get(command)
    return e is not None and e.name.startswith("MAV_CMD_DO_")


def _num(v) -> str:
    """A z or param as the files write it (6 decimals), without trailing zeros."""
    if not math.isfinite(v):
        return f"{v}"
    t = f"{v:.6f}".rstrip("0").rstrip(".")
    return "0" if t in ("", "-0") else t


def ardusub_z(z) -> float:
    """z as ArduSub 4.1.2 gives it back, as :func:`~auvmission.link.items.item_from_message`
    reads it from the wire.

    ``AP_Mission`` stores ``packet.z * 100.0f`` in an int32 (a float32 multiply, then the
    conversion truncates toward zero) and sends back ``alt / 100.0f`` (float32): -18.47 is
    float32 -18.4699993, times 100 -1846.99988, stored -1846, read back -18.46.
    """
    z32 = np.float32(z)
    if not np.isfinite(z32) or abs(float(z32)) >= _Z_INT32_M:
        return float(z)  # C++ leaves this undefined; the comparison reports it
    cm = np.trunc(z32 * np.float32(100.0))  # float32 product; the int32 conversion truncates
    return wire_f32(np.float32(int(cm)) / np.float32(100.0))


def ardusub_normalised(item):
    """The item as ArduSub 4.1.2 gives it back (home aside): what an exact round trip yields."""
    params = list(item.params)
    frame = item.frame
    if item.command == mavlink.CMD_WAYPOINT:
        params[1] = 0.0
    if item.command == mavlink.CMD_LAND:
        params[3] = 1.0
    if _is_do(item.command):
        frame = 0
    return replace(item, frame=frame, params=tuple(params), z=ardusub_z(item.z))


def _keeps(value, unit="") -> str:
    return f" (ArduSub 4.1.2 keeps {value}{unit})"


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
        n = ardusub_normalised(s) if ardusub else s
        keeps = _keeps if ardusub else (lambda value, unit="": "")
        if h.frame not in (s.frame, n.frame):
            out.append(f"{where}: frame {h.frame} on the vehicle, {s.frame} in the file"
                       + (keeps(n.frame) if n.frame != s.frame else ""))
        for k in range(4):
            a, b = s.params[k], h.params[k]
            if _same(a, b) or _same(n.params[k], b):
                continue
            out.append(f"{where}: param{k + 1} {b:g} on the vehicle, {a:g} in the file"
                       + (keeps(f"{n.params[k]:g}") if not _same(n.params[k], a) else ""))
        if abs(h.lat - s.lat) > LATLON_TOL_DEG + 1e-12 or abs(h.lon - s.lon) > LATLON_TOL_DEG + 1e-12:
            out.append(f"{where}: position {h.lat:.7f}, {h.lon:.7f} on the vehicle, "
                       f"{s.lat:.7f}, {s.lon:.7f} in the file")
        if ardusub:
            # exactly the firmware's float32: a z rounded away from zero is no more what it
            # holds than one a centimetre off
            z_ok = _same_f32(h.z, n.z)
        else:
            z_ok = abs(_f32(h.z) - _f32(s.z)) <= Z_TOL_M + 1e-6
        if not z_ok:
            out.append(f"{where}: z {_num(h.z)} m on the vehicle, {_num(s.z)} m in the file"
                       + (keeps(_num(n.z), " m") if not _same_f32(n.z, s.z) else ""))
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
