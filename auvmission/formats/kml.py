"""KML 2.2 (Google Earth), written with lxml: the track plus one placemark per waypoint.

``Document`` holds the mission's ``name`` and an ``ExtendedData`` with ``crs`` and ``vehicle``;
a ``Placemark`` named ``track`` holds the LineString; each waypoint is a ``Placemark`` with a
``Point`` and an ``ExtendedData`` (``seq, kind, mode, depth_m, altitude_m, speed_m_s,
tolerance_m, along_track_m, eta_s``). Coordinates are ``lon,lat`` with 9 decimals, clamped to the
ground for display (depths live in the data, not in the KML altitude).

The reader takes the waypoint placemarks (those with a Point and a ``mode``) in ``seq`` order and
names the element and line of any error; the KML namespace may be missing or another version.
"""

from __future__ import annotations

import math

from lxml import etree

from ..core.errors import MissionFormatError
from ..core.geo import parse_crs
from ..mission.model import KINDS, MODES, Mission
from ._common import Format, check_lat_lon, check_mission_crs, fail, fdeg, fnum, stem, xml_root

NS = "http://www.opengis.net/kml/2.2"
FIELDS = ("seq", "kind", "mode", "depth_m", "altitude_m", "speed_m_s", "tolerance_m",
          "along_track_m", "eta_s")


def _sub(parent, tag, text=None):
    el = etree.SubElement(parent, f"{{{NS}}}{tag}")
    if text is not None:
        el.text = text
    return el


def _data(parent, items):
    ed = _sub(parent, "ExtendedData")
    for k, v in items:
        d = _sub(ed, "Data")
        d.set("name", k)
        _sub(d, "value", "" if v is None else str(v))


