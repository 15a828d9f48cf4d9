"""Field geometry: the operating area, no-go zones and navigation drift.

* **Operating area** (``--area POLYGON.geojson``): no part of the track, turn arcs included, may
  leave it.
* **No-go zones** (``--avoid ZONES.geojson``, one or more polygons or multipolygons in lon/lat, as
  drawn in QGIS or exported from a chart): no part of the track may come within ``buffer_m``
  (``--avoid-buffer``, default the vehicle's ``zone_buffer_m``) of one.
* Both may also come from a QGroundControl ``.plan`` geofence: inclusion polygons and circles are
  the operating area (their union), exclusion ones are no-go zones.
* What is read: GeoJSON Polygon and MultiPolygon geometries (holes included), alone, in
  Features, FeatureCollections or GeometryCollections, [lon, lat] in degrees; QGroundControl
  polygons ([lat, lon] vertices) and circles. Anything else is refused with one line naming the
  file, the zone and the JSON path of the value at fault: coordinates that are not numbers
  (numeric strings included), NaN or Infinity, outside lon/lat degrees; rings of fewer than 3
  distinct points or without area; a Feature without a geometry; other geometry types. A
  self-intersecting polygon is refused, not repaired: which repair was meant cannot be known.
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

import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import shapely
from scipy import ndimage
from shapely.geometry import MultiPolygon, Point, Polygon, box, mapping, shape
from shapely.ops import nearest_points, unary_union

from ..core.errors import InputError
from ..core.geo import from_lonlat, to_lonlat, transform_xy
from ..core.io import sha256_file

#: Segments used to approximate a circle's quarter (QGroundControl circles, buffers).
QUAD_SEGS = 16
#: Cells added on every side of the grid when the zones and the area are rasterised for the
#: clearance pre-filter (:meth:`FieldGeometry.clearance_raster`): geometry off the raster counts.
CLEARANCE_PAD_CELLS = 64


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

    def recovery_allowed_m(self, radius_m: float, along_m: float, tolerance_m: float) -> float:
        """How far from the recovery point a dive of ``along_m`` metres may end: within the
        recovery radius with all of the drift radius inside it where the radius leaves room for
        it, and always within the waypoint tolerance (no mission brings the vehicle nearer than
        its last waypoint). The one definition the validator's ``recovery_position`` rule and
        the planners' way back both use."""
        r = float(self.radius(along_m))
        return max(float(radius_m) - r, min(float(radius_m), float(tolerance_m)))


