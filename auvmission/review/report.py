"""The review as JSON and as one self-contained HTML page that opens offline and prints.

The page holds everything itself: CSS inline, the figures as inline SVG (the map of the planned
and the flown track, the images and the nearest cells of the clusters not visited, over the
bathymetry as an embedded ``data:`` PNG when it was given; the depth against time), no script,
no link and no file outside it. Each number is shown rounded, with its exact JSON value in
``data-value``.
"""

from __future__ import annotations

import base64
import datetime as _dt
import html
import io
import json
import math
from pathlib import Path

import numpy as np

from ..core.geo import crs_to_string
from ..core.io import atomic_write, sha256_file
from .analysis import Review

CSS = """
body { font-family: Helvetica, Arial, sans-serif; font-size: 10.5pt; color: #111; margin: 1.2em;
       max-width: 60em; -webkit-print-color-adjust: exact; print-color-adjust: exact; }
h1 { font-size: 15pt; margin: 0.2em 0; } h2 { font-size: 12pt; margin: 0.9em 0 0.3em; }
.banner { padding: 0.5em 0.8em; border-radius: 4px; color: white; font-size: 14pt;
          font-weight: bold; background: #2e7d32; }
.banner.short { background: #c62828; }
table { border-collapse: collapse; margin: 0.2em 0; }
td, th { border: 1px solid #bbb; padding: 1px 5px; vertical-align: top; text-align: left; }
th { background: #eee; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.missed td { background: #fde7e7; }
.facts td:first-child { font-weight: bold; white-space: nowrap; }
.hash { font-family: monospace; font-size: 8.5pt; word-break: break-all; }
.scroll { overflow-x: auto; }
figure { margin: 0.4em 0; } figure svg { width: 100%; height: auto; max-width: 46em; }
figcaption { font-size: 9pt; color: #444; }
ul.notes li { margin: 0.1em 0; }
@page { size: A4; margin: 11mm; }
@media print {
  body { margin: 0; font-size: 9pt; max-width: none; }
  figure, table.facts { break-inside: avoid; }
  .page2 { break-before: page; }
  td, th { padding: 0 3px; }
  .scroll { overflow: visible; }
}
"""

#: Colours of the figures (legible in grey print too: the lines differ in width and dash).
PLANNED, FLOWN, IMAGES, UNVISITED = "#555555", "#1565c0", "#ef6c00", "#c62828"
#: Most points drawn of a polyline (the rest are skipped evenly).
MAX_POINTS = 2500


# ------------------------------------------------------------------------------ values
def _num(v, digits=2) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if not math.isfinite(v):
        return str(v)
    return f"{v:.{digits}f}"


def _cell(v, digits=2) -> str:
    if isinstance(v, (int, float)) and not isinstance(v, bool) and v is not None:
        return (f'<td class="num" data-value="{html.escape(json.dumps(v))}">'
                f"{_num(v, digits)}</td>")
    if v is None:
        return "<td></td>"
    return f"<td>{html.escape(_num(v) if isinstance(v, bool) else str(v))}</td>"


def _facts(rows) -> str:
    body = "".join(f"<tr><td>{html.escape(k)}</td>"
                   + (v if v.startswith("<td") else f"<td>{v}</td>") + "</tr>" for k, v in rows)
    return f'<table class="facts">{body}</table>'


def _thin(a: np.ndarray, n: int = MAX_POINTS) -> np.ndarray:
    if len(a) <= n:
        return a
    idx = np.unique(np.linspace(0, len(a) - 1, n).round().astype(int))
    return a[idx]


def _nice(target: float) -> float:
    if not target > 0:
        return 1.0
    e = 10 ** math.floor(math.log10(target))
    for m in (1, 2, 5, 10):
        if m * e >= target:
            return m * e
    return 10 * e


