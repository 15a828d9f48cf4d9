"""CSV waypoints: one header row, one waypoint per row, the CRS stated on every row.

Columns: ``seq, kind, mode, lat, lon`` (``crs="latlon"``, the default, WGS 84 degrees with 9
decimals) or ``seq, kind, mode, easting_m, northing_m`` (``crs="utm"``: the mission's UTM zone, or
the zone of its first waypoint; or ``crs="EPSG:n"``), then ``crs, depth_m, altitude_m, speed_m_s,
tolerance_m, along_track_m, eta_s, imaged`` (``true`` where the imaging payload is on over the
leg that ends at the row, ``false`` where it is off, empty where not known). The value a mode does
not use is left empty.

The reader takes any column order and ignores unknown columns. It needs a position (lat/lon, or
easting/northing with a ``crs`` column) and, for each row, a mode or a depth/altitude to infer it
from; ``kind`` is inferred when missing; along-track distance and ETA are recomputed. Errors name
the line.
"""

from __future__ import annotations

import csv as _csv
import io
import math

from ..core.errors import InputError, MissionFormatError
from ..core.geo import crs_to_string, parse_crs, transform_xy, utm_crs_for_lonlat, WGS84
from ..mission.model import MODES, KINDS, Mission
from ._common import (Format, M_DECIMALS, assign_kinds, check_lat_lon, check_mission_crs, fail,
                      fdeg, fnum, stem)

TAIL = ("crs", "depth_m", "altitude_m", "speed_m_s", "tolerance_m", "along_track_m", "eta_s",
        "imaged")
#: Values of the ``imaged`` column (empty: not known).
_BOOL = {"true": True, "1": True, "yes": True, "false": False, "0": False, "no": False}
ALIASES = {
    "lat": ("lat", "latitude", "lat_deg"),
    "lon": ("lon", "lng", "long", "longitude", "lon_deg"),
    "easting": ("easting_m", "easting", "x", "x_m"),
    "northing": ("northing_m", "northing", "y", "y_m"),
    "depth": ("depth_m", "depth"),
    "altitude": ("altitude_m", "altitude"),
    "speed": ("speed_m_s", "speed"),
    "tolerance": ("tolerance_m", "tolerance"),
}


def resolve_crs(mission: Mission, crs):
    """The CRS a CSV is written in: None for WGS 84 lat/lon, else a projected pyproj CRS."""
    text = "latlon" if crs is None else str(crs).strip()
    if text.lower() in ("latlon", "lonlat", "wgs84", "epsg:4326", "4326"):
        return None
    if text.lower() == "utm":
        own = parse_crs(mission.crs)
        if own.utm_zone:
            return own
        w = mission.waypoints[0]
        return utm_crs_for_lonlat(w.lon, w.lat)
    try:
        c = parse_crs(text)
    except InputError:
        raise InputError(f"--crs {text[:40]!r}: give latlon, utm or EPSG:n") from None
    if c.is_geographic:
        if c.to_epsg() == 4326:
            return None
        raise InputError(f"--crs {text[:40]!r} is geographic; give latlon for WGS 84, utm or a projected EPSG:n")
    return c


def write_text(mission: Mission, vehicle=None, crs="latlon") -> str:
    if not mission.waypoints:
        raise MissionFormatError("the mission has no waypoints; nothing to write")
    c = resolve_crs(mission, crs)
    buf = io.StringIO()
    wr = _csv.writer(buf, lineterminator="\n")
    pos = ("lat", "lon") if c is None else ("easting_m", "northing_m")
    wr.writerow(("seq", "kind", "mode") + pos + TAIL)
    ll = mission.lonlat()
    if c is None:
        crs_text = "EPSG:4326"
        cols = [(fdeg(lat), fdeg(lon)) for lon, lat in ll]
    else:
        crs_text = crs_to_string(c)
        e, n = transform_xy(WGS84, c, ll[:, 0], ll[:, 1])
        cols = [(fnum(a), fnum(b)) for a, b in zip(e, n)]
    for i, (w, (a, b)) in enumerate(zip(mission.waypoints, cols)):
        wr.writerow((i, w.kind, w.mode, a, b, crs_text, fnum(w.depth_m), fnum(w.altitude_m),
                     fnum(w.speed_m_s), fnum(w.tolerance_m), fnum(w.along_track_m),
                     fnum(w.eta_s), "" if w.imaging is None else str(bool(w.imaging)).lower()))
    return buf.getvalue()


def _col(header, key):
    for name in ALIASES[key]:
        if name in header:
            return header[name]
    return None


def _num(row, idx, source, where, what, required=False):
    if idx is None or idx >= len(row) or not row[idx].strip():
        if required:
            raise fail(source, where, f"no {what}")
        return None
    t = row[idx].strip()
    try:
        v = float(t)
    except ValueError:
        raise fail(source, where, f"{what} {t!r} is not a number") from None
    if not math.isfinite(v):
        raise fail(source, where, f"{what} {t!r} is not a finite number")
    return v