@dataclass(frozen=True)
class Zone:
    """A no-go zone: its name (from the file), its projected geometry and where it came from."""

    name: str
    geometry: object  # shapely Polygon or MultiPolygon, projected
    #: the file it was read from (None: made in code, or read back from an older plan's record)
    source: str | None = field(default=None, compare=False)
    #: that file's SHA-256 when it was read (None: not known)
    sha256: str | None = field(default=None, compare=False)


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
    #: the SHA-256 of the area's file when it was read (None: not known)
    area_sha256: str | None = None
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
        at the cell's centre by more than one cell: a pre-filter (:mod:`auvmission.motion.constraints`
        adds that margin and checks the exact geometry wherever it could matter).

        Zones and the area's boundary off the raster count too: the geometry is rasterised on
        the grid padded by :data:`CLEARANCE_PAD_CELLS` cells on every side, and where it reaches
        beyond the padding the clearance is capped at the padding's width (geometry that far
        off is at least that far from every cell)."""
        key = ("raster", id(bathymetry), bathymetry.shape, tuple(bathymetry.transform)[:6])
        if key in self._cache:
            return self._cache[key]
        from rasterio.features import rasterize

        cell = float(bathymetry.cell_size)
        rows, cols = bathymetry.shape
        pad = CLEARANCE_PAD_CELLS
        shape_ = (rows + 2 * pad, cols + 2 * pad)
        t = bathymetry.transform
        transform = t @ type(t).translation(-pad, -pad)  # the raster's own Affine type
        x0, y1 = transform @ (0, 0)
        x1, y0 = transform @ (shape_[1], shape_[0])
        window = box(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
        reach = pad * cell  # the least distance from any raster cell to geometry off the window
        inner = (slice(pad, pad + rows), slice(pad, pad + cols))
        out = np.full((rows, cols), np.inf)
        if self.forbidden is not None:
            inside = rasterize([(mapping(self.forbidden), 1)], out_shape=shape_,
                               transform=transform, all_touched=True,
                               fill=0, dtype="uint8").astype(bool)
            if inside.any():
                d = ndimage.distance_transform_edt(~inside)[inner] * cell
                out = np.minimum(out, d - self.buffer_m)
            if not window.contains(self.forbidden):
                out = np.minimum(out, reach - self.buffer_m)
        if self.area is not None:
            inside = rasterize([(mapping(self.area), 1)], out_shape=shape_,
                               transform=transform, all_touched=False,
                               fill=0, dtype="uint8").astype(bool)
            d_in = ndimage.distance_transform_edt(inside)[inner] * cell
            d_in = np.minimum(d_in, reach)  # its boundary may lie beyond the padding
            out = np.minimum(out, np.where(inside[inner], d_in - cell, -cell))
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
            "area_sha256": self.area_sha256,
            "zones": [{"name": z.name, "geometry": ll(z.geometry), "source": z.source,
                       "sha256": z.sha256} for z in self.zones],
            "zones_source": self.zones_source,
            "buffer_m": self.buffer_m,
        }

    @classmethod
    def from_record(cls, rec: dict, crs, buffer_m=None) -> "FieldGeometry":
        def proj(g):
            return _reproject(shape(g), lambda x, y: from_lonlat(crs, x, y))

        return cls(crs=crs, area=None if not rec.get("area") else proj(rec["area"]),
                   zones=tuple(Zone(z.get("name") or f"zone {i + 1}", proj(z["geometry"]),
                                    z.get("source"), z.get("sha256"))
                               for i, z in enumerate(rec.get("zones") or [])),
                   buffer_m=float(rec.get("buffer_m") or 0.0) if buffer_m is None else buffer_m,
                   area_source=rec.get("area_source"), zones_source=rec.get("zones_source"),
                   area_sha256=rec.get("area_sha256"))

    # ------------------------------------------------------------------ what was checked
    def checked(self, xy) -> dict:
        """What a track was checked against, for the record (JSON-safe): the operating area
        and every no-go zone with the file it came from, that file's SHA-256 and the track's
        least clearance, exact (shapely) on the polyline through ``xy`` (n, 2; the replayed
        samples, turn arcs included).

        ``area``: ``{"source", "sha256", "clearance_m"}``, the least distance of the track
        inside the area's boundary (negative: how far it leaves the area), or None. ``zones``:
        ``{"name", "source", "sha256", "buffer_m", "distance_m", "clearance_m"}`` per zone: the
        track's least distance from the zone (0 where it enters it) and from its buffer
        (``distance_m - buffer_m``; negative inside the buffer, and less than ``-buffer_m``
        by how far it goes into the zone)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        xy = xy[np.isfinite(xy).all(axis=1)]
        track = None
        if len(xy):
            track = shapely.linestrings(xy) if len(xy) > 1 else shapely.points(xy[0])
        pts = shapely.points(xy)

        def metres(v):
            return None if v is None or not math.isfinite(v) else round(float(v), 3)

        area = None
        if self.area is not None:
            c = None
            if track is not None:
                if shapely.within(track, self.area):
                    c = float(shapely.distance(track, self.area_boundary))
                else:  # how far out: the farthest sample outside (each exact)
                    c = min(float(np.min(self.area_clearance(xy))), 0.0)
            area = {"source": self.area_source, "sha256": self.area_sha256,
                    "clearance_m": metres(c)}
        zones = []
        for z in self.zones:
            d = c = None
            if track is not None:
                d = float(shapely.distance(track, z.geometry))
                c = d - self.buffer_m
                if shapely.intersects(track, z.geometry):  # how far in: the deepest sample
                    inside = shapely.intersects(pts, z.geometry)
                    depth = float(shapely.distance(pts[inside], z.geometry.boundary).max()) \
                        if inside.any() else 0.0
                    c = -depth - self.buffer_m
            zones.append({"name": z.name, "source": z.source or self.zones_source,
                          "sha256": z.sha256, "buffer_m": self.buffer_m,
                          "distance_m": metres(d), "clearance_m": metres(c)})
        return {"area": area, "zones": zones}


