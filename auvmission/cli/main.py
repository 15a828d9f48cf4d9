"""The ``auvmission`` command group."""

from __future__ import annotations

import importlib
import sys

import click

from .. import __version__
from .common import (
    DEBUG_ENV,
    DEBUG_KEY,
    EXIT_BROKEN_PIPE,
    env_debug,
    handle_errors,
    report_unexpected,
)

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
    ("review", "review"),
    ("evaluate", "evaluate"),
    ("campaign", "campaign"),
    ("plot", "plot"),
    ("cache", "cache"),
]


class _Group(click.Group):
    def invoke(self, ctx):
        # The commands' own handle_errors first; this one catches what they do not see (finding
        # and importing a command, a command that lacks it), with the same one line and code.
        return handle_errors(super().invoke)(ctx)

    def main(self, args=None, *rest, **kwargs):
        """The last resort before any command runs (the arguments' parsing, ``--help``
        importing every command): click reports its own errors; anything else is one line and
        exit 70, as in a command."""
        if not kwargs.get("standalone_mode", True):
            return super().main(args, *rest, **kwargs)  # the caller handles what is raised
        try:
            return super().main(args, *rest, **kwargs)
        except Exception as exc:
            if isinstance(exc, BrokenPipeError):
                sys.exit(EXIT_BROKEN_PIPE)
            words = list(sys.argv[1:] if args is None else args)
            # the context that held --debug is closed by now: read it from the arguments
            debug = env_debug() or "--debug" in words[:words.index("--") if "--" in words
                                                     else None]
            report_unexpected(exc, debug)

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
@click.option("--debug", is_flag=True, default=False, envvar=DEBUG_ENV, show_envvar=True,
              help="Show the Python traceback of an unexpected error (a fault of auvmission, "
              "exit code 70) before its one line, to report it.")
@click.pass_context
def cli(ctx, debug):
    """Plan AUV seafloor-imaging surveys that explore the bathymetric feature space, check them
    against the bathymetry and the vehicle, and write the dive files vehicles load."""
    ctx.meta[DEBUG_KEY] = debug


def main():  # pragma: no cover - console entry point
    cli()
