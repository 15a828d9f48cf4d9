"""``auvmission vehicles``: list the vehicle profiles, or show one with every field and its unit."""

from __future__ import annotations

import click

from ..vehicle.profile import list_vehicles, load_vehicle
from .common import handle_errors


@click.group("vehicles", invoke_without_command=True)
@click.pass_context
@handle_errors
def vehicles(ctx):
    """List the shipped vehicle profiles, one line each (`vehicles show NAME` for one in full).

    A profile is a TOML file with units in every key name; copy one from the list, edit it and
    pass its path wherever a command takes --vehicle.
    """
    if ctx.invoked_subcommand is not None:
        return
    names = list_vehicles()
    if not names:
        click.echo("no vehicle profiles found")
        return
    for name in names:
        click.echo(load_vehicle(name).summary_line())


@vehicles.command("show")
@click.argument("name_or_path", metavar="NAME_OR_PATH")
@handle_errors
def show(name_or_path):
    """Print every field of one profile (a shipped NAME or a PATH.toml) with its unit."""
    profile = load_vehicle(name_or_path)
    rows = profile.describe()
    width = max(len(r[0]) for r in rows)
    for key, value, unit in rows:
        click.echo(f"{key:<{width}}  {value}" + (f"  [{unit}]" if unit else ""))