# ---------------------------------------------------------------------------- reading files
# Zone and area files come from users (drawn in QGIS, exported from a chart, hand-edited, saved
# by QGroundControl) and a wrong zone is a safety problem, so every part of them is checked
# before it is used: each refusal is one line naming the file, the zone and the JSON path of the
# offending value. Coordinates must be JSON numbers (strings, even numeric ones, booleans, null,
# NaN and Infinity are refused: a value that is not a number means the file is not what it
# seems); rings need at least 3 distinct points; a self-intersecting polygon is refused, not
# repaired, since which repair the user meant cannot be known; holes and MultiPolygons are
# read; a Feature without a geometry is refused (it is a zone that was never drawn).

#: What an unsupported vector file is, named in the refusal so that the fix is clear.
_OTHER_VECTOR = {".shp": "a shapefile", ".shx": "a shapefile", ".dbf": "a shapefile's table",
                 ".gpkg": "a GeoPackage", ".kml": "KML", ".kmz": "KMZ", ".gpx": "GPX",
                 ".dxf": "DXF", ".tif": "a raster", ".tiff": "a raster"}
_MISSING = object()
_REEXPORT = "re-export it from QGIS as GeoJSON (EPSG:4326)"
_RESAVE = "save the plan again from QGroundControl"


@dataclass(frozen=True)
class _Syntax:
    """How a file lists a position, and the fix for a bad one."""

    position: str
    lonlat: bool  # [lon, lat] (GeoJSON) or [lat, lon] (QGroundControl)
    fix: str


_GEOJSON = _Syntax("[lon, lat]", True,
                   "GeoJSON positions are [lon, lat] numbers in degrees (EPSG:4326)")
_QGC = _Syntax("[lat, lon]", False,
               "QGroundControl lists fence vertices as [lat, lon] numbers in degrees")


def _fail(src, what) -> InputError:
    return InputError(f"{src}: {what}")


def _at(name, path) -> str:
    """A place in a file as messages name it: the zone's name, then the JSON path to it."""
    return f"{name} ({path})" if path else name


def _join(path, key) -> str:
    return f"{path}{key}" if key.startswith("[") or not path else f"{path}.{key}"


def _show(v) -> str:
    """A JSON value as a message names it: its JSON kind and, when short, itself."""
    if v is _MISSING:
        return "missing"
    if v is None:
        return "null"
    if isinstance(v, bool):
        return f"{'true' if v else 'false'} (a boolean)"
    if isinstance(v, str):
        return f"the string {json.dumps(v if len(v) <= 24 else v[:21] + '...')}"
    if isinstance(v, float) and not math.isfinite(v):
        return "NaN" if math.isnan(v) else ("Infinity" if v > 0 else "-Infinity")
    if isinstance(v, (int, float)):
        s = repr(v)
        return f"the number {s if len(s) <= 24 else s[:21] + '...'}"
    if isinstance(v, list):
        return "an empty list" if not v else f"a list of {len(v)}"
    if isinstance(v, dict):
        return "an object"
    return type(v).__name__


def _is_number(v) -> bool:
    # bool is an int in Python; JSON true/false are not numbers
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number_text(v: str) -> bool:
    """Whether a string spells a finite number (so that the fix is to drop its quotes)."""
    try:
        return math.isfinite(float(v))
    except ValueError:
        return False


def _finite(v) -> bool:
    try:
        return math.isfinite(float(v))
    except OverflowError:  # an integer beyond any float
        return False


def _coordinate(v, src, at, syn: _Syntax) -> float:
    """A coordinate: a finite JSON number."""
    if not _is_number(v):
        if isinstance(v, str) and _number_text(v):
            hint = " (write it without the quotes)"
        elif isinstance(v, list):
            hint = " (one level of brackets too many?)"
        else:
            hint = ""
        raise _fail(src, f"{at} is {_show(v)}; coordinates must be numbers{hint}; {syn.fix}")
    if not _finite(v):
        raise _fail(src, f"{at} is {_show(v)}; coordinates must be finite numbers; {syn.fix}")
    return float(v)


