"""Field geometry: the operating area, no-go zones and navigation drift.

* **Operating area** (``--area POLYGON.geojson``): no part of the track, turn arcs included, may
  leave it.
* **No-go zones** (``--avoid ZONES.geojson``, one or more polygons or multipolygons in lon/lat, as
  drawn in QGIS or exported from a chart): no part of the track may come within ``buffer_m``
  (``--avoid-buffer``, default the vehicle's ``zone_buffer_m``) of one.
* Both may also come from a QGroundControl ``.plan`` geofence: inclusion polygons and circles are
  the operating area (their union), exclusion ones are no-go zones.
* **Navigation drift**: the vehicle's fix comes from GPS at the surface at launch; from there its
  horizontal error grows with the distance travelled, ``r(s) = initial_position_error_m +
  nav_drift_pct / 100 * s`` (:class:`Drift`). Wherever the vehicle may really be, within ``r(s)``
  of its track, the zones, the area and the seafloor must be safe.

Geometry is shapely's, in the bathymetry's projected CRS (metres). :meth:`FieldGeometry.clearance`
is the exact signed clearance of points or legs: the distance they keep from the nearest no-go
zone less the buffer, and from the area's boundary (negative: inside a zone's buffer or outside
the area). :meth:`FieldGeometry.clearance_raster` is a per-cell lower bound used only as a fast
pre-filter; every decision near the limit is made on the exact geometry.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import MultiPolygon, Point, Polygon, mapping, shape
from shapely.ops import nearest_points, unary_union

from .errors import InputError
from .geo import from_lonlat, to_lonlat

#: Segments used to approximate a circle's quarter (QGroundControl circles, buffers).
QUAD_SEGS = 16


@dataclass(frozen=True)
class Drift:
    """Horizontal position uncertainty along the track: ``r(s) = initial_m + rate * s`` with
    ``s`` the distance travelled since the fix at launch (metres) and ``rate`` the drift as a
    fraction of that distance."""

    initial_m: float = 0.0
    rate: float = 0.0

    @classmethod
    def of(cls, vehicle) -> "Drift":
        return cls(float(getattr(vehicle, "initial_position_error_m", 0.0) or 0.0),
                   float(getattr(vehicle, "nav_drift_pct", 0.0) or 0.0) / 100.0)

    def radius(self, s_m):
        """Uncertainty radius (m) after ``s_m`` metres travelled."""
        return self.initial_m + self.rate * np.asarray(s_m, dtype=float)

    @property
    def none(self) -> bool:
        return self.initial_m == 0.0 and self.rate == 0.0


@dataclass(frozen=True)
class Zone:
    """A no-go zone: its name (from the file), its projected geometry and where it came from."""

    name: str
    geometry: object  # shapely Polygon or MultiPolygon, projected


def _reproject(geom, fn):
    """``geom`` with every vertex moved by ``fn(x, y) -> (x', y')`` (arrays, all at once)."""
    def move(xy):
        x, y = fn(xy[:, 0], xy[:, 1])
        return np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])

    return shapely.transform(geom, move)


@dataclass
class FieldGeometry:
    """The operating area and no-go zones of a dive, projected into ``crs`` (see the module
    notes). ``area`` None: no operating area beyond the bathymetry; ``zones`` may be empty."""

    crs: object
    area: object = None  # shapely (Multi)Polygon, projected
    zones: tuple = ()
    buffer_m: float = 0.0
    area_source: str | None = None
    zones_source: str | None = None
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self):
        if not (math.isfinite(float(self.buffer_m)) and float(self.buffer_m) >= 0):
            raise InputError(f"--avoid-buffer {self.buffer_m!r}: give a distance >= 0 in metres")
        self.buffer_m = float(self.buffer_m)
        self.zones = tuple(self.zones)

    @property
    def empty(self) -> bool:
        return self.area is None and not self.zones

    @property
    def forbidden(self):
        """The union of the no-go zones (unbuffered), or None."""
        if "forbidden" not in self._cache:
            g = unary_union([z.geometry for z in self.zones]) if self.zones else None
            if g is not None:
                shapely.prepare(g)
            self._cache["forbidden"] = g
        return self._cache["forbidden"]

    @property
    def area_boundary(self):
        if "boundary" not in self._cache:
            b = None if self.area is None else self.area.boundary
            if b is not None:
                shapely.prepare(b)
                shapely.prepare(self.area)
            self._cache["boundary"] = b
        return self._cache["boundary"]

    # ------------------------------------------------------------------ clearance
    def _signed(self, geoms) -> np.ndarray:
        """Exact clearance of shapely geometries (see :meth:`clearance`)."""
        geoms = np.asarray(geoms, dtype=object)
        out = np.full(geoms.shape, np.inf)
        if self.forbidden is not None:
            d = shapely.distance(geoms, self.forbidden)
            inside = shapely.intersects(geoms, self.forbidden)
            if inside.any():
                # in a zone: how far in (a point: its distance to the boundary; a leg: at least
                # a hair, so that no clearance however small accepts it)
                d[inside] = -np.maximum(shapely.distance(geoms[inside], self.forbidden.boundary),
                                        1e-6)
            out = np.minimum(out, d - self.buffer_m)
        if self.area is not None:
            d = shapely.distance(geoms, self.area_boundary)
            within = shapely.within(geoms, self.area)
            out = np.minimum(out, np.where(within, d, -d))
        return out

    def zone_clearance(self, xy) -> np.ndarray:
        """Exact distance (m) of points to the nearest no-go zone less the buffer (negative
        inside the buffer); inf without zones."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if self.forbidden is None:
            return np.full(len(xy), np.inf)
        g = shapely.points(xy)
        inside = shapely.intersects(g, self.forbidden)
        d = shapely.distance(g, self.forbidden)
        if inside.any():  # inside a zone: how far in (its boundary's distance, negative)
            d[inside] = -shapely.distance(g[inside], self.forbidden.boundary)
        return d - self.buffer_m

    def area_clearance(self, xy) -> np.ndarray:
        """Exact signed distance (m) of points to the area's boundary (negative outside the
        area); inf without an area."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if self.area is None:
            return np.full(len(xy), np.inf)
        g = shapely.points(xy)
        d = shapely.distance(g, self.area_boundary)
        return np.where(shapely.within(g, self.area), d, -d)

    def clearance(self, xy) -> np.ndarray:
        """Exact signed clearance (m) of points (n, 2): the least of their distance to the nearest
        no-go zone less the buffer, and their distance to the area's boundary (negative when
        inside a zone's buffer or outside the area); inf with neither."""
        xy = np.atleast_2d(np.asarray(xy, dtype=float))
        if self.empty:
            return np.full(len(xy), np.inf)
        return self._signed(shapely.points(xy))

    def leg_clearance(self, p0s, p1s) -> np.ndarray:
        """Exact signed clearance (m) of straight legs ``p0s[i] -> p1s[i]`` (the least along each
        leg)."""
        p0s = np.atleast_2d(np.asarray(p0s, dtype=float))
        p1s = np.atleast_2d(np.asarray(p1s, dtype=float))
        if self.empty:
            return np.full(len(p0s), np.inf)
        lines = shapely.linestrings(np.stack([p0s, p1s], axis=1))
        return self._signed(lines)

    def line_clearance(self, line) -> float:
        """Exact signed clearance of any shapely geometry (a whole track with its arcs)."""
        return float(self._signed([line])[0])

    def clearance_raster(self, bathymetry) -> np.ndarray:
        """A per-cell clearance on the bathymetry's grid that is never above the exact clearance
        at the cell's centre by more than one cell: a pre-filter (:mod:`auvmission.constraints`
        adds that margin and checks the exact geometry wherever it could matter)."""
        key = ("raster", id(bathymetry), bathymetry.shape, tuple(bathymetry.transform)[:6])
        if key in self._cache:
            return self._cache[key]
        from rasterio.features import rasterize

        cell = float(bathymetry.cell_size)
        shape_ = bathymetry.shape
        out = np.full(shape_, np.inf)
        if self.forbidden is not None:
            inside = rasterize([(mapping(self.forbidden), 1)], out_shape=shape_,
                               transform=bathymetry.transform, all_touched=True,
                               fill=0, dtype="uint8").astype(bool)
            if inside.any():
                d = ndimage.distance_transform_edt(~inside) * cell
                out = np.minimum(out, d - self.buffer_m)
        if self.area is not None:
            inside = rasterize([(mapping(self.area), 1)], out_shape=shape_,
                               transform=bathymetry.transform, all_touched=False,
                               fill=0, dtype="uint8").astype(bool)
            d_in = ndimage.distance_transform_edt(inside) * cell
            out = np.minimum(out, np.where(inside, d_in - cell, -cell))
        self._cache[key] = out
        return out

    # ------------------------------------------------------------------ records
    def to_record(self) -> dict:
        """JSON-safe record (lon/lat GeoJSON geometries) for a plan file."""
        def ll(g):
            return mapping(_reproject(g, lambda x, y: to_lonlat(self.crs, x, y)))

        return {
            "area": None if self.area is None else ll(self.area),
            "area_source": self.area_source,
            "zones": [{"name": z.name, "geometry": ll(z.geometry)} for z in self.zones],
            "zones_source": self.zones_source,
            "buffer_m": self.buffer_m,
        }

    @classmethod
    def from_record(cls, rec: dict, crs, buffer_m=None) -> "FieldGeometry":
        def proj(g):
            return _reproject(shape(g), lambda x, y: from_lonlat(crs, x, y))

        return cls(crs=crs, area=None if not rec.get("area") else proj(rec["area"]),
                   zones=tuple(Zone(z.get("name") or f"zone {i + 1}", proj(z["geometry"]))
                               for i, z in enumerate(rec.get("zones") or [])),
                   buffer_m=float(rec.get("buffer_m") or 0.0) if buffer_m is None else buffer_m,
                   area_source=rec.get("area_source"), zones_source=rec.get("zones_source"))


