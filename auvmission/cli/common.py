"""Options and error handling shared by every command."""

from __future__ import annotations

import functools
import sys

import click

from ..errors import AuvMissionError


def handle_errors(func):
    """Turn library errors into one clear line and the error's exit code; never a traceback."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except AuvMissionError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt:
            click.echo("interrupted; nothing was written", err=True)
            sys.exit(130)
        except MemoryError:
            click.echo("error: out of memory; crop the raster with --area or use a coarser grid", err=True)
            sys.exit(2)

    return wrapper


class PlannerCommand(click.Command):
    """A command whose ``--help`` ends with every planner's declared parameters (for
    ``--param``), read from the planners themselves when the help is shown."""

    def format_epilog(self, ctx, formatter):
        super().format_epilog(ctx, formatter)
        from ..planners.base import describe_parameters

        with formatter.section("Planner parameters (--param KEY=VALUE)"):
            for line in describe_parameters().splitlines():
                if line.startswith("  "):  # a parameter: kept on one line, indented
                    formatter.write(f"    {line.strip()}\n")
                else:
                    formatter.write_text(line)


def echo_warnings(warnings) -> None:
    """Print each warning as one ``warning:`` line on stderr."""
    for w in warnings or ():
        click.echo(f"warning: {w}", err=True)


def vehicle_option(required: bool = False):
    """``--vehicle``: a shipped profile's name or the path of a user's .toml (default sparus2)."""
    kw = {"required": True} if required else {"default": "sparus2", "show_default": True}
    return click.option("--vehicle", help="Vehicle profile name (see `auvmission vehicles`) or a "
                        "path to a profile .toml.", **kw)


overwrite_option = click.option(
    "--overwrite", is_flag=True, default=False, help="Replace an existing output file."
)


def area_option(func):
    return click.option(
        "--area",
        default=None,
        metavar="AREA",
        help=(
            "Area of interest: 'xmin,ymin,xmax,ymax' in the raster's CRS, 'lonlat:W,S,E,N' in "
            "degrees (the raster is cropped to it), or a polygon file: GeoJSON (lon/lat) or a "
            "QGroundControl .plan's inclusion fence, which is also the operating area no part "
            "of the track, turn arcs included, may leave."
        ),
    )(func)


def values_option(func):
    return click.option(
        "--values",
        type=click.Choice(["auto", "elevation", "depth"]),
        default="auto",
        show_default=True,
        help="How the raster's numbers are read: elevations (negative below sea level) or depths "
        "(positive down); 'auto' decides from the data and says what it decided.",
    )(func)


def crs_option(func=None, *, flag: str = "--crs"):
    """The CRS of a raster that has none; ``flag`` renames it where --crs means something else."""

    def deco(f):
        return click.option(
            flag,
            "raster_crs",
            default=None,
            metavar="CRS",
            help="CRS of a raster that has none (e.g. EPSG:32619). Ignored when the raster has one.",
        )(f)

    return deco(func) if func is not None else deco


def _apply(func, opts):
    for opt in reversed(opts):
        func = opt(func)
    return func


def _zone_options():
    """``--recover-radius``, ``--avoid`` and ``--avoid-buffer`` (plan, export, evaluate and
    campaign)."""
    return [
        click.option("--recover-radius", type=float, default=None, metavar="M",
                     help="How near the recovery point the dive must end (m). Default: the "
                     "vehicle's waypoint tolerance."),
        click.option("--avoid", multiple=True, metavar="ZONES",
                     help="No-go zones: a GeoJSON file of polygons (lon/lat), or a "
                     "QGroundControl .plan (its exclusion fence). Repeatable."),
        click.option("--avoid-buffer", type=float, default=None, metavar="M",
                     help="Clearance kept from the no-go zones (m). Default: the vehicle's "
                     "zone_buffer_m."),
    ]


def field_options(func):
    """``--launch``, ``--recover``, ``--recover-radius``, ``--avoid`` and ``--avoid-buffer``:
    where the dive starts and ends, and what it must keep clear of (one definition for plan,
    export and evaluate)."""
    return _apply(func, [
        click.option("--launch", default=None, metavar="LAT,LON|E,N",
                     help="Where the dive starts: LAT,LON in degrees or E,N in the raster's CRS. "
                     "Default: the informative start."),
        click.option("--recover", default=None, metavar="LAT,LON|E,N|launch",
                     help="Where the dive must end (within --recover-radius), or 'launch'. The "
                     "whole track, the way back included, fits the budget."),
        *_zone_options(),
    ])


#: Help texts of the planning options that differ with the command: ``plan`` makes one plan,
#: ``export`` plans in one step before writing, ``campaign`` plans several dives.
_PLANNING_SCOPES = {
    "plan": ("", "Seconds of planning in all, shared by the restarts (anytime).",
             "Independent starts; the best by M_K is kept.", "Seed of every random choice."),
    "one-step": ("One-step export: ", "Seconds of planning in all, shared by the restarts "
                 "(anytime).", "Independent starts; the best by M_K is kept.",
                 "Seed of every random choice."),
    "dive": ("", "Seconds of planning per dive, shared by the restarts (anytime).",
             "Independent starts per dive; the best by the objective is kept.",
             "Seed of every random choice (dive k plans with seed + k - 1)."),
}


def check_planner(name: str) -> None:
    """An InputError naming the planners unless ``name`` is one of them."""
    from ..errors import InputError
    from ..planners import planner_names

    names = planner_names()
    if name not in names:
        raise InputError(f"--planner {name!r}: choose one of {', '.join(names)}")


def planning_options(func=None, *, scope: str = "dive"):
    """``--planner``, ``--features``, ``--iterations``, ``--time-limit``, ``--restarts``,
    ``--expansion``, ``--seed`` and ``--param``: how a plan is made, the same options for every
    command that plans (``scope``: ``"plan"``, ``"one-step"`` for export, ``"dive"`` for the
    commands that plan several dives; only the wording of the help differs)."""
    if func is None:
        return lambda f: planning_options(f, scope=scope)
    pre, time_help, restarts_help, seed_help = _PLANNING_SCOPES[scope]

    def say(text):
        return pre + text[0].lower() + text[1:] if pre else text

    opts = [
        click.option("--planner", default="rrt", show_default=True,
                     help=say("rrt, mcts, templates, transect or tsp.")),
        click.option("--features", "features", default="geometric", show_default=True,
                     help=say("'geometric' (slope, aspect, TRI, depth), 'encoded' (an "
                              "autoencoder trained on this site, cached), a feature raster from "
                              "`auvmission features`, or an encoder model (.pt).")),
        click.option("--iterations", type=int, default=None,
                     help=say("Iterations per start (templates: candidates). Default: the "
                              "planner's own (10000; templates 1000) unless --time-limit is "
                              "given.")),
        click.option("--time-limit", type=float, default=None, help=say(time_help)),
        click.option("--restarts", type=int, default=3, show_default=True,
                     help=say(restarts_help)),
        click.option("--expansion", type=float, default=None,
                     help=say("Expansion distance (m). Default: budget/25, at least 4 cells, "
                              "at most the vehicle's longest leg.")),
        click.option("--seed", type=int, default=0, show_default=True, help=say(seed_help)),
        click.option("--param", "params", multiple=True, metavar="KEY=VALUE",
                     help=say("Planner parameter, repeatable (e.g. --param k_nearest=30).")),
    ]
    return _apply(func, opts)


def campaign_field_options(func):
    """:func:`field_options` for a campaign: ``--launch`` repeatable (one per dive, or one for
    all) and ``--recover launch`` meaning each dive's own launch."""
    return _apply(func, [
        click.option("--launch", "launch", multiple=True, metavar="LAT,LON|E,N",
                     help="Where a dive starts: LAT,LON in degrees or E,N in the raster's CRS. "
                     "Repeatable: one per dive, or one for all. Default: the informative "
                     "start of each dive."),
        click.option("--recover", default=None, metavar="LAT,LON|E,N|launch",
                     help="Where every dive must end (within --recover-radius), or 'launch' "
                     "(each dive's own launch)."),
        *_zone_options(),
    ])
