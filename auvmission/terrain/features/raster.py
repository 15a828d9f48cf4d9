"""FeatureRaster: a stack of per-cell feature bands on the bathymetry's grid."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from affine import Affine

from ...core.errors import FeatureError
from ...core.geo import parse_crs
from ...core.io import atomic_path

COMPRESSIONS = ("deflate", "lzw", "zstd", None)


def gtiff_options(rows: int, cols: int, compress: str | None = "deflate") -> dict:
    """Creation options of a feature GeoTIFF (float32, one band per feature, NaN nodata).

    Tiled, 512 x 512 blocks (256 or 16 on small rasters), band-interleaved (each block holds one
    feature), BigTIFF when a 4 GiB classic TIFF might not do. ``compress``:

    * ``"deflate"`` (the default; every GDAL reads it): level 1, no predictor. The float
      features barely compress (to about two thirds of their size on real relief: the low
      mantissa bits are noise), so higher levels cost time for a file 1-2 % smaller, and the
      horizontal and floating-point predictors (``PREDICTOR=2``/``3``) make it larger (3 costs
      about 40 % more compression time too). Band interleaving compresses faster and smaller
      than pixel interleaving (by a fifth in time here, 11 % in size);
    * ``"lzw"``: GDAL's LZW (readable everywhere too, but slower and larger than deflate here);
    * ``"zstd"``: level 1 (needs GDAL 2.3+ to read): about four times faster to compress than
      deflate level 1, for a file a few percent larger (GDAL's default zstd level, 9, is slower
      than deflate level 1 and makes the file about a fifth smaller);
    * ``None`` (or ``"none"``): uncompressed.

    GDAL compresses the blocks on one thread per CPU plus one (``NUM_THREADS``; the extra one
    keeps every CPU compressing while the writer hands over blocks and computes the next tile).
    The values are the same whatever the compression: every option here is lossless.
    """
    compress = check_compress(compress)
    side = min(rows, cols)
    block = 512 if side >= 512 else 256 if side >= 256 else 16
    opts = {"tiled": True, "blockxsize": block, "blockysize": block, "interleave": "band",
            "bigtiff": "if_safer"}
    if compress:
        opts["compress"] = compress
        opts["num_threads"] = _n_cpus() + 1
    if compress == "deflate":
        opts["zlevel"] = 1
    elif compress == "zstd":
        opts["zstd_level"] = 1
    return opts


def check_compress(compress: str | None) -> str | None:
    """``compress`` as :func:`gtiff_options` takes it (lower case; ``"none"`` is None), or a
    FeatureError for one it does not."""
    c = None if compress is None else str(compress).lower()
    c = None if c == "none" else c
    if c not in COMPRESSIONS:
        raise FeatureError(f"compression must be deflate, lzw, zstd or none, not {compress!r}")
    return c


def _n_cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class FeatureRaster:
    data: np.ndarray  # float32 (bands, rows, cols), NaN where a cell has no features
    names: list
    transform: Affine
    crs: object
    kind: str = "geometric"
    tags: dict = field(default_factory=dict)

    def __post_init__(self):
        self.crs = parse_crs(self.crs)
        self.data = np.asarray(self.data, dtype=np.float32)
        if self.data.ndim != 3:
            raise FeatureError("feature data must be (bands, rows, cols)")
        if len(self.names) != self.data.shape[0]:
            raise FeatureError(f"{len(self.names)} band names for {self.data.shape[0]} bands")
        self._valid = None

    @property
    def n_features(self) -> int:
        return int(self.data.shape[0])

    @property
    def shape(self):
        return self.data.shape[1:]

    @property
    def valid(self) -> np.ndarray:
        if self._valid is None:
            self._valid = np.isfinite(self.data).all(axis=0)
        return self._valid

    def cell_index(self, x, y):
        t = self.transform
        c = np.floor((np.asarray(x, dtype=float) - t.c) / t.a).astype(np.int64)
        r = np.floor((np.asarray(y, dtype=float) - t.f) / t.e).astype(np.int64)
        rows, cols = self.shape
        out = (r < 0) | (r >= rows) | (c < 0) | (c >= cols)
        return np.where(out, -1, r), np.where(out, -1, c)

    def sample(self, x, y) -> np.ndarray:
        """Features of the cell containing each point, (n, bands) float64; NaN rows outside."""
        r, c = self.cell_index(np.atleast_1d(x), np.atleast_1d(y))
        out = np.full((r.size, self.n_features), np.nan)
        ok = r >= 0
        out[ok] = self.data[:, r[ok], c[ok]].T
        return out

    def valid_values(self, max_n=None, rng=None) -> np.ndarray:
        """Features of valid cells (n, bands) float64; a seeded sample of ``max_n`` of them."""
        idx = np.flatnonzero(self.valid.ravel())
        if max_n is not None and idx.size > max_n:
            idx = np.sort(np.random.default_rng(rng).choice(idx, size=max_n, replace=False))
        flat = self.data.reshape(self.n_features, -1)
        return flat[:, idx].T.astype(np.float64)

    def valid_cells(self, max_n=None, rng=None):
        """(features (n, bands), xy (n, 2)) of valid cells or a seeded sample of them."""
        idx = np.flatnonzero(self.valid.ravel())
        if max_n is not None and idx.size > max_n:
            idx = np.sort(np.random.default_rng(rng).choice(idx, size=max_n, replace=False))
        rows, cols = np.divmod(idx, self.shape[1])
        t = self.transform
        xy = np.column_stack([t.c + (cols + 0.5) * t.a, t.f + (rows + 0.5) * t.e])
        flat = self.data.reshape(self.n_features, -1)
        return flat[:, idx].T.astype(np.float64), xy

    # ------------------------------------------------------------------ I/O
    def save(self, path, overwrite: bool = False, *, compress: str | None = "deflate") -> Path:
        """Write the bands to a float32 GeoTIFF (NaN nodata, band descriptions = names, tags).

        Layout and compression as :func:`gtiff_options` (deflate level 1 by default;
        ``compress="zstd"`` or ``None`` for uncompressed).
        """
        import rasterio

        rows, cols = self.shape
        opts = gtiff_options(rows, cols, compress)
        with atomic_path(path, overwrite) as tmp:
            with rasterio.open(
                tmp, "w", driver="GTiff", width=cols, height=rows, count=self.n_features,
                dtype="float32", crs=self.crs.to_wkt(), transform=self.transform,
                nodata=float("nan"), **opts,
            ) as dst:
                dst.write(self.data)
                for i, name in enumerate(self.names, start=1):
                    dst.set_band_description(i, name)
                dst.update_tags(kind=self.kind, **{k: str(v) for k, v in self.tags.items()})
        return Path(path)

    @classmethod
    def load(cls, path) -> "FeatureRaster":
        import rasterio
        from rasterio.errors import RasterioIOError

        p = Path(path)
        if not p.exists():
            raise FeatureError(f"{p}: no such feature file")
        try:
            with rasterio.open(p) as src:
                data = src.read().astype(np.float32)
                nod = src.nodata
                if nod is not None and np.isfinite(nod):
                    data[data == nod] = np.nan
                names = [d or f"band{i + 1}" for i, d in enumerate(src.descriptions)]
                tags = src.tags()
                crs = src.crs
                transform = src.transform
        except RasterioIOError as exc:
            raise FeatureError(f"{p}: not a feature raster ({str(exc)[:100]})") from None
        if crs is None:
            raise FeatureError(f"{p}: feature raster has no CRS")
        kind = tags.pop("kind", "geometric")
        tags.pop("AREA_OR_POINT", None)
        return cls(data, names, transform, crs.to_wkt(), kind=kind, tags=tags)

    def matches(self, bathymetry) -> bool:
        """True when this raster lies on exactly the bathymetry's grid."""
        return (self.shape == bathymetry.shape
                and np.allclose(tuple(self.transform)[:6], tuple(bathymetry.transform)[:6])
                and self.crs == bathymetry.crs)