# ---------------------------------------------------------------------------- reading files
def _fail(src, what) -> InputError:
    return InputError(f"{src}: {what}")


def _check_lonlat(src, where, coords):
    a = np.asarray(coords, dtype=float).reshape(-1, 2)
    if not np.isfinite(a).all() or (np.abs(a[:, 0]) > 180).any() or (np.abs(a[:, 1]) > 90).any():
        raise _fail(src, f"{where} has coordinates that are not lon/lat degrees; export it as "
                         "GeoJSON in EPSG:4326")


def _project(geom_ll, crs, src, where):
    """A lon/lat shapely polygon projected into ``crs``, its edges densified (every 1/20 of an
    edge, so long edges stay faithful), checked for validity."""
    def dense(ring):
        pts = np.asarray(ring.coords, dtype=float)[:, :2]
        t = np.linspace(0, 1, 21)[1:, None]
        d = np.vstack([pts[:1]] + [a + t * (b - a) for a, b in zip(pts[:-1], pts[1:])])
        x, y = from_lonlat(crs, d[:, 0], d[:, 1])
        return np.column_stack([x, y])

    polys = list(geom_ll.geoms) if isinstance(geom_ll, MultiPolygon) else [geom_ll]
    out = []
    for p in polys:
        if not p.is_valid:
            raise _fail(src, f"{where} is not a valid polygon ({shapely.is_valid_reason(p)}); "
                             "fix it (QGIS: Vector > Geometry Tools > Check Validity)")
        out.append(Polygon(dense(p.exterior), [dense(r) for r in p.interiors]))
    g = out[0] if len(out) == 1 else MultiPolygon(out)
    if g.is_empty or g.area <= 0:
        raise _fail(src, f"{where} has no area")
    return g