# ------------------------------------------------------------------------------ figures
def _background(bathy, crs, view):
    """The bathymetry under the map's view as a data: PNG and its extent in the view's CRS, or
    None (another CRS than the mission's, or nothing of the raster in view)."""
    if bathy is None or crs_to_string(bathy.crs) != crs_to_string(crs):
        return None
    x0, x1, y0, y1 = view
    t = bathy.transform
    c0 = int(max(0, math.floor((x0 - t.c) / t.a)))
    c1 = int(min(bathy.cols, math.ceil((x1 - t.c) / t.a)))
    r0 = int(max(0, math.floor((y1 - t.f) / t.e)))
    r1 = int(min(bathy.rows, math.ceil((y0 - t.f) / t.e)))
    if c1 <= c0 or r1 <= r0:
        return None
    depth = bathy.depth[r0:r1, c0:c1]
    if not np.isfinite(depth).any():
        return None
    import matplotlib.image as mpimg
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    lo, hi = np.nanpercentile(depth, [1, 99])
    rgba = colormaps["Blues"](Normalize(lo - 0.5 * (hi - lo), hi + 1e-9)(depth))
    rgba[~np.isfinite(depth)] = (1, 1, 1, 0)
    rgba[..., 3] = np.where(np.isfinite(depth), 0.85, 0.0)
    buf = io.BytesIO()
    mpimg.imsave(buf, rgba, format="png")
    ext = (t.c + c0 * t.a, t.c + c1 * t.a, t.f + r1 * t.e, t.f + r0 * t.e)
    return ("data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii"), ext,
            (float(lo), float(hi)))


