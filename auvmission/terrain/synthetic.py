"""Synthetic survey sites with known terrain types and a matching habitat-label raster.

:func:`make_site` builds a deterministic (seeded) site with five terrain types, each a sizeable
contiguous region distinct in geometric features, and labels every cell with its type, so
habitat coverage (M_H) has a ground truth:

====  =======  ===========================================================================
 id   name     terrain
====  =======  ===========================================================================
 0    sand     flat, smooth plain (~18-20 m), long-wavelength undulation of a few cm
 1    reef     rugose outcrops rising 2-4 m above the sand, metre-scale relief: high TRI
 2    slope    the eastern margin drops ~18 m over ~20 % of the width: steep, east-facing
 3    channel  a meandering north-south trough ~9 m deep with a flat floor and steep walls
 4    rubble   a field of small blocks, a few decimetres of relief: moderate roughness
====  =======  ===========================================================================

Depths stay within 10-40 m. The layout (west to east: sand, channel, sand, reef and rubble,
sand, slope) is the same for every seed; the seed moves the channel's meanders, the outcrops and
the field's outline and draws all roughness.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from affine import Affine

from .bathymetry import Bathymetry
from ..core.errors import FeatureError, InputError
from ..core.io import atomic_path, check_output

CLASS_NAMES = ["sand", "reef", "slope", "channel", "rubble"]
SAND, REEF, SLOPE, CHANNEL, RUBBLE = range(5)
HABITAT_NODATA = -1
#: The smallest site the layout fits in (cells per side).
MIN_CELLS = 40


@dataclass
class SyntheticSite:
    """A synthetic site: bathymetry, its int16 habitat labels (same grid) and the class names."""

    bathymetry: Bathymetry
    habitat: np.ndarray
    class_names: list = field(default_factory=lambda: list(CLASS_NAMES))
    seed: int = 0
    name: str = "synthetic"

    def class_fractions(self) -> dict:
        """Fraction of labelled cells in each class, by name."""
        lab = self.habitat[self.habitat >= 0]
        return {n: float((lab == i).mean()) for i, n in enumerate(self.class_names)}

    def save(self, folder, overwrite: bool = False, name: str | None = None):
        """Write ``<name>_bathy.tif`` (elevations) and ``<name>_habitat.tif`` into ``folder``.

        Returns the two paths. Both are checked before anything is written, so an existing file
        without ``overwrite`` leaves nothing half-done.
        """

        folder = Path(folder)
        name = name or self.name
        bathy_path = folder / f"{name}_bathy.tif"
        habitat_path = folder / f"{name}_habitat.tif"
        check_output(bathy_path, overwrite)
        check_output(habitat_path, overwrite)
        self.bathymetry.save(bathy_path, overwrite=overwrite)
        self.save_habitat(habitat_path, overwrite=overwrite)
        return bathy_path, habitat_path

    def save_habitat(self, path, overwrite: bool = False) -> Path:
        """The habitat labels as an int16 GeoTIFF (nodata -1) on the bathymetry's grid.

        Tags: ``class_names`` (comma-separated, in id order) and ``CLASS_<id>`` = name.
        """
        import rasterio

        b = self.bathymetry
        rows, cols = self.habitat.shape
        with atomic_path(path, overwrite) as tmp:
            with rasterio.open(
                tmp, "w", driver="GTiff", width=cols, height=rows, count=1, dtype="int16",
                crs=b.crs.to_wkt(), transform=b.transform, nodata=HABITAT_NODATA,
                compress="deflate",
            ) as dst:
                dst.write(self.habitat.astype(np.int16), 1)
                dst.set_band_description(1, "habitat")
                dst.update_tags(class_names=",".join(self.class_names), seed=str(self.seed),
                                **{f"CLASS_{i}": n for i, n in enumerate(self.class_names)})
        return Path(path)


def read_habitat(path):
    """Read a habitat-label GeoTIFF: ``(labels int16 (rows, cols), class_names, transform, crs)``.

    Nodata cells read as -1 (unlabelled).
    """
    import rasterio
    from rasterio.errors import RasterioIOError


    p = Path(path)
    if not p.exists():
        raise FeatureError(f"{p}: no such habitat raster")
    try:
        with rasterio.open(p) as src:
            arr = src.read(1)
            nodata = src.nodata
            tags = src.tags()
            transform, crs = src.transform, src.crs
    except RasterioIOError as exc:
        raise FeatureError(f"{p}: not a raster ({str(exc)[:100]})") from None
    if not np.issubdtype(arr.dtype, np.integer):
        raise FeatureError(f"{p}: habitat labels must be integers, not {arr.dtype}")
    labels = arr.astype(np.int16)
    if nodata is not None:
        labels[arr == nodata] = HABITAT_NODATA
    names = tags.get("class_names")
    names = names.split(",") if names else [f"class_{i}" for i in range(int(labels.max()) + 1)]
    return labels, names, transform, crs


# ---------------------------------------------------------------------- terrain generation
def _smooth_noise(rng, shape, sigma):
    """Gaussian-filtered white noise with unit standard deviation."""
    from scipy.ndimage import gaussian_filter

    field_ = gaussian_filter(rng.standard_normal(shape), sigma, mode="reflect")
    return field_ / (field_.std() or 1.0)


def _blob_union(u, v, centres, radii, wobble):
    """Union of wobbly discs: a signed 'inside' value > 0 within the union."""
    inside = np.full(u.shape, -np.inf)
    for (cu, cv), r in zip(centres, radii):
        inside = np.maximum(inside, 1.0 - np.hypot(u - cu, v - cv) / r)
    return inside + wobble


def make_site(rows: int = 200, cols: int = 200, cell_size_m: float = 5.0, seed: int = 0,
              crs: str = "EPSG:32619", origin=(358000.0, 4680000.0)) -> SyntheticSite:
    """A deterministic synthetic site; ``origin`` is the grid's top-left (north-west) corner.

    The default origin lies in UTM zone 19N near 42.24 N, 70.70 W (Massachusetts Bay).
    """
    rows, cols = int(rows), int(cols)
    if rows < MIN_CELLS or cols < MIN_CELLS:
        raise InputError(f"a synthetic site needs at least {MIN_CELLS} x {MIN_CELLS} cells, "
                         f"not {rows} x {cols}")
    cell = float(cell_size_m)
    if not cell > 0:
        raise InputError(f"cell_size_m must be positive, not {cell_size_m}")
    rng = np.random.default_rng(seed)
    v, u = np.meshgrid((np.arange(rows) + 0.5) / rows, (np.arange(cols) + 0.5) / cols,
                       indexing="ij")  # u: 0 west -> 1 east; v: 0 north -> 1 south
    # Feature scales are set in metres, so the terrain looks alike at other resolutions.
    metres = lambda m: max(m / cell, 0.5)  # noqa: E731 - metres to cells
    size_m = min(rows, cols) * cell
    labels = np.full((rows, cols), SAND, dtype=np.int16)

    # Sand everywhere first: a plain deepening gently to the south, with faint undulation.
    depth = 16.5 + 2.0 * v + 0.05 * _smooth_noise(rng, (rows, cols), metres(0.15 * size_m))

    # Slope: the eastern margin (a wavy edge near u = 0.79) drops 18 m, east-facing.
    edge = 0.79 + 0.015 * _smooth_noise(rng, (rows,), metres(0.2 * size_m))[:, None]
    ramp = np.clip((u - edge) / (0.985 - edge), 0.0, 1.0)
    depth += 21.0 * ramp
    labels[u >= edge] = SLOPE

    # Channel: a meandering north-south trough around u = 0.24, flat floor, cosine walls.
    phase, amp = rng.uniform(0, 2 * np.pi), rng.uniform(0.03, 0.05)
    axis = 0.24 + amp * np.sin(2 * np.pi * 1.2 * v + phase)
    half = 0.085
    x = np.abs(u - axis) / half
    profile = np.where(x < 0.35, 1.0, np.where(x < 1.0, 0.5 * (1 + np.cos(np.pi * (x - 0.35) / 0.65)), 0.0))
    depth += 9.0 * profile
    labels[x < 1.0] = CHANNEL

    # Reef: outcrops in the northern middle; rugose (metre-scale relief on a 2-4 m rise).
    centres, radii = [], []
    for cu, cv in ((0.50, 0.16), (0.62, 0.26), (0.53, 0.36), (0.66, 0.12)):
        centres.append((cu + rng.uniform(-0.01, 0.01), cv + rng.uniform(-0.01, 0.01)))
        radii.append(rng.uniform(0.09, 0.105))
    reef_in = _blob_union(u, v, centres, radii, 0.08 * _smooth_noise(rng, (rows, cols), metres(20)))
    reef = (reef_in > 0) & (labels == SAND)
    weight = np.clip(reef_in / 0.25, 0.0, 1.0) * reef
    rise = 1.5 + 2.0 * np.clip(reef_in, 0, 1)
    rough = 1.4 * _smooth_noise(rng, (rows, cols), metres(3.0))
    depth -= weight * (rise + rough)
    labels[reef] = REEF

    # Rubble: a field in the southern middle; blocks of a few decimetres.
    cu, cv = 0.58 + rng.uniform(-0.015, 0.015), 0.74 + rng.uniform(-0.015, 0.015)
    field_in = (1.0 - np.hypot((u - cu) / 0.19, (v - cv) / 0.18)
                + 0.06 * _smooth_noise(rng, (rows, cols), metres(25)))
    rubble = (field_in > 0) & (labels == SAND)
    weight = np.clip(field_in / 0.1, 0.0, 1.0) * rubble
    blocks = 0.25 * _smooth_noise(rng, (rows, cols), metres(3.0))
    depth += weight * (blocks + 0.3)
    labels[rubble] = RUBBLE

    depth = np.clip(depth, 10.0, 40.0)
    transform = Affine(cell, 0.0, float(origin[0]), 0.0, -cell, float(origin[1]))
    bathy = Bathymetry.from_array(depth, transform, crs, values="depth",
                                  source=f"synthetic:seed={seed}")
    bathy.values_reason = "synthetic site (depths, positive down)"
    return SyntheticSite(bathymetry=bathy, habitat=labels, class_names=list(CLASS_NAMES),
                         seed=seed, name=f"synthetic_seed{seed}")
