"""``auvmission download``: save the mission a vehicle holds, to validate like any other file."""

from __future__ import annotations

import click

from .common import check_outputs, handle_errors, overwrite_option
from .upload import _bar, baud_option, connect_option, timeout_option


@click.command("download")
@connect_option
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="File to save the vehicle's mission in: .waypoints or .plan.")
@click.option("--vehicle", default="bluerov2", show_default=True,
              help="Vehicle profile (name or .toml) for the cruise speed of a .plan.")
@timeout_option
@baud_option
@overwrite_option
@handle_errors
def download(url, output, vehicle, timeout, baud, overwrite):
    """Save the mission the vehicle at --connect holds (item 0 its home) as a .waypoints or
    .plan file, to validate like any other file. Exit codes: 0 saved; 2 unusable input; 4 the
    vehicle refused to send it; 5 no answer on the link, or the link lost."""
    from pathlib import Path

    from ..core.errors import InputError
    from ..core.io import check_output
    from ..link.items import write_items
    from ..link.protocol import Link
    from ..link.urls import check_url
    from ..vehicle.profile import load_vehicle

    check_url(url, baud)
    check_outputs({"--vehicle": vehicle}, {"-o": output})
    if Path(output).suffix.lower() not in (".waypoints", ".plan"):
        raise InputError(f"{output}: save the vehicle's mission as .waypoints or .plan")
    check_output(output, overwrite)
    prof = load_vehicle(vehicle)
    click.echo(f"waiting for a heartbeat on {url} (up to {timeout:g} s)")
    with Link(url, heartbeat_timeout_s=timeout, baud=baud) as link:
        bar = _bar("download", None)
        try:
            held = link.download(progress=lambda n: bar.update(n - bar.n))
        finally:
            bar.close()
    fmt = write_items(held, output, prof, overwrite=overwrite)
    click.echo(f"{len(held)} items (home and {len(held) - 1} mission items) saved to {output} "
               f"({fmt})")
    home = held[0]
    if (home.lat, home.lon, home.z) == (0.0, 0.0, 0.0):
        # ArduSub sends 0, 0, 0 as item 0 until its GPS home is set
        click.echo(f"warning: the vehicle has no home yet (item 0 reads 0, 0, 0 until its GPS "
                   f"home is set): line 0 of {output} is 0, 0, 0, not the dive site; download "
                   "again once the vehicle has a GPS fix to save its home", err=True)
