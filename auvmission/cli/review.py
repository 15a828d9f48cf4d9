"""``auvmission review``: the dive that comes back, its log against the mission it flew."""

from __future__ import annotations

import sys

import click

from .common import (
    band_option,
    check_outputs,
    crs_option,
    handle_errors,
    overwrite_option,
    values_option,
)


@click.command("review")
@click.argument("log", type=click.Path(dir_okay=False))
@click.option("--mission", "mission_path", required=True, type=click.Path(dir_okay=False),
              help="The mission file the vehicle flew (the .waypoints or .plan uploaded for "
              "an ArduPilot log; any mission file for a navigation CSV).")
@click.option("--bathy", "bathy_path", default=None, type=click.Path(dir_okay=False),
              help="Bathymetry raster (GeoTIFF) of the dive site: adds the validator's "
              "prediction of the mission (duration, energy, images) and the feature-space "
              "coverage really achieved (held-out M_K and M_C of the flown track, the clusters "
              "not visited). Needs --vehicle.")
@click.option("--vehicle", default=None,
              help="Vehicle profile name (see `auvmission vehicles`) or a path to a profile "
              ".toml: the planned image count, the waypoint radius, and with --bathy the "
              "validator's prediction.")
@click.option("-o", "--output", "output", default=None, type=click.Path(dir_okay=False),
              help="Write the review as one self-contained HTML page (opens offline, prints).")
@click.option("--json", "json_path", default=None, is_flag=False, flag_value="-",
              type=click.Path(dir_okay=False, allow_dash=True),
              help="Write the review as JSON to this file; --json alone (or --json -) prints it "
              "on stdout instead of the summary.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="The seed the plan was made with (--seed of plan or export): the held-out "
              "fits of the coverage are then the plan's own, never its feature space's seed.")
@click.option("--no-coverage", "no_coverage", is_flag=True, default=False,
              help="With --bathy, skip the feature-space coverage (the held-out fits take a "
              "while on a new site).")
@click.option("--cache-dir", "cache_dir", default=None, metavar="DIR",
              type=click.Path(file_okay=False),
              help="Folder of the site cache, where the features and held-out fits of a site "
              "are kept and reused (those `plan` made for the same raster, features and "
              "seed included). Default: $AUVMISSION_CACHE, else the user's cache folder.")
@click.option("--no-cache", "no_cache", is_flag=True, default=False,
              help="Neither read nor write the site cache (the results are the same).")
@values_option
@band_option
@crs_option
@overwrite_option
@handle_errors
def review(log, mission_path, bathy_path, vehicle, output, json_path, seed, no_coverage,
           cache_dir, no_cache, values, band, raster_crs, overwrite):
    """Review the flown dive in LOG against the mission it flew.

    LOG: an ArduPilot telemetry log (.tlog), dataflash log (.BIN, or gzipped .BIN.gz) or a
    navigation-log CSV (columns time_s or t_auto_s or time_boot_ms, lat, lon, depth_m; optional
    mission_current, mode, armed). Reports the NAV items reached (N of M), the flown duration
    (AUTO start to the last item reached), per leg the time, the cross-track error (max, p95)
    and the depth error; the images the camera reported, where, against those planned; the
    energy used against the validator's prediction; with --bathy, the feature-space coverage
    achieved and where the nearest clusters not yet visited are. Exit code 0, or 2 for an
    unusable input (a file that is not a log, a mission the vehicle did not fly).
    """
    from .. import formats
    from ..core.cache import SiteCache
    from ..core.bounds import MAX_PLAN_CELLS
    from ..core.errors import InputError
    from ..core.io import check_output
    from ..review.analysis import review as review_dive
    from ..review.logs import read_log
    from ..review.report import to_json, write_html, write_json
    from ..terrain.bathymetry import Bathymetry
    from ..vehicle.profile import load_vehicle

    to_stdout = json_path == "-"
    check_outputs({"LOG": log, "--mission": mission_path, "--bathy": bathy_path,
                   "--vehicle": vehicle},
                  {"-o": output, "--json": None if to_stdout else json_path})
    for out in (output, None if to_stdout else json_path):
        if out:
            check_output(out, overwrite)
    if bathy_path is not None and vehicle is None:
        raise InputError("--bathy needs --vehicle: the validator's prediction and the coverage "
                         "are for one vehicle profile (e.g. --vehicle bluerov2)")
    prof = load_vehicle(vehicle) if vehicle is not None else None
    mission = formats.read(mission_path)
    dive = read_log(log)
    bathy = None
    if bathy_path is not None:
        bathy = Bathymetry.open(bathy_path, values=values, crs=raster_crs, band=band,
                                max_cells=MAX_PLAN_CELLS)
    cache = SiteCache.from_options(cache_dir, no_cache)
    rev = review_dive(dive, mission, vehicle=prof, bathymetry=bathy, mission_path=mission_path,
                      seed=seed, cache=cache, coverage=not no_coverage)
    echo = (lambda text: click.echo(text, err=True)) if to_stdout else click.echo
    for line in rev.summary_lines():
        echo(line)
    if to_stdout:
        click.echo(to_json(rev))
    elif json_path:
        write_json(json_path, rev, overwrite)
        echo(f"review written to {json_path}")
    if output:
        write_html(output, rev, overwrite)
        echo(f"review page written to {output}")
    sys.exit(0)