def map_svg(rev: Review, width: int = 720) -> str:
    """The map: planned and flown tracks, the images, the nearest unvisited cluster cells."""
    pts = [rev.mission_xy, rev.track_xy, rev.images_xy, rev.unvisited_xy]
    allp = np.vstack([p for p in pts if len(p)])
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = np.maximum((hi - lo) * 0.08, 10.0)
    lo, hi = lo - pad, hi + pad
    span = hi - lo
    height = int(round(width * span[1] / span[0]))
    height = int(np.clip(height, 240, 900))
    sx = width / span[0]
    sy = height / span[1]
    s = min(sx, sy)
    ox = (width - span[0] * s) / 2
    oy = (height - span[1] * s) / 2

    def tx(xy):
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.column_stack([ox + (xy[:, 0] - lo[0]) * s, height - oy - (xy[:, 1] - lo[1]) * s])

    def poly(xy, **attrs):
        p = tx(_thin(xy))
        a = " ".join(f'{k.replace("_", "-")}="{v}"' for k, v in attrs.items())
        return ('<polyline fill="none" ' + a + ' points="'
                + " ".join(f"{x:.1f},{y:.1f}" for x, y in p) + '"/>')

    out = [f'<svg viewBox="0 0 {width} {height + 40}" role="img" '
           f'aria-label="map of the planned and the flown track">',
           f'<rect x="0" y="0" width="{width}" height="{height}" fill="#f7f7f7"/>']
    bg = _background(rev.bathymetry, rev.crs, (lo[0], hi[0], lo[1], hi[1]))
    if bg is not None:
        uri, (ex0, ex1, ey0, ey1), _ = bg
        (px0, py1), (px1, py0) = tx([[ex0, ey0], [ex1, ey1]])
        out.append(f'<image x="{px0:.1f}" y="{py0:.1f}" width="{px1 - px0:.1f}" '
                   f'height="{py1 - py0:.1f}" preserveAspectRatio="none" href="{uri}"/>')
    if len(rev.mission_xy) > 1:
        out.append(poly(rev.mission_xy, stroke=PLANNED, stroke_width="1.2",
                        stroke_dasharray="5,3"))
    if len(rev.track_xy) > 1:
        out.append(poly(rev.track_xy, stroke=FLOWN, stroke_width="1.4"))
    for x, y in tx(_thin(rev.images_xy, 1500)):
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="1.3" fill="{IMAGES}" '
                   'fill-opacity="0.7"/>')
    items = rev.data["mission"]["items"]
    reached = rev.reached_t
    for k, (x, y) in enumerate(tx(rev.mission_xy)):
        if k == 0:
            out.append(f'<rect x="{x - 4:.1f}" y="{y - 4:.1f}" width="8" height="8" '
                       f'fill="white" stroke="{PLANNED}"/>')
            continue
        ok = np.isfinite(reached[k - 1])
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3" fill="{"white" if ok else UNVISITED}" '
                   f'stroke="{PLANNED}"><title>item {items[k]}'
                   f'{"" if ok else " (not reached)"}</title></circle>')
        out.append(f'<text x="{x + 4:.1f}" y="{y - 4:.1f}" font-size="9" fill="#333">'
                   f"{items[k]}</text>")
    for x, y in tx(rev.unvisited_xy):
        out.append(f'<path d="M{x:.1f},{y - 6:.1f} L{x + 5:.1f},{y + 4:.1f} L{x - 5:.1f},'
                   f'{y + 4:.1f} Z" fill="{UNVISITED}" stroke="black" stroke-width="0.6"/>')
    # scale bar and north
    bar = _nice(span[0] / 5)
    bx, by = 12, height - 14
    out.append(f'<line x1="{bx}" y1="{by}" x2="{bx + bar * s:.1f}" y2="{by}" stroke="black" '
               'stroke-width="2"/>')
    out.append(f'<text x="{bx}" y="{by - 4}" font-size="10">{bar:g} m</text>')
    out.append(f'<text x="{width - 18}" y="18" font-size="12" font-weight="bold">N</text>'
               f'<line x1="{width - 14}" y1="36" x2="{width - 14}" y2="22" stroke="black" '
               'stroke-width="1.5"/>')
    # legend
    ly = height + 24
    legend = [("line", FLOWN, "flown (AUTO)"), ("dash", PLANNED, "planned (NAV items)")]
    if rev.data["images"]["taken"] is not None:
        legend.append(("dot", IMAGES, f"images ({len(rev.images_xy)})"))
    if len(rev.unvisited_xy):
        legend.append(("tri", UNVISITED, "nearest cell of a cluster not visited"))
    x = 10
    for kind, colour, text in legend:
        if kind in ("line", "dash"):
            dash = ' stroke-dasharray="5,3"' if kind == "dash" else ""
            out.append(f'<line x1="{x}" y1="{ly - 4}" x2="{x + 22}" y2="{ly - 4}" '
                       f'stroke="{colour}" stroke-width="2"{dash}/>')
        elif kind == "dot":
            out.append(f'<circle cx="{x + 11}" cy="{ly - 4}" r="2.5" fill="{colour}"/>')
        else:
            out.append(f'<path d="M{x + 11},{ly - 10} L{x + 16},{ly} L{x + 6},{ly} Z" '
                       f'fill="{colour}"/>')
        out.append(f'<text x="{x + 27}" y="{ly}" font-size="10">{html.escape(text)}</text>')
        x += 40 + 6 * len(text)
    out.append("</svg>")
    return "".join(out)


