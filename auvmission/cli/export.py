"""``auvmission export``: write the dive file a vehicle loads, behind the validation gate."""

from __future__ import annotations

import sys

import click

from .common import (
    bathy_option,
    PlannerCommand,
    area_option,
    budget_option,
    cache_options,
    check_outputs,
    check_planner,
    crs_option,
    echo_warnings,
    field_options,
    force_option,
    format_option,
    handle_errors,
    output_option,
    overwrite_option,
    plan_raster,
    planning_options,
    band_option,
    tide_options,
    values_option,
    vehicle_option,
    vertical_mode_option,
)


@click.command("export", cls=PlannerCommand)
@click.argument("source", type=click.Path(dir_okay=False))
@vehicle_option(required=True)
@output_option("export")
@format_option("export")
@bathy_option("export")
@vertical_mode_option("export")
@click.option("--crs", "csv_crs", default=None,
              help="CSV only: latlon (default), utm, or EPSG:n for the coordinate columns.")
@force_option("export")
@click.option("--report", "report_path", default=None, type=click.Path(dir_okay=False),
              help="Also write the pre-dive report of the written file: one self-contained HTML "
              "file (verdict, map, dive profile, findings, vehicle limits, SHA-256 of the file and "
              "the bathymetry) that opens offline and prints.")
@budget_option("export")
@planning_options(command="export")
@click.option("--plan-out", default=None, type=click.Path(dir_okay=False),
              help="One-step export: also save the plan (GeoJSON) here.")
