"""``auvmission info``: what a bathymetry raster holds and how it will be read."""

from __future__ import annotations

import click

from .common import area_option, band_option, crs_option, handle_errors, values_option


def _row(key: str, value) -> str:
    return f"{key:<16} {value}"


def describe(bathy) -> list[str]:
    """The lines ``info`` prints for a loaded :class:`~auvmission.terrain.bathymetry.Bathymetry`."""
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
    of valid cells, how the values were read (elevations or depths, and why) and any
    normalisation applied, such as a reprojection of a lon/lat raster to UTM.
    """
    from ..terrain.bathymetry import Bathymetry

    b = Bathymetry.open(bathy, values=values, crs=raster_crs, area=area, band=band)
    click.echo("\n".join(describe(b)))
