"""``auvmission plot``: a figure of a plan or of any mission file over its bathymetry."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from ..planners.plan import SurveyPlan, is_survey_plan, plan_bathymetry
from .common import (
    bathy_option,
    seed_option,
    vehicle_option,
    check_outputs,
    crs_option,
    echo_warnings,
    handle_errors,
    overwrite_option,
    plan_raster,
    band_option,
    values_option,
)

#: Rasters with more cells than this are read only around the path (plus a margin).
FULL_RASTER_MAX_CELLS = 4_000_000
#: Margin around the path when the raster is read in part (m).
CROP_MARGIN_M = 1000.0


def _zoomed(xy, margin: float = 0.25, least_m: float = 200.0):
    """(xmin, xmax, ymin, ymax) of the path plus a margin on every side."""
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    pad = np.maximum((hi - lo) * margin, least_m)
    return (lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1])


class _LonLat:
    """The part of a plan/mission that ``bathymetry_for_mission`` needs."""

    def __init__(self, ll):
        self._ll = ll

    def lonlat(self):
        return self._ll


def _read_bathy(path, ll, values, crs, band=None):
    import rasterio
    from rasterio.errors import RasterioIOError

    from ..terrain.bathymetry import Bathymetry
    from ..core.errors import BathymetryError
    from ..predive.validate import bathymetry_for_mission

    p = Path(path)
    if not p.exists():
        raise BathymetryError(f"{p}: no such bathymetry file")
    try:
        with rasterio.open(p) as src:
            cells = src.width * src.height
    except RasterioIOError:
        cells = 0  # Bathymetry.open says what is wrong with it
    if cells > FULL_RASTER_MAX_CELLS:
        return bathymetry_for_mission(_LonLat(ll), p, values=values, crs=crs,
                                      margin_m=CROP_MARGIN_M, band=band)
    bathy = Bathymetry.open(p, values=values, crs=crs, band=band)
    return bathy


@click.command("plot")
@click.argument("plan_or_mission", type=click.Path(dir_okay=False))
@bathy_option("plot")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Figure to write (.png).")
@click.option("--kind", type=click.Choice(["map", "profile", "feature-distance"]), default="map",
              show_default=True,
              help="map: the path over the site; profile: the dive profile along track (needs a "
              "vehicle); feature-distance: every cell's feature distance to the path, with its "
              "histogram.")
@click.option("--background", type=click.Choice(["depth", "clusters"]), default="depth",
              show_default=True,
              help="Map background: hillshaded depths, or the feature-space clusters.")
@vehicle_option(command="plot")
@click.option("--format", "fmt", default=None,
              help="Mission format when the extension does not tell (cola2, mavlink, csv, ...).")
@click.option("--features", default="geometric", show_default=True,
              help="Features for the clusters and the feature distance: 'geometric' or a "
              "feature raster from `auvmission features` on the same grid.")
@seed_option("plot")
@click.option("--title", default=None, help="Figure title.")
@click.option("--zoom", is_flag=True, default=False,
              help="Map: show the path's surroundings only (its extent plus a margin), not the "
              "whole raster.")
@values_option
@band_option
@crs_option
@overwrite_option
@handle_errors
def plot(plan_or_mission, bathy_path, output, kind, background, vehicle, fmt, features, seed,
         title, zoom, values, raster_crs, overwrite, band):
    """Draw PLAN_OR_MISSION (a plan from `auvmission plan`, or any mission file) over the
    bathymetry: a map (depths or clusters), its dive profile or its feature-distance map."""
    import numpy as np

    from .. import formats
    from ..core.errors import InputError
    from ..core.geo import from_lonlat
    from ..core.io import check_output

    check_outputs({"PLAN_OR_MISSION": plan_or_mission, "--bathy": bathy_path,
                   **(plan_raster(plan_or_mission, bathy_path) if fmt is None else {}),
                   "--features": features, "--vehicle": vehicle}, {"-o": output})
    check_output(output, overwrite)
    if Path(output).suffix.lower() != ".png":
        raise InputError(f"{output}: figures are PNG; give a .png output")
    src = Path(plan_or_mission)
    if not src.exists():
        raise InputError(f"{src}: no such plan or mission file")
    plan = mission = None
    if fmt is None and is_survey_plan(src):
        plan = SurveyPlan.load(src)
        ll = plan.lonlat()
        name = src.stem
        file_vehicle = plan.vehicle
    else:
        mission = formats.read(src, fmt=fmt)
        ll = mission.lonlat()
        name = mission.name or src.stem
        file_vehicle = mission.vehicle
    if len(ll) == 0:
        raise InputError(f"{src}: has no waypoints to draw")
    if plan is not None:
        bathy = plan_bathymetry(plan, src, bathy_path, values=values, crs=raster_crs,
                                warn=lambda w: echo_warnings([w]), band=band)
    elif bathy_path is None:
        raise InputError(f"{src}: drawing a mission file needs the bathymetry: add --bathy "
                         "BATHY.tif")
    else:
        bathy = _read_bathy(bathy_path, ll, values, raster_crs, band)
    x, y = from_lonlat(bathy.crs, ll[:, 0], ll[:, 1])
    xy = np.column_stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    x0, y0, x1, y1 = bathy.bounds
    if not ((xy[:, 0] >= x0) & (xy[:, 0] <= x1) & (xy[:, 1] >= y0) & (xy[:, 1] <= y1)).any():
        raise InputError(f"{src}: no waypoint lies on the bathymetry {bathy.source}; give the "
                         "raster of this site")

    if kind == "profile":
        from ..plot import plot_profile
        from ..predive.validate import validate, validate_file
        from ..vehicle.profile import load_vehicle

        vname = vehicle or file_vehicle
        if not vname:
            raise InputError(f"{src}: names no vehicle; give --vehicle for the dive profile")
        prof = load_vehicle(vname)
        if plan is not None:
            from ..mission.model import Mission

            m = Mission.from_plan(plan, prof, bathy)
            report = validate(m, bathy, prof, source=str(src))
        else:
            report = validate_file(src, bathy, prof, fmt=fmt, mission=mission)
        plot_profile(report, output, overwrite=overwrite, title=title)
        click.echo(f"dive profile ({report.verdict}) drawn in {output}")
        return

    from ..plot import plot_feature_distance, plot_paths

    needs_space = kind == "feature-distance" or background == "clusters"
    feats = space = None
    if needs_space:
        from ..pipeline import _load_features
        from ..featurespace.space import FeatureSpace

        feats = _load_features(bathy, features, seed)
        space = FeatureSpace(random_state=seed).fit(feats)
    if kind == "feature-distance":
        plot_feature_distance((feats, space), xy, output, overwrite=overwrite,
                              title=title or f"{name}: feature distance of every cell to the path")
        click.echo(f"feature-distance map drawn in {output}")
        return
    clusters = space.cluster_raster(feats) if background == "clusters" else None
    field = plan.field_geometry() if plan is not None else None
    points, corridors = {}, {}
    if plan is not None:
        if plan.launch is not None:
            points["launch"] = plan.launch
        if plan.recover is not None and (plan.launch is None or
                                         np.hypot(*np.subtract(plan.recover, plan.launch)) > 1):
            points["recovery"] = plan.recover
    vname = vehicle or file_vehicle
    if vname:
        from ..motion.field import Drift, drift_corridor
        from ..vehicle.profile import load_vehicle

        corridor = drift_corridor(xy, Drift.of(load_vehicle(vname)))
        if corridor is not None:
            corridors[name] = corridor
    plot_paths(bathy, {name: xy}, output, background=background, clusters=clusters,
               n_clusters=space.n_clusters_ if space is not None else None,
               title=title, overwrite=overwrite, field=field, corridors=corridors, points=points,
               view=_zoomed(xy) if zoom else None)
    click.echo(f"map drawn in {output}")
