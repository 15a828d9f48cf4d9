"""Coordinate reference systems: lat/lon <-> projected metres, local UTM zones."""

from __future__ import annotations

import functools

import numpy as np
from pyproj import CRS, Transformer
from pyproj.exceptions import CRSError

from .errors import InputError

WGS84 = CRS.from_epsg(4326)


def parse_crs(value) -> CRS:
    """Accept "EPSG:n", a bare EPSG number, WKT, PROJ strings, pyproj or rasterio CRS objects."""
    if isinstance(value, CRS):
        return value
    if value is None:
        raise InputError("no CRS given; name one such as EPSG:32619")
    if hasattr(value, "to_wkt"):
        value = value.to_wkt()
    text = str(value).strip()
    if text.isdigit():
        text = f"EPSG:{text}"
    try:
        return CRS.from_user_input(text)
    except CRSError as exc:
        raise InputError(f"unknown CRS {text[:60]!r}: give an EPSG code such as EPSG:32619") from exc


def crs_to_string(crs) -> str:
    """"EPSG:n" when the CRS has an authority code, else WKT."""
    crs = parse_crs(crs)
    epsg = crs.to_epsg()
    return f"EPSG:{epsg}" if epsg else crs.to_wkt()


def utm_crs_for_lonlat(lon: float, lat: float) -> CRS:
    """The WGS 84 UTM zone containing (lon, lat) (no Norway/Svalbard exceptions)."""
    if not (-180.0 <= lon <= 180.0 and -90.0 <= lat <= 90.0):
        raise InputError(f"({lon}, {lat}) is not a longitude/latitude")
    zone = int(np.floor((lon + 180.0) / 6.0)) % 60 + 1
    return CRS.from_epsg((32600 if lat >= 0 else 32700) + zone)


@functools.lru_cache(maxsize=64)
def _transformer(src: str, dst: str) -> Transformer:
    return Transformer.from_crs(CRS.from_user_input(src), CRS.from_user_input(dst), always_xy=True)


def _key(crs) -> str:
    return parse_crs(crs).to_wkt()


def transform_xy(src, dst, x, y):
    """Vectorised transform of x/y arrays between two CRSs (always x/lon first)."""
    t = _transformer(_key(src), _key(dst))
    xx, yy = t.transform(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
    return np.asarray(xx, dtype=float), np.asarray(yy, dtype=float)


def to_lonlat(crs, x, y):
    return transform_xy(crs, WGS84, x, y)


def from_lonlat(crs, lon, lat):
    return transform_xy(WGS84, crs, lon, lat)
