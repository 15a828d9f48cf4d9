"""``auvmission upload``: load a validated dive onto the vehicle over MAVLink and read it back
(the link options are shared with ``download``)."""

from __future__ import annotations

import sys

import click

from .common import (
    bathy_option,
    check_field_options,
    crs_option,
    dive_ends,
    echo_warnings,
    handle_errors,
    interruption,
    band_option,
    tide_options,
    values_option,
    vehicle_option,
)

connect_option = click.option(
    "--connect", "url", required=True, metavar="URL",
    help="The vehicle's MAVLink link as pymavlink takes it: udpin:HOST:PORT to listen "
    "(udpin:0.0.0.0:14550: a BlueROV2 through its companion computer), udpout:HOST:PORT, "
    "udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, or a serial device (/dev/ttyACM0, COM3; "
    "with --baud).")
def _check_timeout(ctx, param, value):
    """``--timeout``: a finite number of seconds > 0 (else an InputError, one line)."""
    import math

    from ..core.errors import InputError

    if value is not None and not (math.isfinite(value) and value > 0):
        raise InputError(f"--timeout {value!r}: give a finite number of seconds > 0 (e.g. "
                         "--timeout 10)")
    return value


timeout_option = click.option(
    "--timeout", type=float, default=10.0, show_default=True, callback=_check_timeout,
    help="Seconds to wait for the autopilot's heartbeat (on TCP, for the port to accept the "
    "connection too).")
baud_option = click.option("--baud", type=int, default=115200, show_default=True,
                           help="Baud rate of a serial link.")


def _bar(label, total):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=label, unit="item", leave=False, file=sys.stderr)


def _what_it_holds(link):
    from ..core.errors import AuvMissionError
    from ..link.compare import holds

    try:
        return holds(link.download())
    except AuvMissionError:
        return holds(None)


@click.command("upload")
@click.argument("mission_file", type=click.Path(dir_okay=False))
@connect_option
@bathy_option("upload")
@vehicle_option(required=True)
@click.option("--force", is_flag=True, help="Upload the mission even if validation fails.")
@check_field_options(command="upload")
@timeout_option
@baud_option
@values_option
@band_option
@crs_option
@tide_options("upload")
@handle_errors
def upload(mission_file, url, bathy_path, vehicle, force, launch, recover, recover_radius, area,
           avoid, avoid_buffer, timeout, baud, values, raster_crs, band, water_level,
           tide_range):
    """Validate MISSION_FILE (.waypoints or .plan) and load it onto the vehicle at --connect
    over the MAVLink mission protocol, then read it back and compare it item by item.

    The validation is the gate, as for `export`: a failing mission is not uploaded (exit code 3)
    unless --force; the vehicle accepts at upload items it will skip in flight. It checks the
    dive's ends as `validate` does: the start at --launch, the end within --recover-radius of
    --recover (a .plan's rally point by default). Item 0 is the
    home. The read-back allows what ArduSub 4.1.2 changes (its own home, param2 of NAV_WAYPOINT
    0, the frame of DO_ items 0, param4 of NAV_LAND 1, z truncated toward zero to whole
    centimetres) and nothing else. Exit codes: 0 the vehicle holds the mission; 2 unusable
    input; 3 validation failed; 4 the vehicle refused the mission or holds something else (the
    message says what it now holds); 5 no answer on the link, or the link lost.
    """
    from .. import formats
    from ..core.errors import AuvMissionError, InputError
    from ..motion.field import check_field_on_raster, field_geometry
    from ..link.compare import ARDUSUB_CHANGES
    from ..link.items import read_items
    from ..link.urls import check_url
    from ..predive.validate import bathymetry_for_mission, validate_file
    from ..vehicle.profile import load_vehicle

    from .common import water_levels

    water_level, tide_range = water_levels(water_level, tide_range)
    check_url(url, baud)  # a URL that cannot be a link is refused before the validation
    prof = load_vehicle(vehicle)
    mission = formats.read(mission_file)
    if not getattr(formats.of(mission), "uploadable", False):
        raise InputError(f"{mission_file}: only MAVLink mission files (.waypoints, .plan) are "
                         "uploaded; write one with `auvmission export ... -o dive.waypoints`")
    bathy = bathymetry_for_mission(mission, bathy_path, values=values, crs=raster_crs, band=band)
    field = None
    if avoid or area is not None:
        buffer_m = prof.zone_buffer_m if avoid_buffer is None else avoid_buffer
        field = field_geometry(bathy.crs, area=area, avoid=list(avoid) or None, buffer_m=buffer_m)
    echo_warnings(check_field_on_raster(field, bathy.bounds, bathy.crs))
    ends = dive_ends(bathy, prof, launch, recover, recover_radius, mission=mission,
                     path=mission_file)
    report = validate_file(mission_file, bathy, prof, mission=mission, field=field,
                           water_level_m=water_level, tide_range_m=tide_range, **ends)
    click.echo(report.to_text() if report.findings else f"validation: {report.verdict}")
    n_errors = len(report.errors)
    if not report.passed and not force:
        click.echo(f"error: the mission failed validation ({n_errors} error(s)); nothing "
                   "was uploaded (use --force to upload it anyway)", err=True)
        sys.exit(3)
    forced = None if report.passed else f"despite {n_errors} validation error(s) (--force)"
    items = read_items(mission_file)
    if forced:
        click.echo(f"uploading {mission_file} {forced}")
    try:
        held, ardusub = _upload(items, url, timeout, baud, mission_file, forced)
    except KeyboardInterrupt as exc:  # Ctrl-C or SIGTERM
        what, code = interruption(exc)
        # not "no file was left half-written": the vehicle may hold part of the mission
        click.echo(f"{what} during the upload; what the vehicle now holds is unknown (part "
                   "of the mission may be on it): upload again before the dive", err=True)
        sys.exit(code)
    except AuvMissionError as exc:
        if not forced:
            raise
        # the same error (and exit code), saying that this upload was forced
        raise type(exc)(f"{exc}; the upload was forced {forced}") from None
    click.echo(f"uploaded {len(items)} items (home and {len(items) - 1} mission items) and read "
               "them back: identical" + (f" (allowing ArduSub's changes: "
                                         f"{'; '.join(ARDUSUB_CHANGES)})" if ardusub else ""))
    if forced:
        click.echo(f"warning: {mission_file} is on the vehicle DESPITE {n_errors} validation "
                   "error(s) (--force): read the findings above before the dive", err=True)


