"""The pre-dive report: one self-contained HTML file a pilot opens offline and prints.

Built from the same dict ``validate --json`` writes (:meth:`auvmission.mission.findings.Report.to_dict`):
the verdict first, the map of the track over the bathymetry (zones, drift corridor, findings
marked) and the dive profile as inline base64 PNGs from :mod:`auvmission.plot`, the findings with
their places, the vehicle limits used, the SHA-256 of the mission file and of the bathymetry and
the time it was made, and what the track was checked against (the operating area and each no-go
zone, its file and that file's SHA-256, the buffer and the track's least clearance). Every key of the dict is rendered, whatever it holds (a section per
top-level key not shown above it, nested tables for nested dicts, a table for a list of dicts), so
numbers added to the report later appear without changes here. Each number is shown rounded, with
its exact JSON value in ``data-value``. No script, no stylesheet, no image or link outside the
file: CSS inline, images ``data:``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import json
import math
import tempfile
from pathlib import Path

import numpy as np

from ..motion.field import Drift, drift_corridor
from ..core.io import atomic_write, sha256_file
from ..mission.findings import NO_FIELD, field_items
from ..plot import plot_paths, plot_profile

#: Keys of the report dict shown in their own sections (everything else: "More numbers").
SHOWN = ("verdict", "mission", "vehicle", "source", "errors", "warnings", "totals", "findings",
         "field")
#: Columns of the findings table, in order (any other key of a finding follows them).
FINDING_COLUMNS = ("severity", "rule", "item", "waypoint", "along_track_m", "end_along_track_m", "lat",
                   "lon", "easting", "northing", "measured", "limit", "message")

CSS = """
body { font-family: Helvetica, Arial, sans-serif; font-size: 10.5pt; color: #111; margin: 1.2em; }
h1 { font-size: 15pt; margin: 0.2em 0; } h2 { font-size: 12pt; margin: 0.9em 0 0.3em; }
.verdict { padding: 0.5em 0.8em; border-radius: 4px; color: white; font-size: 16pt;
           font-weight: bold; }
.PASS { background: #2e7d32; } .FAIL { background: #c62828; }
table { border-collapse: collapse; margin: 0.2em 0; }
td, th { border: 1px solid #bbb; padding: 1px 5px; vertical-align: top; text-align: left; }
th { background: #eee; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.error td { background: #fde7e7; } tr.warning td { background: #fff4e0; }
.facts td:first-child { font-weight: bold; white-space: nowrap; }
.hash { font-family: monospace; font-size: 8.5pt; word-break: break-all; }
figure { margin: 0.4em 0; } figure img { max-width: 100%; max-height: 118mm; }
figcaption { font-size: 9pt; color: #444; }
.cols { display: flex; gap: 1.2em; flex-wrap: wrap; align-items: flex-start; }
@page { size: A4; margin: 11mm; }
@media print {
  body { margin: 0; font-size: 9pt; }
  figure, table.facts, .limits { break-inside: avoid; }
  figure img { max-height: 105mm; }
  .page2 { break-before: page; }
  td, th { padding: 0 3px; }
}
"""


# ------------------------------------------------------------------------------ values
def _fmt_number(key, v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        return str(v)
    if key in ("lat", "lon") or str(key).endswith(("_lat", "_lon")):
        return f"{v:.7f}"
    if abs(v) >= 1e5:
        return f"{v:.0f}"
    return f"{v:.6g}"


def _cell(key, v) -> str:
    """One table cell of a value from the report dict (nested structures as nested tables)."""
    if isinstance(v, dict):
        return f"<td>{_dict_table(v)}</td>"
    if isinstance(v, list):
        return f"<td>{_list(v, key)}</td>"
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        exact = json.dumps(v)
        return f'<td class="num" data-value="{html.escape(exact)}">{_fmt_number(key, v)}</td>'
    if v is None:
        return "<td></td>"
    return f"<td>{html.escape(str(v))}</td>"


def _dict_table(d, cls="") -> str:
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th>{_cell(k, v)}</tr>" for k, v in d.items())
    return f'<table class="{cls}">{rows}</table>'


def _list(values, key="") -> str:
    if values and all(isinstance(v, dict) for v in values):
        return _records_table(values)
    return "<table><tr>" + "".join(_cell(key, v) for v in values) + "</tr></table>"


def _records_table(records, first=()) -> str:
    cols = [c for c in first if any(c in r for r in records)]
    for r in records:
        cols += [k for k in r if k not in cols]
    head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
    body = []
    for r in records:
        sev = r.get("severity", "")
        cells = "".join(_cell(c, r.get(c)) for c in cols)
        body.append(f'<tr class="{html.escape(str(sev))}">{cells}</tr>')
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _checked(rec) -> str:
    """The "Checked against" section: the report's ``field`` record (the operating area and
    every no-go zone: its file, that file's SHA-256, the buffer and the track's clearance) as
    the text says it and as a table of the exact numbers."""
    esc = html.escape
    items = field_items(rec)
    out = ["<h2>Checked against</h2>"]
    if items == [NO_FIELD]:
        return out[0] + f'<p class="checked">None: {esc(NO_FIELD)}.</p>'
    out.append('<p class="checked">' + "<br>".join(esc(it) for it in items) + "</p>")
    rows = []
    if rec.get("area") is not None:
        rows.append(("operating area", "", rec["area"]))
    rows += [("no-go zone", z.get("name"), z) for z in rec.get("zones") or []]
    head = ("", "name", "file", "SHA-256", "buffer_m", "distance_m", "clearance_m")
    body = "".join(
        f"<tr><td>{esc(what)}</td><td>{esc(str(name or ''))}</td>"
        f"<td>{esc(str(r.get('source') or ''))}</td>"
        f'<td><span class="hash">{esc(str(r.get("sha256") or "unknown"))}</span></td>'
        + "".join(_cell(k, r.get(k)) for k in head[4:]) + "</tr>"
        for what, name, r in rows)
    return "".join(out) + ('<table class="checked"><tr>'
                           + "".join(f"<th>{esc(h)}</th>" for h in head) + f"</tr>{body}</table>")


# ------------------------------------------------------------------------------ figures
def _png_data(draw) -> str:
    """``draw(path)`` writes a PNG; its bytes as a data: URI."""
    with tempfile.TemporaryDirectory(prefix="auvmission-report-") as tmp:
        p = Path(tmp) / "figure.png"
        draw(p)
        return "data:image/png;base64," + base64.b64encode(p.read_bytes()).decode("ascii")


def _map(report, bathymetry, vehicle, field):
    prof = report.profile
    xy = np.column_stack([prof.x, prof.y])
    name = report.mission_name or "mission"
    corridors = {}
    corridor = drift_corridor(xy, Drift.of(vehicle)) if vehicle is not None else None
    if corridor is not None:
        corridors[name] = corridor
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = np.maximum((hi - lo) * 0.2, 100.0)
    view = (lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1])
    marks = [(f.easting, f.northing, f.severity) for f in report.findings
             if f.easting is not None and f.northing is not None]
    return _png_data(lambda p: plot_paths(
        bathymetry, {name: xy}, p, field=field, corridors=corridors, view=view, marks=marks,
        title=f"{report.verdict}: {name} over the bathymetry", overwrite=True))


def _profile(report, png=None):
    """The dive profile as a data: URI: drawn here, or the bytes of ``png`` (the same figure,
    already drawn by ``validate --profile``)."""
    if png is not None:
        return "data:image/png;base64," + base64.b64encode(Path(png).read_bytes()).decode("ascii")
    return _png_data(lambda p: plot_profile(report, p, overwrite=True))


# ------------------------------------------------------------------------------ the page
def render(report, bathymetry=None, vehicle=None, field=None, mission_path=None,
           made_at=None, profile_png=None) -> str:
    """The HTML text of the pre-dive report of ``report`` (a :class:`~auvmission.mission.findings.Report`
    with its replayed profile). ``profile_png``: the dive profile :func:`plot_profile` already
    drew for this report, embedded instead of drawing it again."""
    d = report.to_dict()
    made_at = made_at or _dt.datetime.now(_dt.timezone.utc)
    stamp = made_at.strftime("%Y-%m-%d %H:%M:%S UTC")
    esc = html.escape
    verdict = d.get("verdict", "")
    title = f"Pre-dive report: {d.get('mission') or 'mission'} for {d.get('vehicle')}"
    file_path = mission_path or d.get("source")
    facts = [("mission file", esc(str(file_path or ""))),
             ("mission file SHA-256", f'<span class="hash">'
              f'{esc(sha256_file(file_path)) if file_path and Path(file_path).is_file() else "(not a file)"}'
              "</span>")]
    if bathymetry is not None:
        facts += [("bathymetry", esc(str(bathymetry.source or ""))),
                  ("bathymetry SHA-256", f'<span class="hash">{esc(str(bathymetry.sha256 or ""))}</span>')]
    facts += [("vehicle", esc(str(d.get("vehicle", "")))), ("made", esc(stamp))]
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>",
        f'<div class="verdict {esc(verdict)}">{esc(verdict)}: {d.get("errors", 0)} error(s), '
        f'{d.get("warnings", 0)} warning(s)</div>',
        f"<h1>{esc(title)}</h1>",
        '<table class="facts">' + "".join(f"<tr><td>{k}</td><td>{v}</td></tr>" for k, v in facts)
        + "</table>",
    ]
    if "field" in d:
        parts.append(_checked(d["field"]))
    if report.profile is not None and bathymetry is not None:
        parts.append(f'<figure><img alt="map of the track" src="{_map(report, bathymetry, vehicle, field)}">'
                     "<figcaption>The replayed track (turn arcs included) over the bathymetry, "
                     "with the drift corridor, the operating area and no-go zones, and the "
                     "findings marked (errors red, warnings orange).</figcaption></figure>")
    if report.profile is not None:
        parts.append(f'<figure><img alt="dive profile" src="{_profile(report, profile_png)}">'
                     "<figcaption>The dive profile along track: seafloor, vehicle depth and "
                     "altitude, findings marked.</figcaption></figure>")
    parts.append('<div class="page2">')
    parts.append(f"<h2>Findings ({len(d.get('findings', []))})</h2>")
    if d.get("findings"):
        parts.append(_records_table(d["findings"], FINDING_COLUMNS))
    else:
        parts.append("<p>None: every check passed.</p>")
    parts.append('<div class="cols"><div>')
    parts.append("<h2>Totals of the replay</h2>" + _dict_table(d.get("totals", {})))
    parts.append("</div>")
    if vehicle is not None:
        rows = "".join(f"<tr><th>{esc(k)}</th><td>{esc(str(v))}</td><td>{esc(u)}</td></tr>"
                       for k, v, u in vehicle.describe())
        parts.append(f'<div class="limits"><h2>Vehicle limits used</h2><table>{rows}</table></div>')
    parts.append("</div>")
    more = {k: v for k, v in d.items() if k not in SHOWN}
    for k, v in more.items():
        parts.append(f"<h2>{esc(str(k))}</h2>")
        parts.append(_dict_table(v) if isinstance(v, dict) else
                     _list(v, k) if isinstance(v, list) else
                     f"<table><tr>{_cell(k, v)}</tr></table>")
    parts.append("<h2>Report</h2>" + _dict_table({k: d[k] for k in SHOWN[:6] if k in d}))
    parts.append("</div></body></html>")
    return "\n".join(parts) + "\n"


def write_report(path, report, bathymetry=None, vehicle=None, field=None, mission_path=None,
                 overwrite=False, made_at=None, profile_png=None):
    """Write :func:`render`'s page to ``path`` atomically."""
    text = render(report, bathymetry, vehicle, field, mission_path, made_at, profile_png)
    with atomic_write(path, overwrite) as fh:
        fh.write(text)
    return path