def write_text(mission: Mission, vehicle=None) -> str:
    if not mission.waypoints:
        raise MissionFormatError("the mission has no waypoints; nothing to write")
    root = etree.Element(f"{{{NS}}}kml", nsmap={None: NS})
    doc = _sub(root, "Document")
    _sub(doc, "name", mission.name)
    _data(doc, [("crs", mission.crs), ("vehicle", mission.vehicle or ""),
                ("length_m", fnum(mission.length_m, 3)), ("duration_s", fnum(mission.duration_s, 3))])
    track = _sub(doc, "Placemark")
    _sub(track, "name", "track")
    ls = _sub(track, "LineString")
    _sub(ls, "tessellate", "1")
    _sub(ls, "coordinates", " ".join(f"{fdeg(w.lon)},{fdeg(w.lat)},0" for w in mission.waypoints))
    for i, w in enumerate(mission.waypoints):
        pm = _sub(doc, "Placemark")
        _sub(pm, "name", f"{i} {w.kind}")
        value = (f"depth {w.depth_m:.2f} m" if w.mode == "depth" else
                 f"altitude {w.altitude_m:.2f} m" if w.mode == "altitude" else "surface")
        _sub(pm, "description", f"{w.kind}, {value}, {w.speed_m_s:g} m/s, ETA {w.eta_s:.0f} s")
        _data(pm, [("seq", i), ("kind", w.kind), ("mode", w.mode), ("depth_m", fnum(w.depth_m, 6)),
                   ("altitude_m", fnum(w.altitude_m, 6)), ("speed_m_s", fnum(w.speed_m_s, 6)),
                   ("tolerance_m", fnum(w.tolerance_m, 6)), ("along_track_m", fnum(w.along_track_m)),
                   ("eta_s", fnum(w.eta_s))])
        pt = _sub(pm, "Point")
        _sub(pt, "coordinates", f"{fdeg(w.lon)},{fdeg(w.lat)},0")
    body = etree.tostring(root, pretty_print=True, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body


def _local(el) -> str:
    return etree.QName(el).localname if isinstance(el.tag, str) else ""


def _kids(el, name):
    return [c for c in el if isinstance(c.tag, str) and _local(c) == name]


def _extended(el) -> dict:
    out = {}
    for ed in _kids(el, "ExtendedData"):
        for d in _kids(ed, "Data"):
            vals = _kids(d, "value")
            out[d.get("name")] = ((vals[0].text or "").strip() if vals else "", d)
    return out


def read_text(text: str, source: str = "mission.kml") -> Mission:
    data = text.encode("utf-8") if isinstance(text, str) else text
    if not data.strip():
        raise fail(source, "", "empty file", "expected a KML mission")
    parser = etree.XMLParser(resolve_entities=False, no_network=True)
    try:
        root = etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        msg = str(exc.msg).replace("\n", "")  # libxml2: "Invalid character...\n, line 6, column 3"
        raise fail(source, f"line {exc.lineno}", f"malformed XML ({msg})",
                   "the file may be truncated") from None
    if _local(root) != "kml":
        raise fail(source, f"<{_local(root)}> (line {root.sourceline})", "root element is not <kml>")
    docs = [e for e in root.iter() if _local(e) == "Document"]
    meta = _extended(docs[0]) if docs else {}
    name_el = _kids(docs[0], "name") if docs else []
    points = []
    for pm in (e for e in root.iter() if _local(e) == "Placemark"):
        pts = _kids(pm, "Point")
        ext = _extended(pm)
        if not pts or "mode" not in ext:
            continue
        points.append((pm, pts[0], ext))
    if not points:
        raise fail(source, f"<{_local(root)}> (line {root.sourceline})",
                   "no waypoint placemarks (a Point with ExtendedData mode)",
                   "export the mission with auvmission")

    def num(ext, key, pm, required=False):
        text, el = ext.get(key, ("", pm))
        if not text:
            if required:
                raise fail(source, f"Placemark (line {pm.sourceline}) Data {key}", "missing")
            return None
        try:
            v = float(text)
        except ValueError:
            raise fail(source, f"Data {key} (line {el.sourceline})", f"{text!r} is not a number") from None
        if not math.isfinite(v):
            raise fail(source, f"Data {key} (line {el.sourceline})", f"{text!r} is not a finite number")
        return v

    rows = []
    for pm, pt, ext in points:
        where = f"Placemark (line {pm.sourceline})"
        coords = _kids(pt, "coordinates")
        parts = (coords[0].text or "").strip().split(",") if coords else []
        try:
            lon, lat = float(parts[0]), float(parts[1])
        except (IndexError, ValueError):
            line = coords[0].sourceline if coords else pt.sourceline
            raise fail(source, f"<coordinates> (line {line})", "expected lon,lat[,alt]") from None
        check_lat_lon(lat, lon, source, where)
        mode = ext["mode"][0]
        if mode not in MODES:
            raise fail(source, f"Data mode (line {ext['mode'][1].sourceline})",
                       f"{mode!r} is not one of {', '.join(MODES)}")
        kind = ext.get("kind", ("survey", pm))[0] or "survey"
        if kind not in KINDS:
            raise fail(source, f"Data kind (line {ext['kind'][1].sourceline})",
                       f"{kind!r} is not one of {', '.join(KINDS)}")
        dep = num(ext, "depth_m", pm, mode == "depth")
        alt = num(ext, "altitude_m", pm, mode == "altitude")
        if mode == "depth" and dep <= 0 or mode == "altitude" and alt <= 0:
            raise fail(source, where, f"{mode} value is not positive")
        seq = num(ext, "seq", pm)
        spd, tol = num(ext, "speed_m_s", pm), num(ext, "tolerance_m", pm)
        rows.append((len(rows) if seq is None else seq,
                     dict(lat=lat, lon=lon, mode=mode, depth_m=dep, altitude_m=alt, kind=kind,
                          speed_m_s=math.nan if spd is None else spd,
                          tolerance_m=math.nan if tol is None else tol)))
    rows.sort(key=lambda r: r[0])
    crs = None
    if meta.get("crs", ("", None))[0]:
        text_crs, el = meta["crs"]
        try:
            crs = parse_crs(text_crs)
        except Exception:
            raise fail(source, f"Data crs (line {el.sourceline})", f"unknown CRS {text_crs[:40]!r}") from None
        check_mission_crs(crs, text_crs, source, f"Data crs (line {el.sourceline})")
    vehicle = meta.get("vehicle", ("", None))[0] or None
    name = (name_el[0].text or "").strip() if name_el else ""
    return Mission.from_lonlat([r for _, r in rows], crs=crs, vehicle=vehicle,
                               name=name or stem(source), source_format="kml")


def sniff(head: str) -> bool:
    """A KML document: XML whose root element is ``<kml>``."""
    return head.startswith("<") and xml_root(head) == "kml"


#: Depths and altitudes are written with 6 decimals.
FORMAT = Format("kml", (".kml",),  "KML for Google Earth", write_text, read_text, vehicle_loads=False,
                family="map", sniff=sniff, depth_precision_m=1e-6, order=50)

#: The registry's entries from this module (:mod:`auvmission.formats` finds them).
REGISTERED = (FORMAT,)