def _position(v, src, name, path, syn: _Syntax) -> tuple:
    """(lon, lat) of a position, checked: two numbers in degrees (a third, an altitude, is
    allowed and not used)."""
    at = _at(name, path)
    if not isinstance(v, list):
        hint = " (one level of brackets missing?)" if _is_number(v) else ""
        raise _fail(src, f"{at} is {_show(v)}, not a position {syn.position}{hint}; {syn.fix}")
    if v and all(isinstance(c, list) for c in v):
        raise _fail(src, f"{at} is a list of lists, not a position {syn.position} (one level of "
                         f"brackets too many?); {syn.fix}")
    if len(v) not in (2, 3):
        raise _fail(src, f"{at} has {len(v)} value(s); a position is {syn.position}"
                         f"{' (an altitude may follow)' if syn.lonlat else ''}; {syn.fix}")
    vals = [_coordinate(c, src, _at(name, _join(path, f"[{k}]")), syn) for k, c in enumerate(v)]
    lon, lat = (vals[0], vals[1]) if syn.lonlat else (vals[1], vals[0])
    if abs(lon) > 180 or abs(lat) > 90:
        fix = ("export it as GeoJSON in EPSG:4326" if syn.lonlat else
               "QGroundControl lists vertices as [lat, lon] in degrees")
        raise _fail(src, f"{at} has coordinates that are not lon/lat degrees (lon {lon:.6g}, "
                         f"lat {lat:.6g}); {fix}")
    return lon, lat


def _plain_positions(v, syn: _Syntax):
    """(n, 2) lon/lat of a list of positions when every one is plainly good (lists of 2 or 3
    finite numbers in degrees), else None. The fast way through a large outline: only when this
    fails is each position looked at, to say which one is wrong and how."""
    # type(), not isinstance(): JSON true/false are Python bools, and bool is an int (and
    # map/set keep the loops out of Python, for outlines of a million points)
    lengths = set(map(len, v)) if v and set(map(type, v)) == {list} else None
    if not lengths or not lengths <= {2, 3}:
        return None
    if not set(map(type, itertools.chain.from_iterable(v))) <= {int, float}:
        return None
    try:
        if lengths == {2}:
            a, alt = np.array(v, dtype=float), np.zeros(0)
        else:
            a = np.array([q[:2] for q in v], dtype=float)
            alt = np.array([q[2] for q in v if len(q) == 3], dtype=float)
    except OverflowError:  # an integer beyond any float
        return None
    if not (np.isfinite(a).all() and np.isfinite(alt).all()):
        return None
    ll = a if syn.lonlat else a[:, ::-1]
    if (np.abs(ll[:, 0]) > 180).any() or (np.abs(ll[:, 1]) > 90).any():
        return None
    return ll


def _distinct(pts) -> int:
    """How many distinct points ``pts`` (n, 2) holds, counted up to 3."""
    if not len(pts):
        return 0
    other = (pts != pts[0]).any(axis=1)
    if not other.any():
        return 1
    third = other & (pts != pts[other][0]).any(axis=1)
    return 3 if third.any() else 2


def _collinear(pts) -> bool:
    """Whether the points (n, 2), at least 2 distinct, all lie on one line."""
    d = pts - pts[0]
    far = d[np.argmax(np.abs(d).sum(axis=1))]
    return bool((d[:, 0] * far[1] - d[:, 1] * far[0] == 0).all())


def _ring(v, src, name, path, syn: _Syntax):
    """The (lon, lat) points of a ring, (n, 2): at least 3 distinct ones (the first may be
    repeated last, as GeoJSON does, or not, as QGroundControl does)."""
    at = _at(name, path)
    if not isinstance(v, list):
        raise _fail(src, f"{at} is {_show(v)}, not a list of positions {syn.position}; "
                         f"{syn.fix}")
    pts = _plain_positions(v, syn)
    if pts is None:  # something is wrong: the first bad position says what
        pts = np.array([_position(q, src, name, _join(path, f"[{k}]"), syn)
                        for k, q in enumerate(v)], dtype=float).reshape(-1, 2)
    n = _distinct(pts)
    if n < 3:
        raise _fail(src, f"{at} has fewer than 3 distinct points ({n}); a polygon needs at "
                         "least 3 corners")
    return pts


def _polygon(v, src, name, path, syn: _Syntax) -> Polygon:
    """A lon/lat polygon of its rings (the outline, then any holes)."""
    if not isinstance(v, list) or not v:
        raise _fail(src, f"{_at(name, path)} is {_show(v)}, not a list of rings (the outline "
                         f"[{syn.position}, ...], then any holes); {syn.fix}")
    paths = [_join(path, f"[{k}]") for k in range(len(v))]
    rings = [_ring(r, src, name, at, syn) for r, at in zip(v, paths)]
    return _shape(rings, src, name, path, paths)


