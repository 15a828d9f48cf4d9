"""``auvmission validate``: the pre-dive check of any mission file."""

from __future__ import annotations

import sys

import click

from .common import (
    bathy_option,
    check_field_options,
    check_outputs,
    crs_option,
    dive_ends,
    echo_warnings,
    handle_errors,
    overwrite_option,
    plan_raster,
    band_option,
    tide_options,
    values_option,
    vehicle_option,
)


@click.command("validate")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@bathy_option("validate")
@vehicle_option(required=True)
@click.option("--format", "fmt", default=None,
              help="Mission format when the extension does not tell (cola2, cola2-v1, mavlink, "
              "qgc-plan, csv, geojson, kml).")
@click.option("--json", "json_path", default=None, type=click.Path(dir_okay=False),
              help="Also write the report as JSON here.")
@click.option("--profile", "profile_path", default=None, type=click.Path(dir_okay=False),
              help="Also draw the dive profile (PNG) with the findings marked.")
@click.option("--report", "report_path", default=None, type=click.Path(dir_okay=False),
              help="Also write the pre-dive report: one self-contained HTML file (verdict, map, "
              "dive profile, findings, vehicle limits, SHA-256 of the file and the bathymetry) "
              "that opens offline and prints.")
@check_field_options(command="validate")
@values_option
@band_option
@crs_option
@overwrite_option
@tide_options("validate")
@handle_errors
def validate(mission_file, bathy_path, vehicle, fmt, json_path, profile_path, report_path, launch,
             recover, recover_radius, area, avoid, avoid_buffer, values, raster_crs, overwrite,
             band, water_level, tide_range):
    """Replay MISSION_FILE (any mission file, or a plan from `auvmission plan`, turned into the
    vehicle's mission as `export` would) against the bathymetry and the vehicle before a dive.

    Checks seafloor clearance (minimum safe altitude, grounding), rated and operating depths,
    climb and dive inclines, turns, leg lengths, the energy against the battery's reserve, the
    imaging payload (on over the survey legs, at an altitude where its images are valid), the
    operating area and no-go zones
    (--area, --avoid), everything within the navigation-drift radius of the track, that the
    dive starts at the launch and ends within --recover-radius of the recovery point, drift
    included (--launch, --recover; a plan's own, a .plan's rally point), and the rules
    the vehicle's own software enforces. Exit code 0: pass (warnings allowed); 1: fail; 2: unusable input.
    """
    from .. import formats
    from ..core.errors import InputError
    from ..motion.field import check_field_on_raster, field_geometry
    from ..core.io import atomic_write, check_output
    from ..mission.model import Mission
    from ..planners.plan import SurveyPlan, is_survey_plan, plan_bathymetry
    from ..predive.validate import bathymetry_for_mission, validate, validate_file
    from ..vehicle.profile import load_vehicle

    from .common import water_levels

    given_levels = (water_level, tide_range)
    water_level, tide_range = water_levels(water_level, tide_range)
    plan_file = fmt is None and is_survey_plan(mission_file)
    check_outputs({"MISSION_FILE": mission_file, "--bathy": bathy_path,
                   **(plan_raster(mission_file, bathy_path) if plan_file else {}),
                   "--area": area, "--avoid": avoid, "--vehicle": vehicle},
                  {"--json": json_path, "--profile": profile_path, "--report": report_path})
    for out in (json_path, profile_path, report_path):
        if out:
            check_output(out, overwrite)
    prof = load_vehicle(vehicle)

    def given_field(crs, default_buffer):
        if not avoid and area is None:
            return None
        buffer_m = default_buffer if avoid_buffer is None else avoid_buffer
        return field_geometry(crs, area=area, avoid=list(avoid) or None, buffer_m=buffer_m)

    if plan_file:
        plan = SurveyPlan.load(mission_file)
        # the levels the plan was made for, unless given
        water_level, tide_range = water_levels(*given_levels, plan=plan)
        bathy = plan_bathymetry(plan, mission_file, bathy_path, values=values, crs=raster_crs,
                                band=band)
        field = given_field(bathy.crs, prof.zone_buffer_m) or plan.field_geometry()
        mission = Mission.from_plan(plan, prof, bathy, water_level_m=water_level)
        echo_warnings(check_field_on_raster(field, bathy.bounds, bathy.crs))
        ends = dive_ends(bathy, prof, launch, recover, recover_radius, plan=plan,
                         path=mission_file)
        report = validate(mission, bathy, prof, source=str(mission_file), field=field,
                          water_level_m=water_level, tide_range_m=tide_range, **ends)
    else:
        if bathy_path is None:
            raise InputError(f"{mission_file}: validating a mission file needs the bathymetry of "
                             "the dive site: add --bathy BATHY.tif")
        mission = formats.read(mission_file, fmt=fmt)
        bathy = bathymetry_for_mission(mission, bathy_path, values=values, crs=raster_crs,
                                       band=band)
        field = given_field(bathy.crs, prof.zone_buffer_m)
        geofence = getattr(formats.of(mission), "geofence", None)  # a file carrying one
        if field is None and geofence is not None:
            field = geofence(mission_file, bathy.crs, prof.zone_buffer_m)
            if field is not None:
                click.echo(f"checked against the geofence of {mission_file}: "
                           f"{'an operating area' if field.area is not None else 'no area'}, "
                           f"{len(field.zones)} no-go zone(s) (--area/--avoid replace it)")
        echo_warnings(check_field_on_raster(field, bathy.bounds, bathy.crs))
        ends = dive_ends(bathy, prof, launch, recover, recover_radius, mission=mission,
                         path=mission_file)
        report = validate_file(mission_file, bathy, prof, fmt=fmt, mission=mission, field=field,
                               water_level_m=water_level, tide_range_m=tide_range, **ends)
    click.echo(report.to_text())
    if json_path:
        with atomic_write(json_path, overwrite) as fh:
            fh.write(report.to_json() + "\n")
        click.echo(f"report written to {json_path}")
    if profile_path:
        from ..plot import plot_profile

        plot_profile(report, profile_path, overwrite=overwrite)
        click.echo(f"dive profile drawn in {profile_path}")
    if report_path:
        from ..predive.report import write_report

        write_report(report_path, report, bathy, prof, field, mission_path=mission_file,
                     overwrite=overwrite, profile_png=profile_path, mission=mission,
                     launch=ends.get("launch"), recover=ends.get("recover"))
        click.echo(f"pre-dive report written to {report_path}")
    sys.exit(0 if report.passed else 1)

