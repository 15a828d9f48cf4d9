"""``auvmission info``: what a bathymetry raster holds and how it will be read."""

from __future__ import annotations

import click

from .common import area_option, band_option, crs_option, handle_errors, values_option


def _row(key: str, value) -> str:
    return f"{key:<16} {value}"


#: Metadata keys (dataset or band, any case) that name a raster's vertical datum.
DATUM_KEYS = ("vertical_datum", "verticaldatum", "vert_datum", "vertical_crs", "vertical_cs",
              "vertical_reference", "height_datum", "depth_datum", "sounding_datum",
              "chart_datum")
#: What ``info`` says of a raster that names no vertical datum.
UNKNOWN_DATUM = "unknown (depths are taken as below the sea surface at --water-level 0)"


def vertical_datum(path) -> tuple:
    """``(name, where)`` of the vertical datum the raster at ``path`` names: the vertical part
    of a compound CRS (``VERT_CS``/``VERTCRS`` in its WKT), else a metadata tag such as
    ``VERTICAL_DATUM``; ``(None, "")`` where it names none (or cannot be read here: the
    reading of the depths says why)."""
    import re

    import rasterio

    try:
        with rasterio.open(path) as src:
            wkt = src.crs.to_wkt() if src.crs is not None else ""
            tags = [("metadata", src.tags())] + [(f"band {b} metadata", src.tags(b))
                                                 for b in src.indexes]
    except Exception:  # noqa: BLE001 - Bathymetry.open says what is wrong with the file
        return None, ""
    m = re.search(r'\b(?:VERT_CS|VERTCRS|VERTICALCRS)\s*\[\s*"([^"]*)"', wkt or "")
    if m:
        return m.group(1) or "unnamed", "the raster's compound CRS"
    for where, found in tags:
        for k, v in (found or {}).items():
            key = re.sub(r"[^a-z]", "_", str(k).lower()).strip("_")
            if (key in DATUM_KEYS or key.replace("_", "") in DATUM_KEYS) and str(v).strip():
                return " ".join(str(v).split())[:80], f"{where} {k}"
    return None, ""


def datum_words(name, where) -> str:
    """The ``vertical datum`` row of ``info``."""
    if name is None:
        return UNKNOWN_DATUM
    return (f"{name} (from {where}); depths are below it: give the sea surface's height above "
            "it during the dive with --water-level")


def describe(bathy, datum=None) -> list[str]:
    """The lines ``info`` prints for a loaded :class:`~auvmission.terrain.bathymetry.Bathymetry`
    (``datum``: :func:`vertical_datum` of its file, else not said)."""
    from ..terrain.resolution import budgets_served

    xres, yres = bathy.res
    x0, y0, x1, y1 = bathy.bounds
    lon, lat = bathy.xy_to_lonlat([x0, x1], [y0, y1])
    crs_text = bathy.crs_string
    if not crs_text.startswith("EPSG:"):
        crs_text = "custom (WKT)"
    valid = int(bathy.valid.sum())
    lines = [
        _row("file", bathy.source or "-"),
        _row("crs", f"{crs_text} ({bathy.crs.name})"),
        _row("size", f"{bathy.cols} x {bathy.rows} cells (cols x rows)"),
        _row("resolution", f"{xres:.4f} x {yres:.4f} m"),
        _row("budgets", budgets_served(bathy.cell_size)),
        _row("bounds", f"x {x0:.2f} .. {x1:.2f}, y {y0:.2f} .. {y1:.2f} m"),
        _row("bounds lon/lat", f"{lon[0]:.5f} .. {lon[1]:.5f} E, {lat[0]:.5f} .. {lat[1]:.5f} N"),
    ]
    if valid:
        lo, hi = bathy.depth_range()
        lines.append(_row("depth", f"{lo:.2f} .. {hi:.2f} m (positive down)"))
    lines += [
        _row("valid", f"{valid} cells ({100 * bathy.valid_fraction:.1f} %)"),
        _row("values", f"{bathy.values}: {bathy.values_reason}"),
    ]
    if datum is not None:
        lines.append(_row("vertical datum", datum_words(*datum)))
    for note in bathy.notes:
        lines.append(_row("note", note))
    if bathy.sha256:
        lines.append(_row("sha256", bathy.sha256))
    return lines


@click.command("info")
@click.argument("bathy", metavar="BATHY")
@values_option
@band_option
@crs_option
@area_option
@handle_errors
def info(bathy, values, raster_crs, area, band):
    """Describe the bathymetry raster BATHY (any GDAL raster, e.g. a GeoTIFF).

    Prints its CRS, size, resolution (m), bounds, depth range (m, positive down), the fraction
    of valid cells, how the values were read (elevations or depths, and why), the vertical
    datum the depths are below where the raster names one (its CRS or metadata; else unknown,
    and the depths are taken as below the sea surface at --water-level 0) and any
    normalisation applied, such as a reprojection of a lon/lat raster to UTM.
    """
    from ..terrain.bathymetry import Bathymetry

    b = Bathymetry.open(bathy, values=values, crs=raster_crs, area=area, band=band)
    click.echo("\n".join(describe(b, datum=vertical_datum(bathy))))
