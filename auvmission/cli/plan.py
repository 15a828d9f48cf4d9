"""``auvmission plan``: an informative survey plan from bathymetry, saved as GeoJSON."""

from __future__ import annotations

import click

from .common import (
    PlannerCommand,
    area_option,
    budget_option,
    cache_options,
    check_outputs,
    check_planner,
    crs_option,
    echo_warnings,
    field_options,
    habitat_option,
    handle_errors,
    output_option,
    overwrite_option,
    planning_options,
    band_option,
    tide_options,
    values_option,
    vehicle_option,
)


def _pair(text, what):
    from ..core.errors import InputError

    parts = [p for p in str(text).replace(" ", "").split(",") if p]
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 2:
        raise InputError(f"{what} {text!r}: give two numbers separated by a comma")
    return vals


def _checked_items(survey, problem, water_level_m: float = 0.0) -> list:
    """What the plan was made against, as `validate` says it (:func:`field_items`): the area
    and each zone with its file, SHA-256 and buffer, and the least clearance of the track the
    validator replays (turn arcs included), or of the planned legs where it cannot be
    replayed."""
    import numpy as np

    from ..core.errors import InputError
    from ..mission.findings import field_items
    from ..mission.model import Mission
    from ..motion.field import checked_against
    from ..predive.validate import replayed_xy

    fg = problem.field_geometry
    xy = np.asarray(survey.waypoints, dtype=float)
    if fg is not None and not fg.empty:
        try:
            xy = replayed_xy(Mission.from_plan(survey, problem.vehicle, problem.bathymetry,
                                               water_level_m=water_level_m),
                             problem.bathymetry, problem.vehicle)
        except InputError:
            pass  # the planned legs, straight
    return field_items(checked_against(fg, xy))


@click.command("plan", cls=PlannerCommand)
@click.argument("bathy", type=click.Path(dir_okay=False))
@vehicle_option()
@budget_option("plan")
@click.option("--start", default=None, metavar="E,N",
              help="The launch in the raster's CRS (metres): another spelling of --launch.")
@click.option("--start-latlon", default=None, metavar="LAT,LON",
              help="The launch in WGS 84 degrees: another spelling of --launch.")
@field_options
@planning_options(command="plan")
@habitat_option("plan")
@output_option("plan")
@area_option
@values_option
@band_option
@crs_option
@overwrite_option
@cache_options("plan")
@tide_options("plan")
@handle_errors
def plan(bathy, vehicle, budget, planner, features, start, start_latlon, launch, recover,
         recover_radius, avoid, avoid_buffer, iterations, time_limit, restarts, expansion, seed,
         habitat, params, output, area, values, raster_crs, overwrite, band, cache_dir,
         no_cache, water_level, tide_range):
    """Plan a survey over BATHY that explores its feature space within --budget metres, flyable
    by --vehicle, and save it as GeoJSON (-o plan.geojson).

    The summary gives M_K and M_C twice: held-out (on 5 feature-space fits the planner never
    saw: the numbers to quote) and in-sample (on the centres and mixture it optimised against)."""
    from ..featurespace.heldout import summarise
    from ..core.io import check_output
    from ..pipeline import build_problem, cached_held_out_fits, parse_params, run_planner

    from .common import check_recover_radius_needs_point, site_cache, water_levels

    water_level, tide_range = water_levels(water_level, tide_range)
    check_recover_radius_needs_point(recover, recover_radius)
    check_outputs({"BATHY": bathy, "--habitat": habitat, "--features": features, "--area": area,
                   "--avoid": avoid, "--vehicle": vehicle}, {"-o": output})
    check_output(output, overwrite)
    kw = parse_params(params)
    check_planner(planner)
    cache = site_cache(cache_dir, no_cache)
    s = _pair(start, "--start") if start is not None else None
    ll = _pair(start_latlon, "--start-latlon") if start_latlon is not None else None
    problem = build_problem(bathy, vehicle, budget, features=features, area=area, values=values,
                            crs=raster_crs, start=s, start_latlon=ll, expansion_m=expansion,
                            habitat=habitat, seed=seed, launch=launch, recover=recover,
                            recover_radius_m=recover_radius, avoid=list(avoid) or None,
                            avoid_buffer_m=avoid_buffer, band=band, cache=cache,
                            water_level_m=water_level, tide_range_m=tide_range)
    echo_warnings(problem.warnings)
    result, survey = run_planner(problem, planner, iterations=iterations, time_limit=time_limit,
                                 restarts=restarts, seed=seed, params=kw, progress=True)
    fits = cached_held_out_fits(problem, seed=seed, cache=cache)
    held = summarise(fits.score(result.path, problem.features, problem.sample_spacing_m))
    survey.metrics["held_out"] = {**held, "n_fits": fits.n_fits, "n_centres": fits.n_centres,
                                  "seeds": fits.seeds_}
    from ..vehicle.payload import plan_imaging

    imaging = plan_imaging(survey, problem.vehicle)
    if imaging is not None:
        survey.metrics["imaging"] = imaging
    survey.save(output, overwrite=overwrite)
    m = result.metrics
    n = fits.n_fits
    rows = [
        ("planner", planner),
        ("status", result.status),
        ("length", f"{result.length_m:.0f} m of {budget:g} m"
                   + (f" ({survey.survey_length_m:.0f} m survey, {survey.transit_length_m:.0f} m "
                      "transit)" if survey.transit_length_m > 0 else "")),
        ("M_PD", f"{m['m_pd']:.3f}  (diversity, higher is better)"),
        ("M_K", f"{held['m_k']:.3f} ± {held['m_k_std']:.3f} held-out over {n} fits; "
                f"{m['m_k']:.3f} in-sample  (feature-space coverage, lower is better)"),
        ("M_C", f"{held['m_c']:.2f} ± {held['m_c_std']:.2f} held-out; {m['m_c']:.2f} in-sample"
                "  (clusters visited)"),
    ]
    if m.get("m_h") is not None:
        rows.append(("M_H", f"{m['m_h']:.2f}  (habitat classes visited)"))
    if imaging is not None:
        from ..vehicle.payload import camera_words

        rows.append(("images", f"{imaging['images']} over {imaging['imaged_length_m']:.0f} m "
                     f"imaged, {imaging['imaged_area_m2']:.0f} m2 of seafloor ("
                     f"{camera_words(imaging)} at {problem.vehicle.survey_altitude_m:g} m)"))
    rows += [
        ("waypoints", str(len(result.path))),
        ("time", f"{result.timing.get('wall_s', 0.0):.1f} s"),
        ("written", str(output)),
    ]
    width = max(len(k) for k, _ in rows)
    for k, v in rows:
        click.echo(f"  {k:<{width}}  {v}")
    # its own column: the rows above keep their alignment
    for i, item in enumerate(_checked_items(survey, problem, water_level)):
        click.echo(f"  {'checked against' if i == 0 else '':<15}  {item}")