def read_text(text: str, source: str = "mission.csv") -> Mission:
    text = text.lstrip("\ufeff")
    reader = _csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except _csv.Error as exc:  # a field over the csv module's limit of 131072 characters
        raise fail(source, f"line {reader.line_num}", f"not readable as CSV ({exc})",
                   "expected a header row and one row per waypoint") from None
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    if not numbered:
        raise fail(source, "", "empty file", "expected a header row and one row per waypoint")
    hline, hrow = numbered[0]
    header = {h.strip().lower(): k for k, h in enumerate(hrow)}
    ilat, ilon = _col(header, "lat"), _col(header, "lon")
    ie, inn = _col(header, "easting"), _col(header, "northing")
    icrs = header.get("crs")
    latlon = ilat is not None and ilon is not None
    if not latlon and (ie is None or inn is None):
        raise fail(source, f"line {hline}", "header has neither lat, lon nor easting_m, northing_m columns",
                   "the first row must name the columns")
    if not latlon and icrs is None:
        raise fail(source, f"line {hline}", "easting/northing without a crs column",
                   "add a crs column (EPSG:n) to every row")
    imode, ikind = header.get("mode"), header.get("kind")
    idep, ialt = _col(header, "depth"), _col(header, "altitude")
    ispd, itol = _col(header, "speed"), _col(header, "tolerance")
    iimg = header.get("imaged")
    if len(numbered) < 2:
        raise fail(source, "", "no waypoint rows after the header", "the file may be truncated")
    width = len(hrow)
    records = []
    crs_seen = None
    notes = []
    for n, r in numbered[1:]:
        where = f"line {n}"
        if len(r) != width:
            raise fail(source, where, f"{len(r)} fields, the header has {width}",
                       "the file may be truncated or hand-edited")
        crs_text = r[icrs].strip() if icrs is not None else "EPSG:4326"
        if crs_seen is None:
            crs_seen = crs_text
            try:
                file_crs = parse_crs(crs_text)
            except InputError:
                raise fail(source, where, f"unknown crs {crs_text[:40]!r}", "give EPSG:n") from None
            check_mission_crs(file_crs, crs_text, source, where)
        elif crs_text != crs_seen:
            raise fail(source, where, f"crs {crs_text!r} differs from {crs_seen!r} on the first row",
                       "write every row in one CRS")
        if latlon:
            a = _num(r, ilat, source, where, "lat", True)
            b = _num(r, ilon, source, where, "lon", True)
            if file_crs.is_geographic and file_crs.to_epsg() not in (4326, None):
                b, a = (float(v) for v in transform_xy(file_crs, WGS84, b, a))
            lat, lon = a, b
        else:
            e = _num(r, ie, source, where, "easting", True)
            nn = _num(r, inn, source, where, "northing", True)
            lon, lat = (float(v) for v in transform_xy(file_crs, WGS84, e, nn))
        check_lat_lon(lat, lon, source, where)
        dep = _num(r, idep, source, where, "depth_m")
        alt = _num(r, ialt, source, where, "altitude_m")
        mode = r[imode].strip().lower() if imode is not None and r[imode].strip() else None
        if mode is None:
            mode = "altitude" if alt is not None else ("surface" if not dep else "depth")
        if mode not in MODES:
            raise fail(source, where, f"mode {mode!r} is not one of {', '.join(MODES)}")
        if mode == "depth" and not (dep is not None and dep > 0):
            raise fail(source, where, f"depth mode needs a positive depth_m (got {dep})")
        if mode == "altitude" and not (alt is not None and alt > 0):
            raise fail(source, where, f"altitude mode needs a positive altitude_m (got {alt})")
        kind = r[ikind].strip().lower() if ikind is not None and r[ikind].strip() else None
        if kind is not None and kind not in KINDS:
            raise fail(source, where, f"kind {kind!r} is not one of {', '.join(KINDS)}")
        spd = _num(r, ispd, source, where, "speed_m_s")
        tol = _num(r, itol, source, where, "tolerance_m")
        img_text = r[iimg].strip().lower() if iimg is not None else ""
        if img_text and img_text not in _BOOL:
            raise fail(source, where, f"imaged {r[iimg].strip()!r} is not true or false")
        records.append(dict(lat=lat, lon=lon, mode=mode, depth_m=dep if mode == "depth" else None,
                            altitude_m=alt if mode == "altitude" else None,
                            speed_m_s=math.nan if spd is None else spd,
                            tolerance_m=math.nan if tol is None else tol, kind=kind,
                            imaging=_BOOL.get(img_text)))
    if any(r["kind"] is None for r in records):
        assign_kinds(records)
    crs = file_crs if not file_crs.is_geographic else None
    return Mission.from_lonlat(records, crs=crs, name=stem(source), source_format="csv", notes=notes)


def sniff(head: str) -> bool:
    """A CSV mission: a first row of comma-separated column names with a position column."""
    if head.startswith(("<", "{")):
        return False
    first = head.splitlines()[0].lower() if head else ""
    return "," in first and ("lat" in first or "easting" in first or first.startswith("seq"))


#: Vehicles that load CSV read where to image from the file's ``imaged`` column (the default),
#: or the camera runs on its own timer, or there is none. Positions are written with 9-decimal
#: degrees (or 4-decimal metres), depths and altitudes with 4 decimals.
FORMAT = Format("csv", (".csv",),  "CSV waypoints with a crs column on every row", write_text, read_text,
                options=("crs",), family="csv", sniff=sniff,
                camera_controls=("mission", "interval", "none"), camera_default="mission",
                order=30, interchange=True)

__all__ = ["FORMAT", "read_text", "write_text", "resolve_crs", "M_DECIMALS"]

#: The registry's entries from this module (:mod:`auvmission.formats` finds them).
REGISTERED = (FORMAT,)