def profile_svg(rev: Review, width: int = 720, height: int = 260) -> str:
    """Depth against time since the AUTO start: flown, commanded, the items reached, images."""
    t, d, c = rev.track_t, rev.track_depth, rev.track_commanded
    if not len(t):
        return ""
    left, right, top, bottom = 46, 10, 14, 30
    t1 = float(max(t.max(), 1.0))
    dmax = float(max(np.nanmax(d), np.nanmax(np.where(np.isfinite(c), c, 0.0)), 1.0)) * 1.05
    w, h = width - left - right, height - top - bottom

    def px(tt, dd):
        return left + np.asarray(tt) / t1 * w, top + np.asarray(dd) / dmax * h

    out = [f'<svg viewBox="0 0 {width} {height}" role="img" aria-label="depth against time">',
           f'<rect x="{left}" y="{top}" width="{w}" height="{h}" fill="#fafafa" stroke="#999"/>']
    for tick in np.arange(0, dmax, _nice(dmax / 5)):
        _, y = px(0, tick)
        out.append(f'<line x1="{left - 3}" y1="{y:.1f}" x2="{left + w}" y2="{y:.1f}" '
                   f'stroke="#ddd"/><text x="{left - 5}" y="{y + 3:.1f}" font-size="9" '
                   f'text-anchor="end">{tick:g}</text>')
    step = _nice(t1 / 8)
    for tick in np.arange(0, t1 + 1e-9, step):
        x, _ = px(tick, 0)
        out.append(f'<text x="{x:.1f}" y="{top + h + 12}" font-size="9" text-anchor="middle">'
                   f'{tick:g}</text>')
    out.append(f'<text x="{left + w / 2}" y="{height - 4}" font-size="10" text-anchor="middle">'
               "seconds since the AUTO start</text>"
               f'<text x="10" y="{top + h / 2}" font-size="10" transform="rotate(-90 10 '
               f'{top + h / 2})" text-anchor="middle">depth (m)</text>')
    for rt in rev.reached_t[np.isfinite(rev.reached_t)]:
        x, _ = px(rt, 0)
        out.append(f'<line x1="{x:.1f}" y1="{top}" x2="{x:.1f}" y2="{top + h}" stroke="#bbb" '
                   'stroke-width="0.6"/>')
    for it in _thin(rev.images_t, 1500):
        x, _ = px(it, 0)
        out.append(f'<line x1="{x:.1f}" y1="{top}" x2="{x:.1f}" y2="{top + 4}" stroke="{IMAGES}" '
                   'stroke-width="0.6"/>')
    ok = np.isfinite(c)
    if ok.any():
        # the commanded depth, broken where it is not defined
        runs = np.split(np.flatnonzero(ok), np.flatnonzero(np.diff(np.flatnonzero(ok)) > 1) + 1)
        for r in runs:
            xs, ys = px(t[r], c[r])
            pts = _thin(np.column_stack([xs, ys]))
            out.append(f'<polyline fill="none" stroke="{PLANNED}" stroke-width="1.2" '
                       'stroke-dasharray="5,3" points="'
                       + " ".join(f"{a:.1f},{b:.1f}" for a, b in pts) + '"/>')
    xs, ys = px(t, d)
    pts = _thin(np.column_stack([xs, ys]))
    out.append(f'<polyline fill="none" stroke="{FLOWN}" stroke-width="1.4" points="'
               + " ".join(f"{a:.1f},{b:.1f}" for a, b in pts) + '"/>')
    out.append("</svg>")
    return "".join(out)


# ------------------------------------------------------------------------------ the page
LEG_COLUMNS = (("leg", "leg", 0), ("from_item", "from", 0), ("to_item", "to item", 0),
               ("kind", "kind", 0), ("length_m", "length m", 1),
               ("commanded_depth_m", "depth m", 2), ("reached_s", "reached s", 1),
               ("time_s", "time s", 1), ("samples", "samples", 0),
               ("xtrack_max_m", "cross-track max m", 2), ("xtrack_p95_m", "p95 m", 2),
               ("depth_error_max_m", "depth error max m", 2), ("depth_error_p95_m", "p95 m", 2),
               ("images", "images", 0))


def _legs_table(legs) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for _, h, _ in LEG_COLUMNS)
    body = []
    for leg in legs:
        cls = "" if leg["reached"] else ' class="missed"'
        body.append(f"<tr{cls}>" + "".join(_cell(leg.get(k), dg) for k, _, dg in LEG_COLUMNS)
                    + "</tr>")
    return f'<div class="scroll"><table><tr>{head}</tr>{"".join(body)}</table></div>'


def _file_hash(path) -> str:
    p = Path(str(path)) if path else None
    return sha256_file(p) if p is not None and p.is_file() else "(not a file)"