@field_options
@area_option
@values_option
@band_option
@crs_option(flag="--bathy-crs")
@overwrite_option
@cache_options("export")
@tide_options("export")
@handle_errors
def export(source, vehicle, output, fmt, bathy_path, vertical_mode, csv_crs, force, report_path,
           budget, planner, features, iterations, time_limit, restarts, expansion, seed, params,
           plan_out, launch, recover, recover_radius, avoid, avoid_buffer, area, values,
           raster_crs, overwrite, band, cache_dir, no_cache, water_level, tide_range):
    """Write SOURCE as VEHICLE's mission file, after replaying it against the bathymetry.

    SOURCE is a survey plan (.geojson from `auvmission plan`; its bathymetry is found from the
    plan, or given with --bathy) or, for a one-step export, the bathymetry raster itself (with
    --budget and --planner, and --launch, --recover, --avoid and --area as for `plan`). The
    replay checks the operating area and no-go zones the plan was made with (or those given
    with --area and --avoid). A mission that fails validation is not written (exit code 3, the
    report printed) unless --force.
    """
    from ..core.errors import InputError, ValidationFailed
    from ..predive.export import export_plan, is_plan_file
    from ..motion.field import field_geometry
    from ..core.io import check_output
    from ..planners.plan import SurveyPlan, plan_bathymetry
    from ..terrain.resolution import check_resolution
    from ..vehicle.profile import load_vehicle

    from .common import water_levels

    given_levels = (water_level, tide_range)
    water_level, tide_range = water_levels(water_level, tide_range)
    one_step = not is_plan_file(source)
    # --plan-out is written by a one-step export only
    check_outputs({"SOURCE": source, "--bathy": bathy_path, **plan_raster(source, bathy_path),
                   "--features": features if one_step else None, "--area": area,
                   "--avoid": avoid, "--vehicle": vehicle},
                  {"-o": output, "--plan-out": plan_out if one_step else None,
                   "--report": report_path})
    prof = load_vehicle(vehicle)
    # a format the vehicle's software cannot load is refused before any work
    from .. import formats

    # (given with --format and --force: written, and said after the file is)
    unloadable = formats.check_vehicle_loads(formats.format_for(output, fmt, prof), prof,
                                             given=bool(fmt), force=force, path=output)
    check_output(output, overwrite)
    for extra in (plan_out, report_path):
        if extra:
            check_output(extra, overwrite)
    opts = {"crs": csv_crs} if csv_crs else {}
    field = None
    if not one_step:
        for flag, given in (("--launch", launch), ("--recover", recover),
                            ("--recover-radius", recover_radius)):
            if given is not None:
                raise InputError(f"{flag} applies when planning; {source} is a plan already "
                                 "(plan again with it, or export the bathymetry in one step)")
        plan = SurveyPlan.load(source)
        # the levels the plan was made for, unless given
        water_level, tide_range = water_levels(*given_levels, plan=plan)
        bathy = plan_bathymetry(plan, source, bathy_path, values=values, crs=raster_crs,
                                warn=lambda w: echo_warnings([w]), band=band)
        if plan.budget_m:
            echo_warnings(check_resolution(float(plan.budget_m), bathy.cell_size,
                                           (plan.params or {}).get("expansion_m")))
        if avoid or area is not None:
            buffer_m = prof.zone_buffer_m if avoid_buffer is None else avoid_buffer
            field = field_geometry(bathy.crs, area=area, avoid=list(avoid) or None,
                                   buffer_m=buffer_m)
    else:
        if budget is None:
            raise InputError(f"{source}: not a plan (.geojson); for a one-step export from "
                             "bathymetry give --budget (m) and --planner")
        from ..pipeline import build_problem, parse_params, run_planner
        from .common import check_recover_radius_needs_point, site_cache

        check_recover_radius_needs_point(recover, recover_radius)
        check_planner(planner)
        kw = parse_params(params)
        cache = site_cache(cache_dir, no_cache)
        problem = build_problem(source, prof, budget, features=features, area=area,
                                values=values, crs=raster_crs, seed=seed, launch=launch,
                                recover=recover, recover_radius_m=recover_radius,
                                expansion_m=expansion, avoid=list(avoid) or None,
                                avoid_buffer_m=avoid_buffer, band=band, cache=cache,
                                water_level_m=water_level, tide_range_m=tide_range)
        echo_warnings(problem.warnings)
        _, plan = run_planner(problem, planner, iterations=iterations, time_limit=time_limit,
                              restarts=restarts, seed=seed, params=kw, progress=True)
        bathy = problem.bathymetry
        if plan_out:
            plan.save(plan_out, overwrite=overwrite)
            click.echo(f"plan written to {plan_out}")
    try:
        res = export_plan(plan, prof, bathy, output, fmt=fmt, vertical_mode=vertical_mode,
                          force=force, overwrite=overwrite, field=field,
                          water_level_m=water_level, tide_range_m=tide_range, **opts)
    except ValidationFailed as exc:
        click.echo(exc.report.to_text())
        click.echo(f"error: {exc}", err=True)
        sys.exit(exc.exit_code)
    m, rep = res.mission, res.report
    t = rep.totals
    depths = [w.depth_m for w in m.waypoints if w.depth_m is not None and w.mode == "depth"]
    # what the track was checked against: in the summary below, not twice
    click.echo(rep.to_text(field=False) if rep.findings else f"validation: {rep.verdict}")
    click.echo("")
    click.echo(f"  format          {res.fmt}")
    click.echo(f"  waypoints       {len(m.waypoints)}")
    click.echo(f"  length          {t['horizontal_m']:.0f} m along track "
               f"({t['distance_m']:.0f} m with the dive and the surfacing)")
    if plan.transit_length_m > 0:
        click.echo(f"  survey/transit  {plan.survey_length_m:.0f} m survey, "
                   f"{plan.transit_length_m:.0f} m transit (plan)")
    if t.get("max_drift_radius_m"):
        click.echo(f"  drift radius    up to {t['max_drift_radius_m']:.1f} m (checked within it)")
    click.echo(f"  duration        {t['duration_s'] / 60:.1f} min (track "
               f"{t['duration_track_s'] / 60:.1f}, climbs {t['duration_climb_s'] / 60:.1f}, dive and "
               f"surfacing {t['duration_vertical_s'] / 60:.1f}, acceleration "
               f"{t['duration_acceleration_s'] / 60:.1f}, turns {t['duration_turns_s'] / 60:.1f})")
    if t.get("energy_wh") is not None:
        click.echo(f"  energy          {t['energy_wh']:.0f} Wh of {t['battery_wh']:.0f} Wh "
                   f"({t['energy_used_pct']:.1f} %)")
    else:
        click.echo(f"  energy          {t['energy_used_pct']:.1f} % of the endurance")
    wh = f"{t['margin_wh']:.0f} Wh, " if t.get("margin_wh") is not None else ""
    click.echo(f"  reserve margin  {wh}{t['margin_pct']:.1f} % of the battery above the "
               f"{t['reserve_pct']:g} % reserve ({t['margin_s'] / 60:.0f} min)")
    if "images" in t:
        click.echo(f"  images          {t['images']} over {t['imaged_length_m']:.0f} m imaged, "
                   f"{t['imaged_area_m2']:.0f} m2 of seafloor")
    if depths:
        click.echo(f"  depth range     {min(depths):.1f} - {max(depths):.1f} m (commanded)")
    click.echo(f"  max depth       {t['max_depth_m']:.1f} m (replayed)")
    click.echo(f"  min altitude    {t['min_altitude_m']:.2f} m")
    from ..mission.findings import field_items

    for i, item in enumerate(field_items(rep.field)):
        click.echo(f"  {'checked against' if i == 0 else '':<15} {item}")
    click.echo(f"  written         {res.path}" + ("  (FORCED despite errors)" if not rep.passed else ""))
    echo_warnings([unloadable] if unloadable else [])
    if report_path:
        from ..predive.report import write_report

        write_report(report_path, rep, bathy, prof, field or plan.field_geometry(),
                     mission_path=res.path, overwrite=overwrite, forced=bool(force),
                     launch=plan.launch, recover=plan.recover)
        click.echo(f"  report          {report_path}")