def _geojson_polygons(obj, src):
    """[(name, lon/lat shapely (Multi)Polygon)] of a GeoJSON object (FeatureCollection, Feature
    or geometry); other geometry types are refused."""
    out = []

    def visit(o, name):
        kind = o.get("type") if isinstance(o, dict) else None
        if kind == "FeatureCollection":
            for i, f in enumerate(o.get("features") or []):
                props = (f or {}).get("properties") or {}
                visit(f, str(props.get("name") or props.get("id") or f"feature {i + 1}"))
        elif kind == "Feature":
            visit(o.get("geometry") or {}, name)
        elif kind in ("Polygon", "MultiPolygon"):
            _check_lonlat(src, name, [c for ring in _rings(o) for c in ring])
            try:
                out.append((name, shape(o)))
            except (ValueError, TypeError, shapely.errors.GEOSException) as exc:
                raise _fail(src, f"{name} is not a valid polygon ({exc})") from None
        elif kind == "GeometryCollection":
            for g in o.get("geometries") or []:
                visit(g, name)
        elif kind is None:
            raise _fail(src, "not a GeoJSON object (no 'type')")
        else:
            raise _fail(src, f"{name} is a {kind}; zones and areas must be polygons or "
                             "multipolygons")

    visit(obj, "geometry")
    return out


