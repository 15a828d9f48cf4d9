"""The pre-dive report: one self-contained HTML file a pilot opens offline and prints.

Built from the same dict ``validate --json`` writes
(:meth:`auvmission.mission.findings.Report.to_dict`).

**Page 1, the pilot's page** (a PASS with up to three findings prints on one A4 page): the
verdict (a bordered stamp: PASS, or FAIL in a double box; a forced export marked as forced),
then the go/no-go numbers (duration, energy used and its margin above the reserve, maximum
depth, minimum altitude, the launch and the recovery in lat/lon with the end's distance from
the recovery point, the water level the depths are read at, the zones), the map (every no-go
zone and the operating area near the track in its frame, the zones named) and the dive profile
as inline PNGs from :mod:`auvmission.plot` drawn at the size they print, the findings numbered
1... on the map, the profile and the table alike, and the vehicle limits used.

**The appendix** (from page 2): the waypoints as the vehicle numbers them (its item numbers,
which the findings carry), lat/lon, depth or altitude, the leg's kind, the camera on or off;
the files the mission was checked with, each with its SHA-256 (the mission file, the
bathymetry, the vehicle profile, the operating area and every no-go zone with the track's
clearance); every finding's numbers; every key of the report (a section per top-level key not
shown above, nested tables for nested dicts, a table for a list of dicts), so numbers added to
the report later appear without changes here.

Every number is shown with its unit (from its key: ``_m`` metres, ``_pct`` %, ``_wh`` Wh ...)
and the digits it is good to, float noise as 0 (:func:`format_number`), its exact JSON value
in ``data-value``. Colours survive any print: ``print-color-adjust: exact``, and each is
doubled by text or a border (the verdict in a box, a finding's severity written out), so a
print without background graphics says the same. On a phone (``<meta name="viewport">``) the
page never scrolls sideways: a wide table scrolls in its own box. No script, no stylesheet, no
image or link outside the file: CSS inline, images ``data:``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import struct
import tempfile
from pathlib import Path

import numpy as np

from .. import formats
from ..core.errors import AuvMissionError
from ..core.geo import to_lonlat
from ..core.io import atomic_write, sha256_file
from ..mission.findings import NO_FIELD, field_items
from ..motion.field import Drift, drift_corridor
from ..plot import PRINT_DPI, finding_marks, plot_dive_map, plot_profile
from ..vehicle.payload import leg_imaging

#: Keys of the report dict shown in their own sections (everything else: a section each).
SHOWN = ("verdict", "mission", "vehicle", "source", "errors", "warnings", "totals", "findings",
         "field")
#: Report keys of the water level the depths are read at (a tide model's), shown when present.
WATER_KEYS = ("water_level_m", "tide_range_m")
#: Between a number and its unit.
NBSP = "\u00a0"
#: Below this magnitude a number is float noise: shown as 0.
NOISE = 1e-9
#: The unit of a finding's ``measured`` and ``limit``, by rule (every other rule with numbers
#: measures metres: altitudes, depths, distances).
FINDING_UNITS = {"rise_too_steep": "%", "descent_too_steep": "%", "energy_reserve": "%"}
#: Rules without a number to show.
UNITLESS_RULES = ("format", "ignored_item", "payload_switching", "duplicate_waypoint")
#: The go/no-go row each rule's findings belong to.
GO_ROWS = {"energy_reserve": "margin", "depth_beyond_rating": "depth", "grounding": "altitude",
           "altitude_below_min": "altitude", "unsafe_within_drift": "altitude",
           "seafloor_unknown": "altitude", "launch_position": "launch",
           "recovery_position": "recovery", "inside_no_go_zone": "zones",
           "outside_operating_area": "zones"}
#: The drift corridor on the map is drawn over at most this many points of the replayed track.
MAP_CORRIDOR_POINTS = 400
#: Count keys (no unit).
COUNTS = ("waypoints", "samples", "stops", "images", "imaged_runs", "errors", "warnings",
          "item", "waypoint")

CSS = """
:root { --err: #b71c1c; --warn: #9a4d00; --ok: #1b5e20; }
html { -webkit-print-color-adjust: exact; print-color-adjust: exact; }
* { box-sizing: border-box; }
body { font-family: Helvetica, Arial, sans-serif; font-size: 10pt; line-height: 1.3; color: #111;
       margin: 0 auto; padding: 8px; max-width: 200mm; }
h1 { font-size: 13pt; margin: 0.3em 0 0.1em; overflow-wrap: anywhere; }
h2 { font-size: 11pt; margin: 0.7em 0 0.2em; }
p { margin: 0.2em 0; }
.sub { color: #333; font-size: 9pt; overflow-wrap: anywhere; }
.verdict { border: 3px solid; padding: 4px 8px; display: flex; flex-wrap: wrap;
           align-items: center; gap: 4px 12px; font-size: 12pt; font-weight: bold; }
.verdict .stamp { font-size: 20pt; letter-spacing: 1px; border: 4px solid; padding: 0 10px; }
.verdict.PASS { color: var(--ok); border-color: var(--ok); background: #e8f5e9; }
.verdict.FAIL { color: var(--err); border-color: var(--err); background: #ffebee; }
.verdict.FAIL .stamp { border: 7px double var(--err); }
.forced { color: var(--err); border: 3px dashed var(--err); padding: 1px 6px; font-size: 11pt;
          background: #fff3e0; }
.scroll { overflow-x: auto; max-width: 100%; }
table { border-collapse: collapse; margin: 0.15em 0; }
td, th { border: 1px solid #999; padding: 1px 4px; vertical-align: top; text-align: left; }
th { background: #eee; font-weight: bold; }
td.num, th.num { text-align: right; white-space: nowrap; font-variant-numeric: tabular-nums; }
td.unit { color: #333; white-space: nowrap; }
.hash { font-family: monospace; font-size: 8pt; word-break: break-all; }
td.unit .note { font-size: inherit; }
.path { overflow-wrap: anywhere; }
.grid { display: grid; grid-template-columns: repeat(auto-fit, minmax(min(100%, 84mm), 1fr));
        gap: 0 6mm; align-items: start; }
.grid3 { display: grid; grid-template-columns: repeat(auto-fit, minmax(min(100%, 56mm), 1fr));
         gap: 0 4mm; align-items: start; }
.grid table, .grid3 table { width: 100%; }
table.gonogo th { width: 7.5em; white-space: nowrap; }
table.gonogo .v { font-weight: bold; }
tr.error td, tr.error th { background: #ffebee; }
tr.warning td, tr.warning th { background: #fff3e0; }
tr.error td:first-child, tr.error th:first-child { border-left: 5px solid var(--err); }
tr.warning td:first-child, tr.warning th:first-child { border-left: 5px dashed var(--warn); }
td.sev { font-weight: bold; text-transform: uppercase; white-space: nowrap; }
tr.error td.sev { color: var(--err); } tr.warning td.sev { color: var(--warn); }
.flag { font-weight: bold; }
tr.error .flag { color: var(--err); } tr.warning .flag { color: var(--warn); }
td.msg { min-width: 14em; }
.rule { font-family: monospace; font-weight: bold; }
figure { margin: 0.3em 0; }
figure img { display: block; max-width: 100%; height: auto; }
figcaption { font-size: 8.5pt; color: #333; }
.note { color: #333; font-size: 9pt; }
@media screen and (max-width: 640px) {
  table.findings, table.findings tbody, table.findings tr, table.findings td { display: block; }
  table.findings tr:first-child { display: none; }
  table.findings tr { border: 1px solid #999; margin: 0 0 4px; }
  table.findings td { border: 0; text-align: left; white-space: normal; }
  table.findings td:empty { display: none; }
  table.findings td::before { content: attr(data-label) ": "; font-weight: bold; color: #333; }
  table.findings td.msg::before { content: ""; }
  table.findings td:nth-child(-n+3) { display: inline-block; margin-right: 1em; }
}
@page { size: A4; margin: 8mm 10mm; }
@media print {
  body { max-width: none; padding: 0; font-size: 8pt; line-height: 1.2; }
  h1 { font-size: 11pt; margin: 0.2em 0 0; } h2 { font-size: 9.5pt; margin: 0.45em 0 0.1em; }
  .sub, figcaption, .note { font-size: 7.5pt; }
  .verdict { font-size: 10pt; padding: 2px 6px; } .verdict .stamp { font-size: 16pt; }
  .forced { font-size: 9.5pt; }
  table { font-size: 7.5pt; line-height: 1.15; } td, th { padding: 0 3px; }
  .hash { font-size: 7pt; } table.files .hash { font-size: 6.5pt; white-space: nowrap; }
  .scroll { overflow: visible; }
  .appendix { break-before: page; }
  .appendix table { font-size: 7pt; line-height: 1.1; }
  .appendix h2 { margin-top: 0.35em; }
  figure, tr, .gonogo, .keep { break-inside: avoid; }
  h2 { break-after: avoid; }
}
"""


# ------------------------------------------------------------------------------ numbers
def unit_of(key) -> str:
    """The unit of a report number, from its key (the package's names carry their unit)."""
    k = str(key)
    if k in ("lat", "lon") or k.endswith(("_lat", "_lon")):
        return "°"
    if k in COUNTS:
        return ""
    for suffix, unit in (("_pct", "%"), ("_m_s2", "m/s²"), ("_m_s", "m/s"), ("_deg_s", "°/s"),
                         ("_m2", "m²"), ("_wh", "Wh"), ("_w", "W"), ("_hz", "Hz"), ("_deg", "°"),
                         ("_m", "m"), ("_s", "s"), ("_h", "h")):
        if k.endswith(suffix):
            return unit
    if k in ("easting", "northing"):
        return "m"
    return ""


def _decimals(v: float, unit: str) -> int:
    a = abs(v)
    if unit == "°":
        return 6  # about 0.1 m
    if unit in ("%",):
        return 1
    if unit in ("s", "Wh", "W", "m²"):
        return 0 if a >= 10 else 1
    if a == 0:
        return 0
    top = 2 if unit in ("m", "m/s", "m/s²") else 3
    return int(np.clip(2 - math.floor(math.log10(a)), 0, top))


def clean(v):
    """``v`` with float noise (``|v| < NOISE``) made 0."""
    if isinstance(v, float) and math.isfinite(v) and abs(v) < NOISE:
        return 0.0
    return v


def format_number(key, v, unit=None) -> str:
    """A report number as shown: the digits its unit is good to (lat/lon 6 decimals, % 1, a
    metre 3 significant digits up to centimetres, a count whole), float noise as 0."""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if v is None or not math.isfinite(v):
        return "n/a"
    v = clean(float(v))
    unit = unit_of(key) if unit is None else unit
    if v == 0:
        return "0"
    d = _decimals(v, unit)
    if abs(v) < 0.5 * 10 ** -d:  # small but not noise: one significant digit
        return f"{v:.1g}"
    text = f"{v:.{d}f}"
    return "0" if float(text) == 0 else text


def _num(key, v, unit=None, cls="num", tag="td", extra="") -> str:
    """A number as an element: shown rounded, exact in ``data-value``."""
    if v is None or isinstance(v, bool) or not isinstance(v, (int, float)):
        shown = "" if v is None else html.escape(format_number(key, v) if isinstance(v, bool)
                                                  else str(v))
        return f'<{tag} class="{cls}"{extra}>{shown}</{tag}>'
    exact = html.escape(json.dumps(v))
    return (f'<{tag} class="{cls}" data-value="{exact}"{extra}>'
            f"{format_number(key, v, unit)}</{tag}>")


def _q(key, v, unit=None) -> str:
    """A number with its unit, inline (no ``data-value``: for numbers shown again in the
    appendix, or converted)."""
    unit = unit_of(key) if unit is None else unit
    text = format_number(key, v, unit)
    # a number and its unit never part at the end of a line
    return html.escape(text if not unit or text == "n/a" else
                       f"{text}{'' if unit == '°' else NBSP}{unit}")


def _latlon(lat, lon) -> str:
    if lat is None or lon is None:
        return "n/a"
    return f"{lat:.6f}, {lon:.6f}"


# ------------------------------------------------------------------------------ tables
def _scroll(inner) -> str:
    return f'<div class="scroll">{inner}</div>'


def _cell(key, v) -> str:
    """One table cell of a value from the report dict (nested structures as nested tables)."""
    if isinstance(v, dict):
        return f"<td>{_kv_table(v)}</td>"
    if isinstance(v, list):
        return f"<td>{_list(v, key)}</td>"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        return _num(key, v)
    if v is None:
        return "<td></td>"
    if isinstance(v, bool):
        return f"<td>{format_number(key, v)}</td>"
    return f'<td class="path">{html.escape(str(v))}</td>'


def _kv_table(d, notes=None, cls="") -> str:
    """Key | value | unit rows of a dict (``notes``: key -> a few words after the unit)."""
    notes = notes or {}
    rows = []
    for k, v in d.items():
        unit = unit_of(k) if isinstance(v, (int, float)) and not isinstance(v, bool) else ""
        note = notes.get(k, "")
        rows.append(f"<tr><th>{html.escape(str(k))}</th>{_cell(k, v)}"
                    f'<td class="unit">{html.escape(unit)}'
                    + (f' <span class="note">{html.escape(note)}</span>' if note else "")
                    + "</td></tr>")
    return f'<table class="{cls}">{"".join(rows)}</table>'


def _list(values, key="") -> str:
    if values and all(isinstance(v, dict) for v in values):
        return _records_table(values)
    unit = unit_of(key)
    return ("<table><tr>" + "".join(_cell(key, v) for v in values) + "</tr></table>"
            + (f'<span class="unit"> {html.escape(unit)}</span>' if unit else ""))


def _records_table(records, first=(), head_units=True) -> str:
    cols = [c for c in first if any(c in r for r in records)]
    for r in records:
        cols += [k for k in r if k not in cols]

    def head(c):
        u = unit_of(c)
        return html.escape(f"{c} ({u})" if u and head_units else c)

    body = []
    for r in records:
        sev = r.get("severity", "")
        cells = "".join(_cell(c, r.get(c)) for c in cols)
        body.append(f'<tr class="{html.escape(str(sev))}">{cells}</tr>')
    return _scroll(f"<table><tr>{''.join(f'<th>{head(c)}</th>' for c in cols)}</tr>"
                   f"{''.join(body)}</table>")


def _split(items, n):
    """``items`` in ``n`` nearly equal runs, in order."""
    k = math.ceil(len(items) / n) if items else 0
    return [items[i:i + k] for i in range(0, len(items), k)] if k else []


# ------------------------------------------------------------------------------ figures
def _png_size_mm(data: bytes):
    """(width, height) in mm a PNG prints at: its pixels over its pHYs resolution (else
    :data:`~auvmission.plot.PRINT_DPI`)."""
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return None
    w, h = struct.unpack(">II", data[16:24])
    dpm = PRINT_DPI / 0.0254
    i = data.find(b"pHYs", 0, data.find(b"IDAT"))  # a chunk before the image data
    if i > 0:
        x, _, unit = struct.unpack(">IIB", data[i + 4:i + 13])
        if unit == 1 and x > 0:
            dpm = x
    return w / dpm * 1000.0, h / dpm * 1000.0


def _png_bytes(draw) -> bytes:
    """``draw(path)`` writes a PNG; its bytes."""
    with tempfile.TemporaryDirectory(prefix="auvmission-report-") as tmp:
        p = Path(tmp) / "figure.png"
        draw(p)
        return p.read_bytes()


def _figure(data: bytes, alt, caption) -> str:
    size = _png_size_mm(data)
    style = f' style="width: {size[0]:.1f}mm"' if size else ""
    src = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return (f'<figure><img alt="{html.escape(alt)}"{style} src="{src}">'
            f"<figcaption>{caption}</figcaption></figure>")


def _map_png(report, bathymetry, vehicle, field, launch, recover):
    prof = report.profile
    xy = np.column_stack([prof.x, prof.y])
    name = report.mission_name or "mission"
    # the corridor drawn over at most MAP_CORRIDOR_POINTS of the samples: each leg widened by
    # the radius at its end, which grows along track, so a coarser track draws it no narrower
    step = max(1, math.ceil(len(xy) / MAP_CORRIDOR_POINTS))
    coarse = np.vstack([xy[::step], xy[-1:]]) if len(xy) else xy
    corridor = drift_corridor(coarse, Drift.of(vehicle)) if vehicle is not None else None
    marks = finding_marks(report, lambda f: None if f.easting is None or f.northing is None
                          else (f.easting, f.northing))
    radius = report.totals.get("recovery_radius_m")
    return _png_bytes(lambda p: plot_dive_map(
        bathymetry, xy, p, field=field, corridor=corridor, marks=marks, launch=launch,
        recover=recover, recover_radius_m=radius, name=f"{name}, replayed", overwrite=True))


# ------------------------------------------------------------------------------ sections
def _banner(d, forced) -> str:
    esc = html.escape
    verdict = str(d.get("verdict", ""))
    ne, nw = d.get("errors", 0), d.get("warnings", 0)
    counts = (f'{_num("errors", ne, tag="span")} error{"" if ne == 1 else "s"}, '
              f'{_num("warnings", nw, tag="span")} warning{"" if nw == 1 else "s"}')
    mark = ""
    if forced:
        text = (forced if isinstance(forced, str) else
                f"FORCED EXPORT: written with --force despite {ne} error{'' if ne == 1 else 's'}"
                if verdict == "FAIL" else "exported with --force")
        mark = f'<span class="forced">{esc(text)}</span>'
    word = {"PASS": "go", "FAIL": "no go"}.get(verdict, "")
    return (f'<div class="verdict {esc(verdict)}"><span class="stamp">{esc(verdict)}</span>'
            f"<span>{esc(word)}</span>"
            f"<span>{counts}</span>{mark}</div>")


def _flags(report):
    """Go/no-go row -> (severity, finding numbers) of the findings about it."""
    out = {}
    for n, f in enumerate(report.findings, start=1):
        row = GO_ROWS.get(f.rule)
        if row is None:
            continue
        sev, nums = out.get(row, ("warning", []))
        out[row] = ("error" if "error" in (sev, f.severity) else sev, nums + [n])
    return out


def _water(d):
    """The water level the depths are read at (value, note; HTML): the report's own, else the
    datum."""
    tot = d.get("totals") or {}
    level = d.get("water_level_m", tot.get("water_level_m"))
    tide = d.get("tide_range_m", tot.get("tide_range_m"))
    if level is None:
        value = "datum (0 m)"
        note = html.escape("depths below the bathymetry's vertical datum, no tide applied")
    else:
        value = _q("water_level_m", level) + " above datum"
        note = "the water level the depths were read at"
    if tide is not None:
        note += f"; tide range {_q('tide_range_m', tide)}"
    return value, note


def _ends(report, mission, bathymetry):
    """(lat, lon) of the dive's start and end: the mission's first and last waypoints, else the
    replayed track's ends."""
    if mission is not None and mission.waypoints:
        a, b = mission.waypoints[0], mission.waypoints[-1]
        return (a.lat, a.lon), (b.lat, b.lon)
    p = report.profile
    if p is not None and bathymetry is not None and len(p.x):
        lon, lat = to_lonlat(bathymetry.crs, np.array([p.x[0], p.x[-1]]),
                             np.array([p.y[0], p.y[-1]]))
        return (float(lat[0]), float(lon[0])), (float(lat[1]), float(lon[1]))
    return None, None


def _point_latlon(xy, bathymetry):
    if xy is None or bathymetry is None:
        return None
    lon, lat = to_lonlat(bathymetry.crs, np.array([xy[0]]), np.array([xy[1]]))
    return float(lat[0]), float(lon[0])


def _go_no_go(d, report, mission, bathymetry, launch, recover) -> str:
    """The numbers the go/no-go decision is made on, each with its unit, in two tables."""
    t = d.get("totals") or {}
    flags = _flags(report)
    rows = []

    def row(key, label, value, note=""):
        sev, nums = flags.get(key, ("", []))
        if nums:
            note = (note + "; " if note else "") + (
                f'<span class="flag">{html.escape(sev)}: finding '
                f"{html.escape(', '.join(f'#{n}' for n in nums[:6]))}"
                f"{' ...' if len(nums) > 6 else ''}</span>")
        rows.append(f'<tr class="{sev}"><th>{label}</th><td><span class="v">{value}</span>'
                    + (f' <span class="note">{note}</span>' if note else "") + "</td></tr>")

    def minutes(key):
        v = t.get(key)
        return None if v is None else f"{clean(v) / 60:.1f}{NBSP}min"

    if "duration_s" in t:
        parts = [f"{what} {minutes(k)}" for what, k in (
            ("track", "duration_track_s"), ("climbs", "duration_climb_s"),
            ("dive and surfacing", "duration_vertical_s"), ("turns", "duration_turns_s"),
            ("acceleration", "duration_acceleration_s")) if clean(t.get(k) or 0.0)]
        row("duration", "Duration", minutes("duration_s"), html.escape(", ".join(parts)))
    if t.get("energy_wh") is not None:
        row("energy", "Energy used", _q("energy_wh", t["energy_wh"]),
            f"{_q('energy_used_pct', t.get('energy_used_pct'))} of the "
            f"{_q('battery_wh', t.get('battery_wh'))} battery")
    elif "energy_used_pct" in t:
        row("energy", "Energy used", _q("energy_used_pct", t["energy_used_pct"]),
            "of the endurance")
    if "margin_pct" in t:
        wh = t.get("margin_wh")
        value = (f"{_q('margin_wh', wh)} ({_q('margin_pct', t['margin_pct'])})"
                 if wh is not None else _q("margin_pct", t["margin_pct"]))
        more = (f", about {clean(t['margin_s']) / 60:.0f}{NBSP}min more" if t.get("margin_s")
                else "")
        row("margin", "Energy margin", value,
            f"above the {_q('reserve_pct', t.get('reserve_pct'))} reserve{more}")
    if "max_depth_m" in t:
        row("depth", "Maximum depth", _q("max_depth_m", t["max_depth_m"]), "replayed")
    if "min_altitude_m" in t:
        at = t.get("min_altitude_along_m")
        row("altitude", "Minimum altitude", _q("min_altitude_m", t["min_altitude_m"]),
            (f"at {_q('min_altitude_along_m', at)} along track; " if at is not None else "")
            + f"minimum safe {_q('min_safe_altitude_m', t.get('min_safe_altitude_m'))}")
    start, end = _ends(report, mission, bathymetry)
    lp = _point_latlon(launch, bathymetry)
    if start is not None:
        if "launch_distance_m" in t:
            note = (f"start {_q('launch_distance_m', t['launch_distance_m'])} from the launch "
                    f"point (within {_q('launch_tolerance_m', t.get('launch_tolerance_m'))})")
            if lp is not None:
                note += f"; launch point {_latlon(*lp)}"
        else:
            note = "start of the dive; no launch point given: not checked"
        row("launch", "Launch", _latlon(*start), note)
    if end is not None:
        rp = _point_latlon(recover, bathymetry)
        if "recovery_distance_m" in t:
            allowed = _q("recovery_allowed_m", t.get("recovery_allowed_m"))
            note = (f"end {_q('recovery_distance_m', t['recovery_distance_m'])} from the "
                    f"recovery point (allowed {allowed} of a "
                    f"{_q('recovery_radius_m', t.get('recovery_radius_m'))} radius)")
            if rp is not None:
                note += f"; recovery point {_latlon(*rp)}"
        else:
            note = "end of the dive; no recovery point given: not checked"
        row("recovery", "Recovery", _latlon(*end), note)
    value, note = _water(d)
    row("water", "Water level", value, note)
    if "field" in d:
        rec = d["field"] or {}
        zones, area = rec.get("zones") or [], rec.get("area")
        if not zones and area is None:
            row("zones", "Zones, area", "none given", html.escape(NO_FIELD))
        else:
            what = []
            if zones:
                cs = [z.get("clearance_m") for z in zones if z.get("clearance_m") is not None]
                c = min(cs) if cs else None
                what.append(f"{len(zones)} no-go zone{'' if len(zones) == 1 else 's'}" + (
                    "" if c is None else f": {_q('clearance_m', c)} clear of the buffer"
                    if c >= 0 else f": {_q('clearance_m', -c)} inside a buffer"))
            c = (area or {}).get("clearance_m")
            if c is not None:
                what.append(f"{_q('clearance_m', c)} inside the area" if c >= 0 else
                            f"leaves the area by {_q('clearance_m', -c)}")
            names = ", ".join(html.escape(str(z.get("name"))) for z in zones[:4])
            row("zones", "Zones, area", "; ".join(what) if what else "recorded",
                f"{names}{' ...' if len(zones) > 4 else ''}"
                + (f"; buffer {_q('buffer_m', zones[0].get('buffer_m'))}" if zones else ""))
    if "distance_m" in t:
        extra = [f"{t['waypoints']} waypoints"] if "waypoints" in t else []
        if "images" in t:
            extra.append(f"{t['images']} images")
        row("track", "Track", _q("distance_m", t["distance_m"]), ", ".join(extra))
    halves = _split(rows, 2)
    return ('<div class="grid gonogo">' + "".join(
        f'<div class="scroll"><table class="gonogo">{"".join(h)}</table></div>'
        for h in halves) + "</div>")


def _findings(d) -> str:
    """The findings, numbered as on the map and the profile, each number with its unit."""
    fs = d.get("findings") or []
    out = [f"<h2>Findings ({len(fs)})</h2>"]
    if not fs:
        return out[0] + "<p>None: every check passed.</p>"
    head = ("#", "severity", "item", "where", "measured", "limit", "finding")
    body = []
    for n, f in enumerate(fs, start=1):
        sev = str(f.get("severity", ""))
        unit = "" if f.get("rule") in UNITLESS_RULES else FINDING_UNITS.get(f.get("rule"), "m")
        item = f.get("item")
        item_cell = (_num("item", item) if item is not None else
                     f'<td class="num">wp {html.escape(str(f.get("waypoint")))}</td>'
                     if f.get("waypoint") is not None else '<td class="num"></td>')
        where = []
        a, b = f.get("along_track_m"), f.get("end_along_track_m")
        if a is not None:
            where.append((f"{format_number('along_track_m', a)}-{_q('end_along_track_m', b)}"
                          if b is not None and b > a else _q("along_track_m", a)) + " along")
        if f.get("lat") is not None:
            where.append(_latlon(f.get("lat"), f.get("lon")))
        measured, limit = (_q(k, f.get(k), unit) if f.get(k) is not None else ""
                           for k in ("measured", "limit"))
        cells = [f'<td class="num">{n}</td>', f'<td class="sev">{html.escape(sev)}</td>',
                 item_cell, f'<td class="num">{"<br>".join(where)}</td>',
                 f'<td class="num">{measured}</td>', f'<td class="num">{limit}</td>',
                 f'<td class="msg"><span class="rule">{html.escape(str(f.get("rule")))}</span>: '
                 f'{html.escape(str(f.get("message")))}</td>']
        # each cell named, for the narrow screen where a finding reads as a card
        cells = [c.replace("<td", f'<td data-label="{h}"', 1) for h, c in zip(head, cells)]
        body.append(f'<tr class="{html.escape(sev)}" data-finding="{n}">{"".join(cells)}</tr>')
    out.append(_scroll('<table class="findings"><tr>'
                       + "".join(f"<th>{h}</th>" for h in head) + "</tr>" + "".join(body)
                       + "</table>"))
    return "".join(out)


def _limit_rows(vehicle):
    """(numeric limit rows, text rows) of the vehicle profile's :meth:`describe`."""
    nums, texts = [], []
    for k, v, u in vehicle.describe():
        if k == "source":
            continue
        try:
            float(v)
            numeric = u not in ("", "bool")
        except (TypeError, ValueError):
            numeric = False
        (nums if numeric else texts).append((k, v, u))
    return nums, texts


def _limits(vehicle, vehicle_file) -> str:
    esc = html.escape
    nums, _ = _limit_rows(vehicle)
    tables = "".join(
        '<div class="scroll"><table>' + "".join(
            f'<tr><th>{esc(k)}</th><td class="num">{esc(str(v))}</td>'
            f'<td class="unit">{esc(u.split(" ")[0])}</td></tr>' for k, v, u in part)
        + "</table></div>" for part in _split(nums, 3))
    src = f" ({esc(vehicle_file['file'])})" if vehicle_file else ""
    return (f'<div class="keep"><h2>Vehicle limits used: {esc(vehicle.name)}{src}</h2>'
            f'<div class="grid3">{tables}</div></div>')


def _vehicle_file(vehicle):
    """The vehicle profile's file name and SHA-256 (not the path: where the package lives is
    nobody's business on the boat)."""
    if vehicle is None:
        return None
    src = getattr(vehicle, "source", None)
    if not src:
        return {"file": "(not from a file)", "sha256": None}
    p = Path(str(src))
    return {"file": p.name, "sha256": sha256_file(p) if p.is_file() else None}


def _files(d, mission_path, bathymetry, vehicle, vehicle_file) -> str:
    """The files the mission was checked with, each with its SHA-256, and the track's
    clearance of the area and of every zone."""
    esc = html.escape
    rows = []

    def hash_cell(h):
        return f'<td><span class="hash">{esc(str(h or "unknown"))}</span></td>'

    file_path = mission_path or d.get("source")
    mission_sha = (sha256_file(file_path) if file_path and Path(file_path).is_file()
                   else "(not a file)")
    rows.append(("mission file", d.get("mission") or "", file_path or "", mission_sha, {}))
    if bathymetry is not None:
        rows.append(("bathymetry", Path(str(bathymetry.source or "")).stem,
                     bathymetry.source or "", bathymetry.sha256, {}))
    if vehicle_file is not None:
        rows.append(("vehicle profile", vehicle.name, vehicle_file["file"],
                     vehicle_file["sha256"], {}))
    rec = d.get("field")
    if rec:
        if rec.get("area") is not None:
            a = rec["area"]
            rows.append(("operating area", Path(str(a.get("source") or "")).stem,
                         a.get("source") or "", a.get("sha256"), a))
        for z in rec.get("zones") or []:
            rows.append(("no-go zone", z.get("name") or "", z.get("source") or "",
                         z.get("sha256"), z))
    num_cols = ("buffer_m", "distance_m", "clearance_m")
    head = ("what", "file", "SHA-256", "buffer / distance / clearance (m)")

    def numbers(r):
        if not any(r.get(c) is not None for c in num_cols):
            return "<td></td>"
        return ('<td class="num">' + " / ".join(_num(c, r.get(c), tag="span") for c in num_cols
                                                  if c in r) + "</td>")

    body = "".join(
        f"<tr><td>{esc(what)}{': ' + esc(str(name)) if name else ''}</td>"
        f'<td class="path">{esc(str(path))}</td>{hash_cell(sha)}{numbers(r)}</tr>'
        for what, name, path, sha, r in rows)
    out = ['<h2>Files checked, with their SHA-256</h2>', _scroll(
        '<table class="files"><tr>' + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"
        + body + "</table>")]
    items = field_items(rec) if rec is not None else []
    if items == [NO_FIELD]:
        out.append(f'<p class="note">Checked against: {esc(NO_FIELD)}.</p>')
    elif items:
        out.append('<p class="note">buffer: kept from each no-go zone; distance: the track\'s '
                   "least distance from the zone (0: it enters it); clearance: from the buffer "
                   "(negative: inside it), or inside the operating area's boundary.</p>")
    return "".join(out)


def _waypoints(mission, vehicle) -> str:
    """The waypoint table: one row per waypoint of the mission, numbered as the vehicle numbers
    them (its item numbers, which the findings carry), the mode and value of the leg that ends
    there, and the camera over that leg."""
    esc = html.escape
    if mission is None:
        return ("<h2>Waypoints</h2><p>No waypoint table: the file checked is no mission file "
                "(a survey plan); the report of the file `export` writes from it has one.</p>")
    camera = None
    if vehicle is not None and getattr(vehicle, "payload", None) is not None:
        camera = leg_imaging(mission, vehicle)
    head = ["item", "wp", "leg kind", "lat (°)", "lon (°)", "depth or altitude", "speed (m/s)",
            "camera", "along track (m)"]
    body = []
    for k, w in enumerate(mission.waypoints):
        if w.mode == "altitude":
            vert = f"altitude {_q('altitude_m', w.altitude_m)}"
        elif w.mode == "surface":
            vert = "surface"
        else:
            vert = f"depth {_q('depth_m', w.depth_m)}"
        cam = ("" if camera is None and w.imaging is None else
               "on" if (camera[k] if camera is not None else w.imaging) else "off")
        body.append(
            f'<tr data-wp="{k}">' + (_num("item", w.item) if w.item is not None else
                                     '<td class="num">-</td>')
            + f'<td class="num">{k}</td><td>{esc(w.kind)}</td>'
            f'<td class="num">{w.lat:.6f}</td><td class="num">{w.lon:.6f}</td>'
            f"<td>{esc(vert)}</td>"
            f'<td class="num">{esc(format_number("speed_m_s", w.speed_m_s))}</td>'
            f"<td>{cam}</td>"
            f'<td class="num">{esc(format_number("along_track_m", w.along_track_m))}</td></tr>')
    fmt = f" ({esc(mission.source_format)})" if getattr(mission, "source_format", None) else ""
    return (f"<h2>Waypoints{fmt}: {len(mission.waypoints)}</h2>"
            + _scroll('<table class="waypoints"><tr>' + "".join(f"<th>{esc(h)}</th>" for h in head)
                      + "</tr>" + "".join(body) + "</table>")
            + '<p class="note">item: the vehicle\'s own number (MAVLink mission item, COLA2 '
            "step); wp: the index in the replay. Depth or altitude, kind and camera: of the leg "
            "that ends at the waypoint.</p>")


def _totals(d, report) -> str:
    """Every number of the replay, with its unit (three tables side by side on paper)."""
    t = d.get("totals") or {}
    asked = {}
    for n, f in enumerate(report.findings, start=1):
        if f.rule in ("rise_too_steep", "descent_too_steep") and f.measured is not None:
            prev = asked.get(f.rule)
            if prev is None or f.measured > prev[0]:
                asked[f.rule] = (f.measured, n)
    notes, foot = {}, []
    for key, rule in (("max_rise_pct", "rise_too_steep"), ("max_descent_pct", "descent_too_steep")):
        if key in t:
            notes[key] = "*"
            if rule in asked:
                v, n = asked[rule]
                foot.append(f"{key}: the mission asks for {_q(key, v)} (finding #{n})")
    for k, v in t.items():
        if k.endswith("_s") and isinstance(v, (int, float)) and not isinstance(v, bool) \
                and abs(v) >= 60:
            notes.setdefault(k, f"({v / 60:.1f}{NBSP}min)")
    items = list(t.items())
    tables = "".join(_scroll(_kv_table(dict(part), notes)) for part in _split(items, 3))
    note = ""
    if "max_rise_pct" in t or "max_descent_pct" in t:
        note = ('<p class="note">* As flown in the replay: the vehicle climbs and dives no '
                "steeper than its limits, so these never exceed them"
                + (": " + "; ".join(foot) if foot else "") + ".</p>")
    return f'<h2>Totals of the replay</h2><div class="grid3">{tables}</div>{note}'


def _finding_records(d) -> str:
    fs = d.get("findings") or []
    if not fs:
        return ""
    cols = ("rule", "item", "waypoint", "along_track_m", "end_along_track_m", "lat", "lon",
            "easting", "northing", "measured", "limit")
    head = "".join(f"<th>{html.escape(c + (f' ({unit_of(c)})' if unit_of(c) else ''))}</th>"
                   for c in ("#",) + cols)
    body = []
    for n, f in enumerate(fs, start=1):
        unit = FINDING_UNITS.get(f.get("rule"), "m")
        cells = "".join(_num(c, f.get(c), unit if c in ("measured", "limit") else None)
                        if c != "rule" else f'<td class="rule">{html.escape(str(f.get(c)))}</td>'
                        for c in cols)
        extra = [k for k in f if k not in cols + ("severity", "message")]
        body.append(f'<tr class="{html.escape(str(f.get("severity", "")))}" data-finding="{n}">'
                    f'<td class="num">{n}</td>{cells}</tr>')
        for k in extra:  # keys a finding gains later: shown under it
            body.append(f'<tr data-finding="{n}"><td></td><th>{html.escape(k)}</th>'
                        f"{_cell(k, f.get(k))}</tr>")
    return ("<h2>Findings: their numbers</h2>"
            + _scroll(f"<table>{'<tr>' + head + '</tr>'}{''.join(body)}</table>"))


def _vehicle_profile(vehicle) -> str:
    """The vehicle profile's words (its limits are on page 1, its file in the files table)."""
    esc = html.escape
    _, texts = _limit_rows(vehicle)
    body = "".join(f'<tr><th>{esc(k)}</th><td class="path">{esc(str(v))}</td>'
                   f'<td class="unit">{esc(u)}</td></tr>' for k, v, u in texts)
    return f"<h2>Vehicle profile: {esc(vehicle.name)}</h2>{_scroll(f'<table>{body}</table>')}"


def _read_mission(mission_path):
    """The mission in ``mission_path`` read back (its waypoints as the vehicle numbers them),
    or None where it is no mission file (a survey plan)."""
    if not mission_path or not Path(mission_path).is_file():
        return None
    try:
        return formats.read(mission_path)
    except (AuvMissionError, ValueError, OSError):
        return None


# ------------------------------------------------------------------------------ the page
def render(report, bathymetry=None, vehicle=None, field=None, mission_path=None,
           made_at=None, profile_png=None, *, mission=None, forced=False, launch=None,
           recover=None) -> str:
    """The HTML text of the pre-dive report of ``report`` (a
    :class:`~auvmission.mission.findings.Report` with its replayed profile). ``profile_png``:
    the dive profile :func:`plot_profile` already drew for this report, embedded instead of
    drawing it again. ``mission``: the
    :class:`~auvmission.mission.model.Mission` replayed, for the waypoint table (default: read
    back from ``mission_path``); ``forced``: the file was written with ``export --force`` (True,
    or the words to say it with), marked in the verdict; ``launch``, ``recover``: the launch and
    recovery points (x, y in the bathymetry's CRS, as the validator took them), shown in lat/lon
    and on the map."""
    d = report.to_dict()
    made_at = made_at or _dt.datetime.now(_dt.timezone.utc)
    stamp = made_at.strftime("%Y-%m-%d %H:%M:%S UTC")
    esc = html.escape
    if mission is None:
        mission = _read_mission(mission_path)
    vehicle_file = _vehicle_file(vehicle)
    title = f"Pre-dive report: {d.get('mission') or 'mission'} for {d.get('vehicle')}"
    file_path = mission_path or d.get("source")
    sub = [f"mission file {esc(Path(str(file_path)).name) if file_path else 'n/a'}"]
    if bathymetry is not None:
        sub.append(f"bathymetry {esc(Path(str(bathymetry.source or '')).name)}")
    if vehicle_file is not None:
        sub.append(f"vehicle {esc(str(vehicle.name))} ({esc(vehicle_file['file'])})")
    sub.append(f"made {esc(stamp)}")
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>",
        _banner(d, forced),
        f"<h1>{esc(title)}</h1>",
        f'<p class="sub">{" &middot; ".join(sub)} (SHA-256 of each in the appendix)</p>',
        "<h2>Go / no-go</h2>",
        _go_no_go(d, report, mission, bathymetry, launch, recover),
    ]
    if report.profile is not None and bathymetry is not None:
        parts.append(_figure(
            _map_png(report, bathymetry, vehicle, field, launch, recover), "map of the track",
            "The replayed track over the bathymetry: drift corridor, no-go zones and operating "
            "area near it, launch and recovery points, findings numbered as in the table."))
    if report.profile is not None:
        data = (Path(profile_png).read_bytes() if profile_png is not None else
                _png_bytes(lambda p: plot_profile(report, p, overwrite=True)))
        parts.append(_figure(data, "dive profile",
                             "The dive profile: seafloor, vehicle depth and altitude along "
                             "track; findings numbered as in the table, shaded where they "
                             "hold."))
    parts.append(_findings(d))
    if vehicle is not None:
        parts.append(_limits(vehicle, vehicle_file))
    # ---- the appendix
    parts.append('<div class="appendix"><h1>Appendix</h1>')
    parts.append(_waypoints(mission, vehicle))
    parts.append(_files(d, mission_path, bathymetry, vehicle, vehicle_file))
    parts.append(_finding_records(d))
    parts.append(_totals(d, report))
    if vehicle is not None:
        parts.append(_vehicle_profile(vehicle))
    more = {k: v for k, v in d.items() if k not in SHOWN}
    for k, v in more.items():
        parts.append(f"<h2>{esc(str(k))}</h2>")
        parts.append(_scroll(_kv_table(v)) if isinstance(v, dict) else
                     _list(v, k) if isinstance(v, list) else
                     _scroll(f"<table><tr>{_cell(k, v)}<td class=\"unit\">"
                             f"{esc(unit_of(k))}</td></tr></table>"))
    parts.append("</div></body></html>")
    return "\n".join(parts) + "\n"


def write_report(path, report, bathymetry=None, vehicle=None, field=None, mission_path=None,
                 overwrite=False, made_at=None, profile_png=None, **kwargs):
    """Write :func:`render`'s page to ``path`` atomically (``kwargs``: :func:`render`'s
    keyword arguments: ``mission``, ``forced``, ``launch``, ``recover``)."""
    text = render(report, bathymetry, vehicle, field, mission_path, made_at, profile_png,
                  **kwargs)
    with atomic_write(path, overwrite) as fh:
        fh.write(text)
    return path
