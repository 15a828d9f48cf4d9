"""GeoJSON (RFC 7946, lon/lat WGS 84) for looking at a mission in QGIS before trusting it.

A FeatureCollection: first the mission as a LineString (properties ``feature: "mission"``,
``name, vehicle, crs, n_waypoints, length_m, duration_s``), then one Point per waypoint
(``feature: "waypoint"``, ``seq, kind, mode, depth_m, altitude_m, speed_m_s, tolerance_m,
along_track_m, eta_s, x, y, imaged``; ``imaged``: whether the imaging payload is on over the leg
that ends at the waypoint, ``null`` when not known). Coordinates have 9 decimals; unknown numbers are ``null``.

The reader needs the waypoint Points (a bare LineString has no depths); it takes them in ``seq``
order, uses the mission's ``crs`` property for x/y when present (else the local UTM zone), and
names the feature of any error.
"""

from __future__ import annotations

import json
import math

from ..core.errors import MissionFormatError
from ..core.geo import parse_crs
from ..mission.model import KINDS, MODES, Mission
from ._common import (DEG_DECIMALS, Format, check_lat_lon, check_mission_crs, fail, json_float,
                      load_json, short, stem)


def _n(v, decimals=6):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return None
    return round(float(v), decimals)


def to_geojson(mission: Mission) -> dict:
    if not mission.waypoints:
        raise MissionFormatError("the mission has no waypoints; nothing to write")
    coords = [[round(w.lon, DEG_DECIMALS), round(w.lat, DEG_DECIMALS)] for w in mission.waypoints]
    feats = [{
        "type": "Feature",
        "geometry": {"type": "LineString", "coordinates": coords},
        "properties": {
            "feature": "mission", "name": mission.name, "vehicle": mission.vehicle,
            "crs": mission.crs, "source_format": mission.source_format,
            "n_waypoints": len(mission.waypoints), "length_m": _n(mission.length_m, 3),
            "duration_s": _n(mission.duration_s, 3),
        },
    }]
    for i, (w, c) in enumerate(zip(mission.waypoints, coords)):
        feats.append({
            "type": "Feature",
            "geometry": {"type": "Point", "coordinates": c},
            "properties": {
                "feature": "waypoint", "seq": i, "kind": w.kind, "mode": w.mode,
                "depth_m": _n(w.depth_m), "altitude_m": _n(w.altitude_m),
                "speed_m_s": _n(w.speed_m_s), "tolerance_m": _n(w.tolerance_m),
                "along_track_m": _n(w.along_track_m), "eta_s": _n(w.eta_s),
                "x": _n(w.x, 4), "y": _n(w.y, 4),
                "imaged": None if w.imaging is None else bool(w.imaging),
            },
        })
    return {"type": "FeatureCollection", "features": feats}


def write_text(mission: Mission, vehicle=None) -> str:
    return json.dumps(to_geojson(mission), indent=1, allow_nan=False) + "\n"


def _num(props, key, source, where, required=False):
    v = props.get(key)
    if v is None:
        if required:
            raise fail(source, f"{where}.properties.{key}", "missing")
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(json_float(v)):
        raise fail(source, f"{where}.properties.{key}", f"{short(v)} is not a number")
    return float(v)


def read_text(text: str, source: str = "mission.geojson") -> Mission:
    doc = load_json(text, source, "the file may be truncated")
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" or \
            not isinstance(doc.get("features"), list):
        raise fail(source, "", "not a GeoJSON FeatureCollection", "expected a mission GeoJSON")
    meta = {}
    points = []
    for n, f in enumerate(doc["features"]):
        where = f"features[{n}]"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise fail(source, where, "not a GeoJSON Feature")
        geom = f.get("geometry") or {}
        if not isinstance(geom, dict):
            raise fail(source, f"{where}.geometry", "not an object")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise fail(source, f"{where}.properties", "not an object")
        if geom.get("type") == "LineString" and props.get("feature", "mission") == "mission" and not meta:
            meta = props
        elif geom.get("type") == "Point" and props.get("feature", "waypoint") == "waypoint":
            points.append((n, where, geom, props))
    if not points:
        raise fail(source, "features", "no waypoint Points",
                   "a bare LineString has no depths; export the mission with auvmission")
    if any("seq" in p[3] for p in points):
        for _, where, _, props in points:
            if not isinstance(props.get("seq"), int):
                raise fail(source, f"{where}.properties.seq", "missing or not an integer")
        points.sort(key=lambda p: p[3]["seq"])
    records = []
    for _, where, geom, props in points:
        c = geom.get("coordinates")
        if not isinstance(c, list) or len(c) < 2 or \
                not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in c[:2]):
            raise fail(source, f"{where}.geometry.coordinates", "expected [lon, lat]")
        lon, lat = json_float(c[0]), json_float(c[1])
        check_lat_lon(lat, lon, source, where)
        mode = props.get("mode")
        if mode not in MODES:
            raise fail(source, f"{where}.properties.mode", f"{mode!r} is not one of {', '.join(MODES)}")
        kind = props.get("kind", "survey")
        if kind not in KINDS:
            raise fail(source, f"{where}.properties.kind", f"{kind!r} is not one of {', '.join(KINDS)}")
        dep = _num(props, "depth_m", source, where, required=mode == "depth")
        alt = _num(props, "altitude_m", source, where, required=mode == "altitude")
        if mode == "depth" and dep <= 0:
            raise fail(source, f"{where}.properties.depth_m", f"{dep:g} is not below the surface")
        if mode == "altitude" and alt <= 0:
            raise fail(source, f"{where}.properties.altitude_m", f"{alt:g} is not above the seabed")
        spd = _num(props, "speed_m_s", source, where)
        tol = _num(props, "tolerance_m", source, where)
        imaged = props.get("imaged")
        if imaged is not None and not isinstance(imaged, bool):
            raise fail(source, f"{where}.properties.imaged", f"{imaged!r} is not true, false or null")
        records.append(dict(lat=lat, lon=lon, mode=mode, depth_m=dep, altitude_m=alt, kind=kind,
                            speed_m_s=math.nan if spd is None else spd,
                            tolerance_m=math.nan if tol is None else tol, imaging=imaged))
    crs = None
    if meta.get("crs"):
        try:
            crs = parse_crs(meta["crs"])
        except Exception:
            raise fail(source, "mission properties.crs", f"unknown CRS {str(meta['crs'])[:40]!r}") from None
        check_mission_crs(crs, meta["crs"], source, "mission properties.crs")
    for key in ("name", "vehicle"):
        if meta.get(key) is not None and not isinstance(meta[key], str):
            raise fail(source, f"mission properties.{key}", f"{short(meta[key])} is not a string")
    return Mission.from_lonlat(records, crs=crs, vehicle=meta.get("vehicle"),
                               name=meta.get("name") or stem(source), source_format="geojson")


def sniff(head: str) -> bool:
    """A GeoJSON FeatureCollection (not a QGroundControl plan, which is JSON too)."""
    return head.startswith("{") and "FeatureCollection" in head and '"fileType"' not in head


#: Depths and altitudes are written with 6 decimals.
FORMAT = Format("geojson", (".geojson", ".json"),  "GeoJSON LineString + waypoint Points (QGIS)",
                write_text, read_text, vehicle_loads=False, family="map", sniff=sniff,
                depth_precision_m=1e-6, order=40)

#: The registry's entries from this module (:mod:`auvmission.formats` finds them).
REGISTERED = (FORMAT,)