def _rings(geom):
    if geom["type"] == "Polygon":
        return geom["coordinates"]
    return [ring for poly in geom["coordinates"] for ring in poly]


def _qgc_fence(obj, src):
    """([(name, lon/lat geometry, inclusion)]) of a QGroundControl .plan geofence."""
    fence = obj.get("geoFence") or {}
    out = []
    for i, p in enumerate(fence.get("polygons") or []):
        pts = p.get("polygon") or []
        if len(pts) < 3:
            raise _fail(src, f"geofence polygon {i + 1} has fewer than 3 points")
        ll = [(float(q[1]), float(q[0])) for q in pts]  # QGC lists [lat, lon]
        _check_lonlat(src, f"geofence polygon {i + 1}", ll)
        out.append((f"geofence polygon {i + 1}", Polygon(ll), bool(p.get("inclusion", True))))
    for i, c in enumerate(fence.get("circles") or []):
        circ = c.get("circle") or {}
        centre, radius = circ.get("center"), circ.get("radius")
        if not centre or radius is None or not float(radius) > 0:
            raise _fail(src, f"geofence circle {i + 1} needs a centre and a positive radius")
        out.append((f"geofence circle {i + 1}", ("circle", float(centre[0]), float(centre[1]),
                                                 float(radius)), bool(c.get("inclusion", True))))
    return out


def qgc_geofence(field: "FieldGeometry | None") -> dict:
    """A QGroundControl ``.plan`` ``geoFence`` of ``field``: the operating area as inclusion
    polygons (one per part; its holes as exclusion polygons) and every no-go zone as exclusion
    polygons (one per part), vertices [lat, lon] in degrees, as :func:`read_area` and
    :func:`read_zones` read them back. QGroundControl polygons have no holes: a hole in a zone
    is left out, so the written zone covers it too (the fence forbids more, never less). Circles
    come from projected geometry, so they are written as the polygons the checks used.
    ``{"circles": [], "polygons": [], "version": 2}`` without a field."""
    polygons = []

    def parts(g):
        return list(g.geoms) if isinstance(g, MultiPolygon) else [g]

    def ring(coords, inclusion):
        xy = np.asarray(coords, dtype=float)[:-1]  # QGroundControl does not repeat the first
        lon, lat = to_lonlat(field.crs, xy[:, 0], xy[:, 1])
        polygons.append({"inclusion": inclusion, "version": 1,
                         "polygon": [[round(float(a), 9), round(float(o), 9)]
                                     for a, o in zip(lat, lon)]})

    if field is not None and field.area is not None:
        for part in parts(field.area):
            ring(part.exterior.coords, True)
            for hole in part.interiors:
                ring(hole.coords, False)
    for zone in (field.zones if field is not None else ()):
        for part in parts(zone.geometry):
            ring(part.exterior.coords, False)
    return {"circles": [], "polygons": polygons, "version": 2}


def _read(path):
    p = Path(path)
    if not p.exists():
        raise InputError(f"{p}: no such file; give a GeoJSON polygon file or a QGroundControl "
                         ".plan with a geofence")
    try:
        return p, json.loads(p.read_text(encoding="utf-8-sig"))
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise InputError(f"{p}: not valid JSON ({str(exc).splitlines()[0]}); give GeoJSON or a "
                         "QGroundControl .plan") from None


def _is_qgc(obj) -> bool:
    return isinstance(obj, dict) and obj.get("fileType") == "Plan"


def _to_projected(item, crs, src):
    name, g = item[0], item[1]
    if isinstance(g, tuple) and g[0] == "circle":
        _, lat, lon, radius = g
        _check_lonlat(src, name, [(lon, lat)])
        x, y = from_lonlat(crs, np.array([lon]), np.array([lat]))
        return Point(float(x[0]), float(y[0])).buffer(radius, quad_segs=QUAD_SEGS)
    return _project(g, crs, src, name)


def read_zones(path, crs) -> list:
    """No-go zones of a GeoJSON file (every polygon) or a QGroundControl .plan (its exclusion
    polygons and circles), projected into ``crs``."""
    p, obj = _read(path)
    if _is_qgc(obj):
        items = [it for it in _qgc_fence(obj, p) if not it[2]]
        if not items:
            raise _fail(p, "the plan's geofence has no exclusion polygon or circle")
    else:
        items = _geojson_polygons(obj, p)
        if not items:
            raise _fail(p, "holds no polygon")
    return [Zone(it[0], _to_projected(it, crs, p)) for it in items]