def _shape(rings, src, name, path, ring_paths) -> Polygon:
    """The polygon of checked (lon, lat) rings, refused when it has no area or is invalid."""
    for r, at in zip(rings, ring_paths):
        if _collinear(r):
            raise _fail(src, f"{_at(name, at)} has no area (its points lie on one line)")
    poly = Polygon(rings[0], rings[1:])
    if not poly.is_valid:
        raise _fail(src, f"{_at(name, path)} is not a valid polygon "
                         f"({shapely.is_valid_reason(poly)}); fix it (QGIS: Vector > Geometry "
                         "Tools > Check Validity)")
    return poly


def _project(geom_ll, crs, src, where):
    """A lon/lat shapely polygon projected into ``crs``, its edges densified (every 1/20 of an
    edge, so long edges stay faithful), checked for validity."""
    def dense(ring):
        pts = np.asarray(ring.coords, dtype=float)[:, :2]
        t = np.linspace(0, 1, 21)[1:, None]
        d = np.vstack([pts[:1]] + [a + t * (b - a) for a, b in zip(pts[:-1], pts[1:])])
        x, y = from_lonlat(crs, d[:, 0], d[:, 1])
        xy = np.column_stack([x, y])
        if not np.isfinite(xy).all():  # e.g. a pole, in a projection that cannot reach it
            raise _fail(src, f"{where} cannot be projected into the bathymetry's CRS; check "
                             "that it is near the dive site")
        return xy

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
    or geometry, GeometryCollections of them included); other geometry types are refused."""
    out = []

    def visit(o, name, path):
        at = _at(name, path) if path else "the file"
        if not isinstance(o, dict):
            if not path:
                raise _fail(src, f"holds {_show(o)} at its top level, not a GeoJSON object; give "
                                 "a FeatureCollection, a Feature or a Polygon or MultiPolygon "
                                 "geometry (or a QGroundControl .plan)")
            raise _fail(src, f"{at} is {_show(o)}, not a GeoJSON object (a Feature or a "
                             f"geometry); {_REEXPORT}")
        kind = o.get("type", _MISSING)
        if kind is _MISSING:
            if not path and ("fileType" in o or "geoFence" in o):
                raise _fail(src, f"fileType is {_show(o.get('fileType', _MISSING))}, not "
                                 "\"Plan\": not a QGroundControl .plan (nor GeoJSON: no 'type'); "
                                 f"{_RESAVE}")
            raise _fail(src, f"{at} is not a GeoJSON object (no 'type'); give a "
                             "FeatureCollection, a Feature or a Polygon or MultiPolygon geometry")
        if not isinstance(kind, str):
            raise _fail(src, f"{_at(name, _join(path, 'type'))} is {_show(kind)}, not a GeoJSON "
                             f"type name; {_REEXPORT}")
        if kind == "FeatureCollection":
            feats = o.get("features", _MISSING)
            if not isinstance(feats, list):
                raise _fail(src, f"{_join(path, 'features')} is {_show(feats)}, not a list of "
                                 f"Features; {_REEXPORT}")
            for i, f in enumerate(feats):
                props = f.get("properties") if isinstance(f, dict) else None
                props = props if isinstance(props, dict) else {}  # null or odd: no name
                visit(f, str(props.get("name") or props.get("id") or f"feature {i + 1}"),
                      _join(path, f"features[{i}]"))
        elif kind == "Feature":
            g = o.get("geometry", _MISSING)
            if g is None or g is _MISSING:
                raise _fail(src, f"{_at(name, _join(path, 'geometry'))} is {_show(g)}: a zone or "
                                 "an area needs a Polygon or MultiPolygon geometry; draw it, or "
                                 "delete the feature")
            visit(g, name, _join(path, "geometry"))
        elif kind in ("Polygon", "MultiPolygon"):
            cpath = _join(path, "coordinates")
            coords = o.get("coordinates", _MISSING)
            if kind == "Polygon":
                out.append((name, _polygon(coords, src, name, cpath, _GEOJSON)))
                return
            if not isinstance(coords, list) or not coords:
                raise _fail(src, f"{_at(name, cpath)} is {_show(coords)}, not a list of polygons "
                                 "(a MultiPolygon's coordinates are [polygon, ...], each a list "
                                 f"of rings); {_REEXPORT}")
            parts = [_polygon(c, src, name, _join(cpath, f"[{k}]"), _GEOJSON)
                     for k, c in enumerate(coords)]
            out.append((name, MultiPolygon(parts)))
        elif kind == "GeometryCollection":
            geoms = o.get("geometries", _MISSING)
            if not isinstance(geoms, list) or not geoms:
                raise _fail(src, f"{_at(name, _join(path, 'geometries'))} is {_show(geoms)}, not "
                                 f"a list of Polygon or MultiPolygon geometries; {_REEXPORT}")
            for k, g in enumerate(geoms):
                visit(g, name, _join(path, f"geometries[{k}]"))
        else:
            raise _fail(src, f"{at} is a {kind[:30]}; zones and areas must be polygons or "
                             "multipolygons (GeoJSON Polygon or MultiPolygon geometries, alone "
                             "or in Features)")

    try:
        visit(obj, "geometry", "")
    except RecursionError:  # GeometryCollections nested past any real file
        raise _fail(src, "is nested too deeply to be a zone or area file") from None
    return out


def _inclusion(o, src, name, path) -> bool:
    # a string "false" would be truthy: a no-go zone read as the operating area
    v = o.get("inclusion", True)  # QGroundControl's default
    if not isinstance(v, bool):
        raise _fail(src, f"{_at(name, _join(path, 'inclusion'))} is {_show(v)}; it must be true "
                         "(inside the fence: the operating area) or false (a no-go zone)")
    return v


def _qgc_list(fence, key, src):
    v = fence.get(key)
    if v is None:  # absent or null: none of them
        return []
    if not isinstance(v, list):
        raise _fail(src, f"geoFence.{key} is {_show(v)}, not a list; QGroundControl writes "
                         f"\"{key}\": [...] (empty when there are none)")
    return v


def _qgc_fence(obj, src):
    """([(name, lon/lat geometry, inclusion)]) of a QGroundControl .plan geofence; a circle's
    geometry is ``("circle", lat, lon, radius_m)``."""
    fence = obj.get("geoFence")
    if fence is None:  # no geofence (or null): nothing in it
        return []
    if not isinstance(fence, dict):
        raise _fail(src, f"geoFence is {_show(fence)}, not an object; QGroundControl writes "
                         "{\"circles\": [...], \"polygons\": [...], \"version\": 2}")
    out = []
    for i, p in enumerate(_qgc_list(fence, "polygons", src)):
        name, path = f"geofence polygon {i + 1}", f"geoFence.polygons[{i}]"
        if not isinstance(p, dict):
            raise _fail(src, f"{_at(name, path)} is {_show(p)}, not an object with 'polygon' "
                             f"and 'inclusion'; {_RESAVE}")
        inclusion = _inclusion(p, src, name, path)
        ring = _ring(p.get("polygon", _MISSING), src, name, _join(path, "polygon"), _QGC)
        poly = _shape([ring], src, name, _join(path, "polygon"), [_join(path, "polygon")])
        out.append((name, poly, inclusion))
    for i, c in enumerate(_qgc_list(fence, "circles", src)):
        name, path = f"geofence circle {i + 1}", f"geoFence.circles[{i}]"
        if not isinstance(c, dict):
            raise _fail(src, f"{_at(name, path)} is {_show(c)}, not an object with 'circle' and "
                             f"'inclusion'; {_RESAVE}")
        inclusion = _inclusion(c, src, name, path)
        circ = c.get("circle", _MISSING)
        cpath = _join(path, "circle")
        if not isinstance(circ, dict):
            raise _fail(src, f"{_at(name, cpath)} is {_show(circ)}; a circle is "
                             "{\"center\": [lat, lon], \"radius\": metres}")
        lon, lat = _position(circ.get("center", _MISSING), src, name, _join(cpath, "center"),
                             _QGC)
        radius = circ.get("radius", _MISSING)
        if not (_is_number(radius) and _finite(radius) and radius > 0):
            raise _fail(src, f"{_at(name, _join(cpath, 'radius'))} is {_show(radius)}; give the "
                             "circle's radius in metres, a positive number")
        out.append((name, ("circle", lat, lon, float(radius)), inclusion))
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
    if p.is_dir():
        raise InputError(f"{p}: is a directory; give a GeoJSON polygon file or a QGroundControl "
                         ".plan with a geofence")
    other = _OTHER_VECTOR.get(p.suffix.lower())
    fix = (f"it looks like {other}: export it from QGIS as GeoJSON in EPSG:4326" if other
           else "give GeoJSON or a QGroundControl .plan")
    try:
        raw = p.read_bytes()
    except OSError as exc:
        raise InputError(f"{p}: cannot be read ({exc.strerror or exc}); {fix}") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{p}: not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset "
                         f"{exc.start}); " + (fix if other else "GeoJSON and .plan files are "
                                              "UTF-8 JSON: save it as UTF-8")) from None
    if not text.strip():
        raise InputError(f"{p}: the file is empty; give a GeoJSON polygon file or a "
                         "QGroundControl .plan with a geofence")
    try:
        return p, json.loads(text)
    except RecursionError:
        raise InputError(f"{p}: nested too deeply to be GeoJSON or a .plan; {fix}") from None
    except ValueError as exc:
        raise InputError(f"{p}: not valid JSON ({str(exc).splitlines()[0]}); {fix}") from None


def _is_qgc(obj) -> bool:
    return isinstance(obj, dict) and obj.get("fileType") == "Plan"


def _to_projected(item, crs, src):
    name, g = item[0], item[1]
    if isinstance(g, tuple) and g[0] == "circle":
        _, lat, lon, radius = g
        x, y = from_lonlat(crs, np.array([lon]), np.array([lat]))
        if not (np.isfinite(x).all() and np.isfinite(y).all()):
            raise _fail(src, f"{name} cannot be projected into the bathymetry's CRS; check that "
                             "it is near the dive site")
        return Point(float(x[0]), float(y[0])).buffer(radius, quad_segs=QUAD_SEGS)
    return _project(g, crs, src, name)


def _union(geoms, src, what):
    # overlapping parts of a MultiPolygon are not checked one against another when read; their
    # union can still fail where the geometry is degenerate
    try:
        return unary_union(geoms)
    except shapely.errors.GEOSException as exc:
        raise _fail(src, f"the {what} cannot be combined ({str(exc).splitlines()[0]}); check "
                         "its polygons (QGIS: Vector > Geometry Tools > Check Validity)") from None


def _fence_items(obj, p, inclusion: bool):
    items = [it for it in _qgc_fence(obj, p) if it[2] == inclusion]
    if not items:
        kind = "inclusion" if inclusion else "exclusion"
        raise _fail(p, f"the plan's geofence has no {kind} polygon or circle; draw one in "
                       "QGroundControl's GeoFence tab, or give a GeoJSON file")
    return items


def _geojson_items(obj, p):
    items = _geojson_polygons(obj, p)
    if not items:
        raise _fail(p, "holds no polygon; draw the polygons (GeoJSON Polygon or MultiPolygon, "
                       "lon/lat) or leave the option out")
    return items


def read_zones(path, crs) -> list:
    """No-go zones of a GeoJSON file (every polygon) or a QGroundControl .plan (its exclusion
    polygons and circles), projected into ``crs``. A file that is not one is refused with an
    :class:`~auvmission.core.errors.InputError` naming the file and the offending value."""
    p, obj = _read(path)
    items = _fence_items(obj, p, False) if _is_qgc(obj) else _geojson_items(obj, p)
    digest = sha256_file(p)
    return [Zone(it[0], _to_projected(it, crs, p), str(p), digest) for it in items]


def read_area(path, crs):
    """The operating area of a GeoJSON file (the union of its polygons) or a QGroundControl
    .plan (the union of its inclusion polygons and circles), projected into ``crs`` (refusals
    as :func:`read_zones`)."""
    p, obj = _read(path)
    items = _fence_items(obj, p, True) if _is_qgc(obj) else _geojson_items(obj, p)
    return _union([_to_projected(it, crs, p) for it in items], p, "operating area")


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
                         zones_source=", ".join(sources) or None,
                         area_sha256=None if area_geom is None else sha256_file(area))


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
    digest = sha256_file(p)
    zones = [Zone(it[0], _to_projected(it, crs, p), str(p), digest) for it in items if not it[2]]
    area = _union(inside, p, "geofence's inclusion area") if inside else None
    return FieldGeometry(crs=crs, area=area, zones=tuple(zones),
                         buffer_m=buffer_m, area_source=str(p) if inside else None,
                         zones_source=str(p) if zones else None,
                         area_sha256=digest if inside else None)


# ---------------------------------------------------------------------------- on the raster
# A zone or an area is drawn in one tool and the raster comes from another; a polygon that lies
# nowhere near the raster is almost always a mistake (lat and lon exchanged, a file of another
# site), and one that would otherwise pass unnoticed: a zone off the raster constrains nothing,
# an area off it leaves nothing to plan or check.

def _distance_text(d_m: float) -> str:
    return f"{d_m / 1000:.3g} km" if d_m >= 1000 else f"{d_m:.0f} m"


def _raster_box(bounds, crs, field_crs):
    """The raster's bounds as a polygon in the field's CRS."""
    g = shapely.box(*[float(v) for v in bounds])
    if crs is None or field_crs is None or crs == field_crs:
        return g
    dense = g.segmentize(max(g.length / 400.0, 1e-9))
    return _reproject(dense, lambda x, y: transform_xy(crs, field_crs, x, y))


def _lonlat_span(box_, crs) -> str:
    """``42.22853..42.25931 N, -70.73959..-70.67223 E``: where the raster lies, in degrees."""
    xy = shapely.get_coordinates(box_.segmentize(max(box_.length / 400.0, 1e-9)))
    lon, lat = to_lonlat(crs, xy[:, 0], xy[:, 1])
    return (f"{np.nanmin(lat):.5f}..{np.nanmax(lat):.5f} N, "
            f"{np.nanmin(lon):.5f}..{np.nanmax(lon):.5f} E")


def swapped_onto(geom, crs, box_) -> bool:
    """Whether ``geom`` (projected into ``crs``) would overlap ``box_`` if the latitude and the
    longitude of each of its vertices were exchanged: the usual cause of a polygon far off the
    raster (a file written [lat, lon] where [lon, lat] was meant, or the other way round)."""
    xy = shapely.get_coordinates(geom)
    with np.errstate(invalid="ignore"):
        lon, lat = to_lonlat(crs, xy[:, 0], xy[:, 1])
        ok = np.isfinite(lon) & np.isfinite(lat) & (np.abs(lon) <= 90.0)  # a latitude then
        if not ok.all():
            return False
        x, y = from_lonlat(crs, lat, lon)
    pts = np.column_stack([x, y])
    if not np.isfinite(pts).all():
        return False
    return bool(shapely.multipoints(pts).convex_hull.intersects(box_))


def check_field_on_raster(field_geom, bounds, crs=None) -> list:
    """The plausibility of a field (a :class:`FieldGeometry`, or None) against the raster it
    is used with, whose ``bounds`` (x0, y0, x1, y1) are in ``crs`` (default: the field's own
    CRS, which the readers project every file into).

    The operating area must overlap the raster: an InputError says how far off it lies, and
    whether exchanging lat and lon would put it on the raster. A no-go zone whose buffer does
    not reach the raster constrains nothing over it: it stays, and a warning (the list
    returned, one sentence each) names it, says how far off it lies and gives the same hint. A
    zone partly on the raster, or off it but within its buffer of it, is what it should be."""
    fg = field_geom
    if fg is None or fg.empty:
        return []
    box_ = _raster_box(bounds, crs, fg.crs)
    where = _lonlat_span(box_, fg.crs)

    def hint(geom) -> str:
        if swapped_onto(geom, fg.crs, box_):
            return " (are lat and lon swapped? with them exchanged it lies on the raster)"
        return ""

    if fg.area is not None and not fg.area.intersects(box_):
        d = float(fg.area.distance(box_))
        raise InputError(
            f"{fg.area_source or '--area'}: the operating area lies entirely off the raster, "
            f"{_distance_text(d)} from it{hint(fg.area)}; give an area over the raster "
            f"({where})")
    out = []
    for z in fg.zones:
        d = float(z.geometry.distance(box_))
        if d <= fg.buffer_m:
            continue
        out.append(
            f"{z.source or fg.zones_source or '--avoid'}: no-go zone {z.name!r} lies entirely off "
            f"the raster, {_distance_text(d)} from it{hint(z.geometry)}, so it constrains "
            f"nothing over the raster; check its coordinates (the raster spans {where})")
    return out


def checked_against(field_geom, xy) -> dict:
    """:meth:`FieldGeometry.checked` of ``field_geom``, or, without one (None or empty),
    ``{"area": None, "zones": []}``: nothing to check against."""
    if field_geom is None or field_geom.empty:
        return {"area": None, "zones": []}
    return field_geom.checked(xy)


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