def render(rev: Review, made_at=None) -> str:
    """The HTML text of the review page."""
    d = rev.to_dict()
    esc = html.escape
    made_at = made_at or _dt.datetime.now(_dt.timezone.utc)
    log, mis, prog, tim, tr = d["log"], d["mission"], d["progress"], d["timing"], d["track"]
    im, en, pr, cov = d["images"], d["energy"], d.get("prediction"), d.get("coverage")
    title = f"Dive review: {Path(str(log['path'])).name} against {Path(str(mis['path'])).name}"
    complete = prog["reached"] == prog["nav_items"]
    banner = [prog["text"] + " reached", f"{tim['duration_s'] / 60:.2f} min flown"]
    if im["taken"] is not None:
        banner.append(f"{im['taken']} images" + (f" of {im['planned']} planned"
                                                  if im.get("planned") is not None else ""))
    parts = [
        "<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{esc(title)}</title><style>{CSS}</style></head><body>",
        f'<div class="banner{"" if complete else " short"}">{esc(" · ".join(banner))}</div>',
        f"<h1>{esc(title)}</h1>",
        _facts([("log", esc(str(log["path"]))), ("log kind", esc(log["kind"])),
                ("log SHA-256", f'<span class="hash">{esc(_file_hash(log["path"]))}</span>'),
                ("firmware", esc(str(log.get("firmware") or "not in the log"))),
                ("clock", esc(log["clock"])),
                ("AUTO start", _cell(log["auto_start_log_s"], 3)),
                ("mission", esc(str(mis["path"]))),
                ("mission SHA-256", f'<span class="hash">{esc(_file_hash(mis["path"]))}</span>'),
                ("mission format", esc(str(mis.get("format") or ""))),
                ("made", esc(made_at.strftime("%Y-%m-%d %H:%M:%S UTC")))]),
        "<h2>Flown against planned</h2>",
        _facts([("NAV items reached", esc(prog["text"])
                 + (f" (not reached: {esc(', '.join(str(i) for i in prog['not_reached']))})"
                    if prog["not_reached"] else "")),
                ("flown duration s", _cell(tim["duration_s"], 1)),
                ("ends at", esc(tim["end"])),
                ("surfacing started s", _cell(tim.get("surfacing_started_s"), 1)),
                ("at the surface s", _cell(tim.get("surfaced_s"), 1)),
                ("predicted duration s", _cell(tim.get("predicted_s"), 1)),
                ("flown % of predicted", _cell(tim.get("flown_pct_of_predicted"), 1)),
                ("horizontal track m", _cell(tr["horizontal_m"], 1)),
                ("max depth m", _cell(tr["max_depth_m"], 2)),
                ("cross-track error max / p95 / p99 m",
                 " / ".join(_num(tr[k]) for k in ("xtrack_max_m", "xtrack_p95_m",
                                                   "xtrack_p99_m"))),
                ("depth error max / p95 / p99 m",
                 " / ".join(_num(tr[k]) for k in ("depth_error_max_m", "depth_error_p95_m",
                                                   "depth_error_p99_m")))]),
        f'<figure>{map_svg(rev)}<figcaption>The planned track (dashed, NAV items numbered as '
        "the vehicle numbers them; red: not reached) and the flown one in AUTO, the images "
        "where the camera reported them"
        + (", the nearest cell of each feature-space cluster not visited" if len(rev.unvisited_xy)
           else "")
        + (", over the bathymetry (darker: deeper)" if rev.bathymetry is not None else "")
        + f". Easting and northing in {esc(str(rev.crs))}.</figcaption></figure>",
        f"<figure>{profile_svg(rev)}<figcaption>Depth against time: flown (solid), commanded "
        "at the vehicle's place along each leg (dashed), the moments NAV items were reached "
        "(grey lines), the images (orange ticks).</figcaption></figure>",
        '<div class="page2">',
        "<h2>Legs</h2>", _legs_table(d["legs"]),
        "<h2>Images</h2>",
    ]
    if im["taken"] is None:
        parts.append("<p>The log has no camera events.</p>")
    else:
        parts.append(_facts([
            ("taken (in AUTO)", _cell(im["taken"])), ("in the log", _cell(im.get("in_log"))),
            ("planned", _cell(im.get("planned"))),
            ("planned from", esc(str(im.get("planned_from") or "give --vehicle"))),
            ("planned by the mission's camera commands", _cell(im.get("planned_mission_commands"))),
            ("planned by the profile", _cell(im.get("planned_profile"))),
            ("first / last s", f"{_num(im.get('first_s'), 1)} / {_num(im.get('last_s'), 1)}"),
            ("median / max spacing m",
             f"{_num(im.get('median_gap_m'))} / {_num(im.get('max_gap_m'))}")]))
    parts.append("<h2>Energy</h2>")
    parts.append(_facts([("used Wh", _cell(en.get("used_wh"), 1)),
                         ("used mAh", _cell(en.get("used_mah"), 0)),
                         ("from", esc(str(en.get("source") or "the log has no battery data"))),
                         ("validator's prediction Wh", _cell(en.get("predicted_wh"), 1)),
                         ("used % of predicted", _cell(en.get("used_pct_of_predicted"), 1))]))
    if pr:
        parts.append("<h2>Validator's prediction</h2>")
        parts.append(_facts([(k, _cell(v, 1) if not isinstance(v, str) else esc(v))
                             for k, v in pr.items()]))
    if cov:
        parts.append("<h2>Feature-space coverage (held-out fits)</h2>")
        fl, pl = cov["flown"], cov.get("planned") or {}
        rows = [("fits", _cell(cov["n_fits"])), ("space seed (never a fit's)",
                                                  _cell(cov["space_seed"])),
                ("M_K flown", f"{_num(fl['m_k'])} ± {_num(fl['m_k_std'])}"),
                ("M_K planned", f"{_num(pl.get('m_k'))} ± {_num(pl.get('m_k_std'))}"),
                ("M_C flown", f"{_num(fl['m_c'])} ± {_num(fl['m_c_std'])}"),
                ("M_C planned", f"{_num(pl.get('m_c'))} ± {_num(pl.get('m_c_std'))}"),
                ("clusters not visited per fit",
                 esc(", ".join(str(n) for n in cov["unvisited_per_fit"])))]
        parts.append(_facts(rows))
        unvisited = [(f["fit"], c) for f in cov["fits"] for c in f["clusters"]]
        if unvisited:
            head = "".join(f"<th>{h}</th>" for h in ("fit", "cluster", "distance m", "lat",
                                                      "lon"))
            body = "".join("<tr>" + _cell(fit) + _cell(c["cluster"]) + _cell(c["distance_m"], 0)
                           + _cell(c["lat"], 7) + _cell(c["lon"], 7) + "</tr>"
                           for fit, c in sorted(unvisited,
                                                key=lambda fc: (fc[1]["distance_m"] is None,
                                                                fc[1]["distance_m"] or 0)))
            parts.append("<p>The nearest cell of each cluster no flown sample falls in:</p>"
                         f'<div class="scroll"><table><tr>{head}</tr>{body}</table></div>')
        else:
            parts.append("<p>Every cluster of every fit has a flown sample.</p>")
    if d.get("notes"):
        parts.append("<h2>Notes</h2><ul class=\"notes\">"
                     + "".join(f"<li>{esc(n)}</li>" for n in d["notes"]) + "</ul>")
    parts.append("</div></body></html>")
    return "\n".join(parts) + "\n"


def write_html(path, rev: Review, overwrite: bool = False, made_at=None):
    """Write :func:`render`'s page to ``path`` atomically."""
    text = render(rev, made_at)
    with atomic_write(path, overwrite) as fh:
        fh.write(text)
    return path


def to_json(rev: Review) -> str:
    return json.dumps(rev.to_dict(), indent=1, allow_nan=False)


def write_json(path, rev: Review, overwrite: bool = False):
    """Write the review's JSON to ``path`` atomically."""
    with atomic_write(path, overwrite) as fh:
        fh.write(to_json(rev) + "\n")
    return path
