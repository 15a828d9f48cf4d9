"""The ``auvmission`` command group."""

from __future__ import annotations

import importlib

import click

from .. import __version__

# (module, command attribute) for every subcommand, in the order ``--help`` lists them.
COMMANDS = [
    ("info", "info"),
    ("features", "features"),
    ("plan", "plan"),
    ("vehicles", "vehicles"),
    ("export", "export"),
    ("validate", "validate"),
    ("upload", "upload"),
    ("download", "download"),
    ("evaluate", "evaluate"),
    ("campaign", "campaign"),
    ("plot", "plot"),
]


class _Group(click.Group):
    def list_commands(self, ctx):
        return [name for name, _ in COMMANDS if self.get_command(ctx, name) is not None]

    def get_command(self, ctx, name):
        for module, attr in COMMANDS:
            if module == name:
                mod = importlib.import_module(f"{__package__}.{module}")
                return getattr(mod, attr)
        return None


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="auvmission")
def cli():
    """Plan AUV seafloor-imaging surveys that explore the bathymetric feature space, check them
    against the bathymetry and the vehicle, and write the dive files vehicles load."""


def main():  # pragma: no cover - console entry point
    cli()