def read_area(path, crs):
    """The operating area of a GeoJSON file (the union of its polygons) or a QGroundControl
    .plan (the union of its inclusion polygons and circles), projected into ``crs``."""
    p, obj = _read(path)
    if _is_qgc(obj):
        items = [it for it in _qgc_fence(obj, p) if it[2]]
        if not items:
            raise _fail(p, "the plan's geofence has no inclusion polygon or circle")
    else:
        items = _geojson_polygons(obj, p)
        if not items:
            raise _fail(p, "holds no polygon")
    return unary_union([_to_projected(it, crs, p) for it in items])


def is_area_file(text) -> bool:
    """Whether an ``--area`` value names a polygon file (rather than a bounding box)."""
    t = str(text).strip().lower()
    return t.endswith((".geojson", ".json", ".plan")) or (Path(str(text)).is_file()
                                                          and not t.startswith("lonlat:"))


def field_geometry(crs, area=None, avoid=None, buffer_m=0.0) -> FieldGeometry:
    """The field geometry of ``--area`` (a polygon file; boxes only crop and are not an
    operating area) and ``--avoid`` (a file, or several) with ``--avoid-buffer``."""
    area_geom = read_area(area, crs) if area is not None and is_area_file(area) else None
    zones = []
    sources = []
    for f in ([avoid] if isinstance(avoid, (str, Path)) else list(avoid or [])):
        zones.extend(read_zones(f, crs))
        sources.append(str(f))
    return FieldGeometry(crs=crs, area=area_geom, zones=tuple(zones), buffer_m=buffer_m,
                         area_source=None if area_geom is None else str(area),
                         zones_source=", ".join(sources) or None)


def plan_geofence_field(path, crs, buffer_m=0.0) -> FieldGeometry | None:
    """The field geometry a QGroundControl ``.plan`` carries in its geofence (inclusion
    polygons and circles: the operating area; exclusions: no-go zones), or None when the file
    is not a .plan or its geofence is empty."""
    p, obj = _read(path)
    if not _is_qgc(obj):
        return None
    items = _qgc_fence(obj, p)
    if not items:
        return None
    inside = [_to_projected(it, crs, p) for it in items if it[2]]
    zones = [Zone(it[0], _to_projected(it, crs, p)) for it in items if not it[2]]
    return FieldGeometry(crs=crs, area=unary_union(inside) if inside else None, zones=tuple(zones),
                         buffer_m=buffer_m, area_source=str(p) if inside else None,
                         zones_source=str(p) if zones else None)


def nearest_clear_point(fg: FieldGeometry, xy, need_m: float):
    """The point nearest ``xy`` with a clearance of at least ``need_m`` (None when the area
    leaves none): outside every zone's buffer and inside the area."""
    p = Point(float(xy[0]), float(xy[1]))
    allowed = fg.area.buffer(-need_m) if fg.area is not None and need_m > 0 else fg.area
    keep_out = None
    if fg.forbidden is not None:
        keep_out = fg.forbidden.buffer(fg.buffer_m + need_m, quad_segs=QUAD_SEGS)
    if allowed is None:
        if keep_out is None or not keep_out.contains(p):
            return np.array([p.x, p.y])
        return np.asarray(nearest_points(keep_out.boundary, p)[0].coords[0])
    if keep_out is not None:
        allowed = allowed.difference(keep_out)
    if allowed.is_empty:
        return None
    return np.asarray(nearest_points(allowed, p)[0].coords[0])


def drift_corridor(waypoints, drift: Drift, along0_m: float = 0.0):
    """The region the vehicle may really be in while flying ``waypoints``: every leg widened by
    the drift radius at its end (a shapely polygon; None without drift)."""
    wp = np.asarray(waypoints, dtype=float)
    if drift.none or len(wp) < 2:
        return None
    flown = along0_m + np.cumsum(np.hypot(*np.diff(wp, axis=0).T))
    parts = [shapely.linestrings(wp[i:i + 2]).buffer(float(drift.radius(flown[i])),
                                                       quad_segs=QUAD_SEGS)
             for i in range(len(wp) - 1)]
    return unary_union(parts)