def _upload(items, url, timeout, baud, mission_file, forced):
    """Upload ``items``, read them back and compare: (what the vehicle holds, is it ArduSub)."""
    from ..core.errors import LinkError, VehicleRefused
    from ..link.compare import differences, holds
    from ..link.protocol import Link

    click.echo(f"waiting for a heartbeat on {url} (up to {timeout:g} s)")
    with Link(url, heartbeat_timeout_s=timeout, baud=baud) as link:
        click.echo(f"vehicle: system {link.target_system}, component {link.target_component}"
                   + (" (ArduSub)" if link.is_ardusub else ""))
        bar = _bar("upload", len(items))
        try:
            link.upload(items, progress=lambda n: bar.update(n - bar.n))
        except VehicleRefused as exc:
            bar.close()
            raise VehicleRefused(f"{exc}; {_what_it_holds(link)}") from None
        except LinkError as exc:
            bar.close()
            raise LinkError(f"{exc}; what the vehicle now holds is unknown (part of the mission "
                            "may be on it): upload again before the dive") from None
        except BaseException:
            bar.close()
            raise
        bar.close()
        bar = _bar("read back", len(items))
        try:
            held = link.download(progress=lambda n: bar.update(n - bar.n))
        except LinkError as exc:
            raise LinkError(f"{exc}; the vehicle accepted the mission but it could not be read "
                            "back to compare: upload again before the dive") from None
        finally:
            bar.close()
        diffs = differences(items, held, ardusub=link.is_ardusub)
    if diffs:
        for d in diffs:
            click.echo(f"  read back: {d}")
        # under --force the file was not validated: it can only be held "as uploaded"
        held_as = "as uploaded" if forced else "as validated"
        raise VehicleRefused(f"the vehicle does not hold {mission_file} {held_as} "
                             f"({len(diffs)} difference(s), first: {diffs[0]}); {holds(held)}; "
                             "upload again, and do not dive this mission until they agree")
    return held, link.is_ardusub
