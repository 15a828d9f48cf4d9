"""Options and error handling shared by every command."""

from __future__ import annotations

import contextlib
import functools
import math
import os
import signal
import sys
import threading
import traceback

import click

from ..core.errors import AuvMissionError

# Exit codes beyond the errors' own (auvmission.core.errors: 2 input, 3 validation gate, 4 vehicle
# refused, 5 link). 1 is `validate`'s verdict "the mission fails", so nothing else may exit 1:
# a crash must never read as a verdict.
#: An unexpected exception, a fault of auvmission: sysexits.h's EX_SOFTWARE ("an internal
#: software error has been detected").
EXIT_SOFTWARE = 70
#: The system could not read or write a file (permissions, a full disk): sysexits.h's EX_IOERR.
EXIT_IOERR = 74
#: Ctrl-C and SIGTERM: 128 + the signal's number, what a shell reports for a process the signal
#: ended, so that scripts and service managers read them as they read any other program's.
EXIT_INTERRUPTED = 130
EXIT_TERMINATED = 143
#: Standard output closed by its reader (``auvmission validate ... | head``): 128 + SIGPIPE.
EXIT_BROKEN_PIPE = 141
#: ``AUVMISSION_DEBUG=1`` does what ``auvmission --debug`` does.
DEBUG_ENV = "AUVMISSION_DEBUG"
#: Where the group's ``--debug`` is kept for the commands (``ctx.meta`` is shared by the chain).
DEBUG_KEY = "auvmission.debug"
#: The longest exception message the one line quotes.
MESSAGE_CHARS = 300


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, a service manager stopping us), raised where the program is.

    A KeyboardInterrupt so that every cleanup Ctrl-C runs (``finally`` blocks removing temporary
    files, ``except KeyboardInterrupt`` blocks saying what an interrupted upload or evaluation
    left) runs for it too; only the words and the exit code differ."""

    exit_code = EXIT_TERMINATED


def interruption(exc: BaseException) -> tuple[str, int]:
    """``(what happened, exit code)`` of a KeyboardInterrupt: Ctrl-C or :class:`Terminated`."""
    if isinstance(exc, Terminated):
        return "terminated (SIGTERM)", EXIT_TERMINATED
    return "interrupted", EXIT_INTERRUPTED


def env_debug() -> bool:
    """Whether ``AUVMISSION_DEBUG`` asks for tracebacks (1, true, yes or on)."""
    return os.environ.get(DEBUG_ENV, "").strip().lower() in ("1", "true", "yes", "on")


def debug_enabled() -> bool:
    """``--debug`` of the running ``auvmission`` group, else ``AUVMISSION_DEBUG``."""
    ctx = click.get_current_context(silent=True)
    if ctx is not None and DEBUG_KEY in ctx.meta:
        return bool(ctx.meta[DEBUG_KEY])
    return env_debug()


def _exception_words(exc: BaseException) -> str:
    """``module.Type: message`` on one line, the message shortened."""
    kind = type(exc)
    name = kind.__qualname__ if kind.__module__ == "builtins" else \
        f"{kind.__module__}.{kind.__qualname__}"
    try:
        text = " ".join(str(exc).split())
    except Exception:  # noqa: BLE001 - an exception whose message itself fails
        text = ""
    if len(text) > MESSAGE_CHARS:
        text = text[:MESSAGE_CHARS - 3] + "..."
    return f"{name}: {text}" if text else name


def report_unexpected(exc: BaseException, debug: bool, command: str | None = None):
    """The last resort for an exception no one expected: one line on stderr saying what failed,
    that it is a fault of auvmission and how to report it, and exit :data:`EXIT_SOFTWARE`
    (never 1, `validate`'s "the mission fails"). ``debug``: the traceback first."""
    if debug:
        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    where = f" in `{command}`" if command else ""
    click.echo(f"error: unexpected {_exception_words(exc)}{where}: a fault of auvmission, not "
               "of the input; report it with the command line and this message"
               + ("" if debug else " (--debug shows the traceback)"), err=True)
    sys.exit(EXIT_SOFTWARE)


def _unexpected(exc: BaseException):
    """:func:`report_unexpected` for the command now running."""
    ctx = click.get_current_context(silent=True)
    # "auvmission vehicles show", whatever name the program was started by
    words = ctx.command_path.split()[1:] if ctx is not None else []
    report_unexpected(exc, debug_enabled(), " ".join(["auvmission", *words]) if words else None)


def _broken_pipe():
    """The reader of our standard output went away (``| head``): stop quietly, as other
    command-line programs do, with what a shell reports for a process SIGPIPE ended."""
    with contextlib.suppress(OSError):
        # Python flushes stdout again at exit, which would fail on the closed pipe and print
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    sys.exit(EXIT_BROKEN_PIPE)


@contextlib.contextmanager
def sigterm_interrupts():
    """While the block runs, SIGTERM raises :class:`Terminated` in the main thread (Python's
    default is to die at once, running no cleanup). Only in the main thread, where Python
    delivers signals; the handler before it is put back after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    owner = os.getpid()

    def on_sigterm(signum, frame):
        if os.getpid() != owner:
            # a forked worker (the evaluation's process pool) inherits the handler: it must die
            # as asked, not raise into the task it runs and carry on
            signal.signal(signal.SIGTERM, signal.SIG_DFL)
            os.kill(os.getpid(), signal.SIGTERM)
            return
        raise Terminated()

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    try:
        yield
    finally:
        # None: a handler set outside Python, which cannot be put back; the default then
        signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)


def _interrupt_inside(exc: BaseException):
    """The KeyboardInterrupt (Ctrl-C, :class:`Terminated`) behind ``exc``, or None. A signal
    that arrives while compiled code runs (numba's kernels) comes back out of it as a
    ``SystemError`` whose cause is the KeyboardInterrupt: an interruption, not a fault."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


@contextlib.contextmanager
def warning_lines():
    """While the block runs, auvmission's own warnings (:class:`AuvMissionWarning`: a raster's
    dropped values, a degenerate feature space) are printed as one ``warning:`` line each on
    stderr, each text once, instead of Python's two lines with a file and a line number.
    Other warnings go on as before."""
    import warnings

    from ..core.errors import AuvMissionWarning

    seen = set()
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if not issubclass(category, AuvMissionWarning):
            return previous(message, category, filename, lineno, file, line)
        text = " ".join(str(message).split())
        if text not in seen:
            seen.add(text)
            click.echo(f"warning: {text}", err=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", AuvMissionWarning)  # the repeats are dropped above
        warnings.showwarning = show
        yield


def handle_errors(func):
    """Every ending of a command is one line and a documented exit code, never a traceback:
    a library error its own code; Ctrl-C 130; SIGTERM 143; out of memory 2; a file the system
    cannot read or write 74; anything else, a fault of auvmission, 70 (with ``--debug``, the
    traceback before the line). Click's own exits and usage errors pass through."""

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            with sigterm_interrupts(), warning_lines():
                return func(*args, **kwargs)
        except AuvMissionError as exc:
            click.echo(f"error: {exc}", err=True)
            sys.exit(exc.exit_code)
        except KeyboardInterrupt as exc:
            what, code = interruption(exc)
            # every output is written to a temporary file renamed into place when whole
            click.echo(f"{what}; no file was left half-written", err=True)
            sys.exit(code)
        except MemoryError:
            click.echo("error: out of memory: a smaller --budget, fewer --iterations or a raster "
                       "cropped with --area needs less", err=True)
            sys.exit(2)
        except (click.exceptions.ClickException, click.exceptions.Abort,
                click.exceptions.Exit):
            raise  # click's usage errors and exits, which click reports itself
        except BrokenPipeError:
            _broken_pipe()
        except OSError as exc:
            if exc.filename is None:
                _unexpected(exc)
            # a named file the system refused (permissions, a full disk, a folder gone): the
            # system's words, not a fault of auvmission
            if debug_enabled():
                traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
            where = exc.filename if exc.filename2 is None else f"{exc.filename} -> {exc.filename2}"
            click.echo(f"error: {where}: {exc.strerror or exc}; check the path, its permissions "
                       "and the free disk space", err=True)
            sys.exit(EXIT_IOERR)
        except Exception as exc:
            stop = _interrupt_inside(exc)
            if stop is not None:
                what, code = interruption(stop)
                click.echo(f"{what}; no file was left half-written", err=True)
                sys.exit(code)
            _unexpected(exc)

    wrapper.handles_errors = True  # tests check that every command has it
    return wrapper


def _file_paths(mapping: dict):
    """``(option, path)`` for each path given in ``mapping`` (a path, several, or None)."""
    for label, value in mapping.items():
        values = [value] if value is None or isinstance(value, (str, os.PathLike)) else value
        for v in values:
            if v is not None and os.fspath(v) != "":
                yield label, os.path.expanduser(os.fspath(v))


def _same_file(a: str, b: str) -> bool:
    """Whether the paths ``a`` and ``b`` are (or, written, would be) one file: the same inode
    when both exist (another spelling, a symbolic or hard link), else the same resolved path."""
    with contextlib.suppress(OSError):
        if os.path.exists(a) and os.path.exists(b):
            return os.path.samefile(a, b)
    return os.path.normcase(os.path.realpath(a)) == os.path.normcase(os.path.realpath(b))


def check_outputs(inputs: dict, outputs: dict) -> None:
    """Refuse, before any work, an output that is one of the inputs or another output (exit 2,
    one line naming both options): ``--overwrite`` replaces an earlier result, never the file a
    command reads, nor one of its own outputs with another.

    ``inputs`` and ``outputs`` map the option as the user wrote it (``"--bathy"``, ``"-o"``,
    ``"MISSION_FILE"``) to a path, a list of paths (a repeatable option; a folder's files) or
    None. An input that does not exist is left out: there is nothing to destroy, the command
    says it is missing, and some inputs are a file or something else (``--area`` a box,
    ``--vehicle`` a shipped name, ``--features geometric``)."""
    from ..core.errors import InputError

    ins = [(label, p) for label, p in _file_paths(inputs) if os.path.exists(p)]
    outs = list(_file_paths(outputs))
    for o_label, o in outs:
        for i_label, i in ins:
            if _same_file(o, i):
                raise InputError(f"{o_label} {o} is the same file as {i_label} {i}: writing it "
                                 f"would destroy that input; give {o_label} another path")
    for k, (a_label, a) in enumerate(outs):
        for b_label, b in outs[k + 1:]:
            if _same_file(a, b):
                raise InputError(f"{a_label} {a} and {b_label} {b} are the same file: give each "
                                 "output its own path")


def plan_raster(source, bathy_path=None) -> dict:
    """The implicit input of a command given a plan and no ``--bathy``: the raster the plan
    records (``{}`` for anything else, or when it is not found: the command says so)."""
    if bathy_path is not None:
        return {}
    from ..planners.plan import SurveyPlan, is_survey_plan, recorded_bathymetry

    try:
        if not is_survey_plan(source):
            return {}
        found = recorded_bathymetry(SurveyPlan.load(source), source)
    except AuvMissionError:
        return {}  # an unreadable plan: the command's own reading of it says what is wrong
    return {"the plan's raster": found} if found is not None else {}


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


def vehicle_option(required: bool = False, command: str | None = None):
    """``--vehicle``: a shipped profile's name or the path of a user's .toml (default sparus2;
    ``plot``: the one the file names)."""
    text = "Vehicle profile name (see `auvmission vehicles`) or a path to a profile .toml."
    if command == "plot":
        return click.option("--vehicle", default=None, help="Vehicle profile for --kind profile "
                            "and for the drift corridor on the map (default: the one the file "
                            "names).")
    kw = {"required": True} if required else {"default": "sparus2", "show_default": True}
    return click.option("--vehicle", help=text, **kw)


def bathy_option(command: str):
    """``--bathy``: the site's raster; for a plan, the raster it was made on by default (found
    and checked by its SHA-256); required where a mission file is uploaded."""
    text, required = _for(command, {
        "plot": ("Bathymetry raster (GeoTIFF) of the site. Default for a plan: the raster it was "
                 "made on (found and checked by its SHA-256).", False),
        "export": ("Bathymetry raster for a plan (.geojson). Default: the raster the plan was "
                   "made on, found from the plan and checked by its SHA-256.", False),
        "validate": ("Bathymetry raster (GeoTIFF) of the dive site; required for a mission file. "
                     "Default for a plan (.geojson from `auvmission plan`): the raster it was "
                     "made on, found from the plan and checked by its SHA-256.", False),
        "upload": ("Bathymetry raster of the dive site, for the validation before the upload.",
                   True),
    }, "--bathy")
    return click.option("--bathy", "bathy_path", required=required, default=None,
                        type=click.Path(dir_okay=False), help=text)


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


def band_option(func):
    """``--band N``: the band of a multi-band bathymetry raster (from 1), for every command
    that reads one; checked against the raster when it is read (one line naming its bands)."""
    return click.option(
        "--band",
        type=int,
        default=None,
        metavar="N",
        help="The band of a multi-band bathymetry raster that holds the depths or elevations "
        "(from 1). Default: the only band; a raster of several is refused without it (for a "
        "plan: the band it was made on).",
    )(func)


def _level_number(text, flag):
    """A number of metres from ``text`` (an InputError naming ``flag`` otherwise)."""
    from ..core.errors import InputError

    try:
        v = float(str(text).strip())
    except ValueError:
        v = None
    if v is None or not math.isfinite(v):
        raise InputError(f"{flag} {text!r}: give a finite number of metres above the raster's "
                         "vertical datum (negative below it)")
    return v


def check_water_level(ctx=None, param=None, value=None):
    """``--water-level M``: a finite number (m above the datum); None when not given (0, or a
    plan's own); a click callback."""
    return None if value is None else _level_number(value, "--water-level")


def check_tide_range(ctx=None, param=None, value=None):
    """``--tide-range LOW,HIGH``: None, or two finite numbers with LOW <= HIGH; a click
    callback (that the water level lies within it: :func:`water_levels`)."""
    from ..core.errors import InputError

    if value is None:
        return None
    parts = str(value).split(",")
    if len(parts) != 2:
        raise InputError(f"--tide-range {value!r}: give LOW,HIGH, the lowest and highest water "
                         "level during the dive in metres above the raster's vertical datum "
                         "(e.g. --tide-range -0.5,1.8)")
    lo, hi = (_level_number(p, "--tide-range") for p in parts)
    if lo > hi:
        raise InputError(f"--tide-range {value}: LOW {lo:g} is above HIGH {hi:g}; give the "
                         "lowest water first")
    return lo, hi


def water_levels(water_level, tide_range, plan=None):
    """``(W, (LOW, HIGH) or None)`` of a command's ``--water-level`` and ``--tide-range``,
    checked together (the water level within the range): an InputError, one line. Neither
    given and a ``plan`` (a SurveyPlan): the levels it was planned for (0 for a plan that
    records none); one given: that one, the other not taken from the plan."""
    from ..mission.model import water_levels as check

    if water_level is None and tide_range is None and plan is not None:
        water_level = getattr(plan, "water_level_m", None)
        rng = getattr(plan, "tide_range_m", None)
        tide_range = None if rng is None else (float(rng[0]), float(rng[1]))
    check(water_level, tide_range)
    return float(water_level or 0.0), tide_range


def water_level_option(command: str):
    """``--water-level M``: the sea surface's height above the raster's vertical datum during
    the dive (default 0: the raster's depths are below the surface)."""
    text = ("The sea surface's height above the bathymetry's vertical datum during the dive, in "
            "metres (negative below it): a raster depth d is d + M below the surface. "
            "Default 0; for a plan (.geojson), the levels it was planned for. ")
    return click.option("--water-level", "water_level", default=None, metavar="M",
                        callback=check_water_level, help=text + _for(command, {
                            "plan": "The planners check the seafloor depth limits over "
                                    "--tide-range, the depth legs are computed for this level.",
                            "campaign": "The planners check the seafloor depth limits over "
                                        "--tide-range, the depth legs are computed for this "
                                        "level.",
                            "export": "The depth legs are computed for this level, so that the "
                                      "survey altitude holds at it; the gate replays the whole "
                                      "--tide-range.",
                            "validate": "The totals are replayed at this level, the limits over "
                                        "the whole --tide-range.",
                        }, "--water-level"))


def tide_range_option(command: str):
    """``--tide-range LOW,HIGH``: the lowest and highest water level during the dive."""
    text = ("The lowest and highest water level during the dive, in metres above the "
            "bathymetry's vertical datum (default: --water-level alone); --water-level lies "
            "within it. ")
    return click.option("--tide-range", "tide_range", default=None, metavar="LOW,HIGH",
                        callback=check_tide_range, help=text + _for(command, {
                            "plan": "Planned conservatively: the shallowest seafloor at LOW, "
                                    "the deepest at HIGH.",
                            "campaign": "Planned conservatively: the shallowest seafloor at "
                                        "LOW, the deepest at HIGH; each dive is replayed over "
                                        "it.",
                            "validate": "Depth legs keep the minimum altitude at LOW and the "
                                        "imaging altitude at HIGH; every depth stays within the "
                                        "rating at HIGH. A finding names the level it fails at.",
                            "export": "Planned (one-step) and replayed by the gate over it: "
                                      "depth legs keep the minimum altitude at LOW and the "
                                      "imaging altitude at HIGH, every depth within the rating "
                                      "at HIGH.",
                        }, "--tide-range"))


def tide_options(command: str):
    """``--water-level`` and ``--tide-range`` (:func:`water_level_option`,
    :func:`tide_range_option`)."""
    return lambda func: _apply(func, [water_level_option(command), tide_range_option(command)])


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


# The field options: where the dive starts and ends, and what it must keep clear of. The
# commands that plan take them as what to plan for (``"plan"``: plan, export, evaluate;
# ``"campaign"``: several dives); the commands that check a mission file (``"validate"``,
# ``"upload"``) as what the file must do. One declaration of each, its wording keyed by command.

#: The commands that check a mission file, the other keys of the field options' wording.
CHECKING_COMMANDS = ("validate", "upload")


#: Every command a shared option may be declared for.
COMMANDS = ("plan", "export", "campaign", "evaluate", "validate", "upload", "plot", "cache")


def _for(command: str, texts: dict, option: str):
    """The wording (or ``(wording, required)``) of a shared option for ``command``:
    ``texts[command]``; without an entry of its own, ``upload`` takes validate's, and ``export``
    the plan's after "One-step export: " (export plans as ``plan`` does, in one step before
    writing). One lookup for every shared option."""
    if command not in COMMANDS:
        raise ValueError(f"{option}: unknown command {command!r}; one of {', '.join(COMMANDS)}")
    if command in texts:
        return texts[command]
    if command == "upload" and "validate" in texts:
        return texts["validate"]
    if command == "export" and "plan" in texts:
        text = texts["plan"]
        if isinstance(text, tuple):
            return ("One-step export: " + text[0][0].lower() + text[0][1:], *text[1:])
        return "One-step export: " + text[0].lower() + text[1:]
    raise ValueError(f"{option} is not declared for `{command}`")


def launch_option(command: str):
    """``--launch LAT,LON|E,N`` (repeatable for a campaign: one per dive)."""
    text = _for(command, {
        "plan": "Where the dive starts: LAT,LON in degrees or E,N in the raster's CRS. "
                "Default: the informative start.",
        "campaign": "Where a dive starts: LAT,LON in degrees or E,N in the raster's CRS. "
                    "Repeatable: one per dive, or one for all. Default: the informative start "
                    "of each dive.",
        "validate": "Where the vehicle is launched: LAT,LON in degrees or E,N in the raster's "
                    "CRS; the mission must start within the vehicle's initial position error "
                    "of it (rule launch_position). Default for a plan: the launch it was made "
                    "with; else not checked (a MAVLink file's home is its start).",
        "upload": "Where the vehicle is launched: LAT,LON in degrees or E,N in the raster's "
                  "CRS; the mission must start within the vehicle's initial position error of "
                  "it (rule launch_position). Default: not checked (the file's home is its "
                  "start).",
    }, "--launch")
    many = {"multiple": True} if command == "campaign" else {}
    return click.option("--launch", "launch", default=None, metavar="LAT,LON|E,N", help=text,
                        **many)


def recover_option(command: str):
    """``--recover LAT,LON|E,N|launch``."""
    return click.option("--recover", default=None, metavar="LAT,LON|E,N|launch",
                        help=_for(command, {
                            "plan": "Where the dive must end (within --recover-radius), or "
                                    "'launch'. The whole track, the way back included, fits the "
                                    "budget.",
                            "campaign": "Where every dive must end (within --recover-radius), "
                                        "or 'launch' (each dive's own launch).",
                            "validate": "Where the vehicle is recovered: LAT,LON, E,N, or "
                                        "'launch' (--launch, else the plan's launch or a MAVLink "
                                        "file's home); the mission must end within "
                                        "--recover-radius of it, navigation drift included (rule "
                                        "recovery_position). Default for a plan: the recovery it "
                                        "was made with; for a QGroundControl .plan: its rally "
                                        "point; else not checked.",
                            "upload": "Where the vehicle is recovered: LAT,LON, E,N, or "
                                      "'launch' (--launch, else the file's home); the mission "
                                      "must end within --recover-radius of it, navigation drift "
                                      "included (rule recovery_position). Default for a "
                                      "QGroundControl .plan: its rally point; else not checked.",
                        }, "--recover"))


#: The widest ``--recover-radius`` taken (m): 10 km, wider than any site a dive covers (a
#: radius is how near the boat the vehicle must surface; beyond this it is a typo).
MAX_RECOVER_RADIUS_M = 10_000.0


def check_recover_radius(ctx=None, param=None, value=None):
    """``--recover-radius``: None, or a finite distance > 0 and at most
    :data:`MAX_RECOVER_RADIUS_M` (else an InputError, one line); a click callback."""
    from ..core.errors import InputError

    if value is None:
        return None
    if not (math.isfinite(value) and 0 < value <= MAX_RECOVER_RADIUS_M):
        raise InputError(f"--recover-radius {value!r}: give a distance > 0 and at most "
                         f"{MAX_RECOVER_RADIUS_M:g} m (10 km, wider than any dive site) in "
                         "metres")
    return value


def check_recover_radius_needs_point(recover, recover_radius) -> None:
    """A planning command's ``--recover-radius`` without ``--recover``: an InputError (the
    radius is of a recovery point, and nothing else would take it)."""
    from ..core.errors import InputError

    if recover_radius is not None and recover is None:
        raise InputError(f"--recover-radius {recover_radius:g} applies to a recovery point, and "
                         "none is given: give --recover LAT,LON (or E,N, or 'launch'), or leave "
                         "--recover-radius out")


def recover_radius_option(command: str):
    """``--recover-radius M`` (default: the vehicle's waypoint tolerance), checked as it is
    read (:func:`check_recover_radius`)."""
    planned = ("How near the recovery point the dive must end (m). Default: the vehicle's "
               "waypoint tolerance.")
    return click.option("--recover-radius", type=float, default=None, metavar="M",
                        callback=check_recover_radius,
                        help=_for(command, {
                            "plan": planned, "campaign": planned,
                            "validate": "How near the recovery point the dive must end (m); "
                                        "where the radius leaves room for it, the drift radius "
                                        "at the end must fit inside it too. Default: the "
                                        "plan's, else the vehicle's waypoint tolerance.",
                            "upload": "How near the recovery point the dive must end (m); "
                                      "where the radius leaves room for it, the drift radius "
                                      "at the end must fit inside it too. Default: the "
                                      "vehicle's waypoint tolerance.",
                        }, "--recover-radius"))


def avoid_option(command: str):
    """``--avoid ZONES``, repeatable."""
    planned = ("No-go zones: a GeoJSON file of polygons (lon/lat), or a QGroundControl .plan "
               "(its exclusion fence). Repeatable.")
    return click.option("--avoid", multiple=True, metavar="ZONES", help=_for(command, {
        "plan": planned, "campaign": planned,
        "validate": "No-go zones (GeoJSON polygons, or a .plan's exclusion fence); repeatable. "
                    "Default for a plan: its own; for a QGroundControl .plan mission: its "
                    "geofence.",
        "upload": "No-go zones the validation checks (as for `validate`); repeatable.",
    }, "--avoid"))


def avoid_buffer_option(command: str):
    """``--avoid-buffer M`` (default: the vehicle's zone_buffer_m)."""
    planned = "Clearance kept from the no-go zones (m). Default: the vehicle's zone_buffer_m."
    return click.option("--avoid-buffer", type=float, default=None, metavar="M",
                        help=_for(command, {
                            "plan": planned, "campaign": planned, "upload": planned,
                            "validate": "Clearance kept from the no-go zones (m). Default: the "
                                        "plan's, else the vehicle's zone_buffer_m.",
                        }, "--avoid-buffer"))


def operating_area_option(command: str):
    """``--area POLYGON`` of the commands that check a mission file (the planning commands'
    --area also crops the raster: :func:`area_option`)."""
    return click.option("--area", default=None, metavar="POLYGON", help=_for(command, {
        "validate": "Operating area (GeoJSON polygon, or a QGroundControl .plan's inclusion "
                    "fence) the track, turn arcs included, must stay in. Default for a plan: its "
                    "own; for a QGroundControl .plan mission: its geofence.",
        "upload": "Operating area the validation checks (as for `validate`).",
    }, "--area"))


def field_options(func):
    """``--launch``, ``--recover``, ``--recover-radius``, ``--avoid`` and ``--avoid-buffer``:
    where the dive starts and ends, and what it must keep clear of (one definition for plan,
    export and evaluate)."""
    return _apply(func, [opt("plan") for opt in (
        launch_option, recover_option, recover_radius_option, avoid_option, avoid_buffer_option)])


def check_field_options(func=None, *, command: str = "validate"):
    """The field options of the commands that check a mission file (``command``: validate or
    upload): ``--launch``, ``--recover`` and ``--recover-radius`` (where it must start and end,
    :func:`dive_ends`), ``--area``, ``--avoid`` and ``--avoid-buffer``."""
    if func is None:
        return lambda f: check_field_options(f, command=command)
    if command not in CHECKING_COMMANDS:
        raise ValueError(f"unknown command {command!r}; one of {', '.join(CHECKING_COMMANDS)}")
    return _apply(func, [opt(command) for opt in (
        launch_option, recover_option, recover_radius_option, operating_area_option,
        avoid_option, avoid_buffer_option)])


def dive_ends(bathy, vehicle, launch=None, recover=None, recover_radius=None, plan=None,
              mission=None, path=None) -> dict:
    """The launch and recovery a mission is checked against, as
    :func:`auvmission.predive.validate.validate` takes them (``launch`` and ``recover`` projected into
    ``bathy``'s CRS, ``recover_radius_m``; None: not checked).

    Each comes from its option, parsed as ``plan`` parses it
    (:func:`auvmission.pipeline.parse_point`), else from what ``plan`` (a
    :class:`~auvmission.planners.plan.SurveyPlan`) or the mission file at ``path`` records: a
    QGroundControl ``.plan``'s one rally point is its recovery point, and a MAVLink file's home
    (its start) is what ``--recover launch`` means when no launch is known. COLA2, CSV and the
    map formats hold neither. What was taken from the record is said in one line."""
    from ..core.errors import InputError

    rec, home = _recorded_ends(bathy, plan, mission, path)

    def point(value, flag):
        from ..pipeline import parse_point

        return [float(v) for v in parse_point(value, bathy, flag)]

    launch_xy = point(launch, "--launch") if launch is not None else rec.get("launch")
    if recover is None:
        recover_xy = rec.get("recover")
    elif recover.strip().lower() == "launch":
        recover_xy = launch_xy if launch_xy is not None else home
        if recover_xy is None:
            raise InputError(f"--recover launch needs a --launch point: {path} does not record "
                             "where the dive was launched")
    else:
        recover_xy = point(recover, "--recover")
    radius = recover_radius
    if radius is not None:
        if not (math.isfinite(radius) and radius >= 0):
            raise InputError(f"--recover-radius {radius!r}: give a distance >= 0 in metres")
        if recover_xy is None:
            raise InputError("--recover-radius applies to a recovery point, and none is known: "
                             "give --recover LAT,LON (or E,N, or 'launch')")
    elif recover_xy is not None:
        radius = rec.get("recover_radius_m")
    said = [(what, flag, xy) for what, flag, given, xy in (
        ("launch", "--launch", launch, launch_xy),
        ("recovery point", "--recover", recover, recover_xy)) if given is None and xy is not None]
    if said:
        from ..core.geo import to_lonlat

        def ll(p):
            lon, lat = to_lonlat(bathy.crs, [p[0]], [p[1]])
            return f"{float(lat[0]):.6f},{float(lon[0]):.6f}"

        r = vehicle.waypoint_tolerance_m if radius is None else radius
        parts = [f"the {w} {ll(p)}" + (f" (radius {r:g} m)" if w == "recovery point" else "")
                 for w, _, p in said]
        flags = "/".join(f for _, f, _ in said)
        click.echo(f"checked against {' and '.join(parts)} recorded in {path} ({flags} "
                   f"replace{'s it' if len(said) == 1 else ' them'})")
    return {"launch": launch_xy, "recover": recover_xy, "recover_radius_m": radius}


def _recorded_ends(bathy, plan, mission, path):
    """``(recorded, home)`` for :func:`dive_ends`: the ``launch``, ``recover`` and
    ``recover_radius_m`` the plan or the file records, and a MAVLink file's home (projected)."""
    if plan is not None:
        # in the plan's CRS, which is the bathymetry's (Mission.from_plan refuses another)
        return {"launch": plan.launch, "recover": plan.recover,
                "recover_radius_m": plan.recover_radius_m}, None
    from .. import formats
    from ..core.geo import from_lonlat

    entry = formats.of(mission)
    if entry is None or not (entry.home_is_launch or entry.recovery_point is not None):
        return {}, None

    def xy(lat, lon):
        x, y = from_lonlat(bathy.crs, [lon], [lat])
        return [float(x[0]), float(y[0])]

    home = xy(mission.waypoints[0].lat, mission.waypoints[0].lon) if entry.home_is_launch else None
    rec = {}
    if entry.recovery_point is not None:
        lat, lon, n = entry.recovery_point(path)
        if lat is not None:
            rec["recover"] = xy(lat, lon)
        elif n > 1:
            click.echo(f"{path} has {n} rally points: which one is the recovery point is not "
                       "known, so the end is not checked (give --recover)")
    return rec, home


def check_planner(name: str) -> None:
    """An InputError naming the planners unless ``name`` is one of them."""
    from ..core.errors import InputError
    from ..planners import planner_names

    names = planner_names()
    if name not in names:
        raise InputError(f"--planner {name!r}: choose one of {', '.join(names)}")


# ---------------------------------------------------------------------------------------------
# The options several commands share, each declared once here. What differs between the
# commands (the help's wording, whether --budget is required, a file or a folder for -o) is
# declared beside the option, keyed by the command: ``"plan"`` makes one plan, ``"export"`` plans
# in one step before writing (its planning options' help starts "One-step export:"),
# ``"campaign"`` plans several dives and ``"evaluate"`` runs several planners many times.

#: The commands that plan, the keys of the per-command wording below.
PLANNING_COMMANDS = ("plan", "export", "campaign", "evaluate")


def budget_option(command: str):
    """``--budget`` (m): required where the command always plans (plan, campaign); optional for
    a one-step export and for evaluate (which takes --budgets instead)."""
    text, required = _for(command, {
        "plan": ("Distance budget of the survey in metres (the plan is never longer).", True),
        "export": ("One-step export: distance budget (m).", False),
        "campaign": ("Distance budget of each dive in metres (no dive is longer).", True),
        "evaluate": ("Distance budget of every path in metres (required unless --budgets).",
                     False),
    }, "--budget")
    return click.option("--budget", type=float, required=required, default=None, help=text)


class _PlannerOption(click.Option):
    """``--planner``, whose help names the registered planners (the default first), read from
    the registry when the help is shown: a new planner needs no edit here, and nothing is loaded
    unless the help is shown."""

    def __init__(self, *args, help_prefix: str = "", **kwargs):
        super().__init__(*args, **kwargs)
        self.help_prefix = help_prefix

    def get_help_record(self, ctx):
        from ..planners import planner_names

        names = sorted(planner_names(), key=lambda n: n != self.default)
        listed = ", ".join(names[:-1]) + " or " + names[-1] if len(names) > 1 else names[0]
        self.help = f"{self.help_prefix}{listed}."
        return super().get_help_record(ctx)


def planner_option(command: str):
    """``--planner`` (default rrt): one of the registered planners."""
    prefix = _for(command, {"plan": "", "export": "One-step export: ", "campaign": ""},
                  "--planner")
    return click.option("--planner", cls=_PlannerOption, default="rrt", show_default=True,
                        help_prefix=prefix)


def features_option(command: str):
    """``--features``: geometric, encoded, a feature raster or (where planned) an encoder."""
    planned = ("'geometric' (slope, aspect, TRI, depth), 'encoded' (an autoencoder trained on "
               "this site, cached), a feature raster from `auvmission features`, or an encoder "
               "model (.pt).")
    return click.option("--features", "features", default="geometric", show_default=True,
                        help=_for(command, {
                            "plan": planned, "campaign": planned,
                            "evaluate": "'geometric', 'encoded' or a feature raster from "
                                        "`auvmission features`.",
                        }, "--features"))


def iterations_option(command: str):
    """``--iterations`` per start (default: the planner's own unless --time-limit)."""
    planned = ("Iterations per start (templates: candidates). Default: the planner's own "
               "(10000; templates 1000) unless --time-limit is given. A search in which no "
               "leg has passed the vehicle's checks after max(500, 10 % of them) iterations "
               "stops there and says what refused the legs; when the first start finds no "
               "plan the other restarts are not run.")
    return click.option("--iterations", type=int, default=None, help=_for(command, {
        "plan": planned, "campaign": planned,
        "evaluate": "Iterations per start. Default: each planner's own (10000; templates 1000 "
                    "candidates) unless --time-limit is given.",
    }, "--iterations"))


def time_limit_option(command: str):
    """``--time-limit`` (s), shared by the restarts."""
    return click.option("--time-limit", type=float, default=None, help=_for(command, {
        "plan": "Seconds of planning in all, shared by the restarts (anytime).",
        "campaign": "Seconds of planning per dive, shared by the restarts (anytime).",
        "evaluate": "Seconds of planning per run, shared by its restarts.",
    }, "--time-limit"))


def restarts_option(command: str):
    """``--restarts`` (default 3): independent starts, the best kept."""
    return click.option("--restarts", type=int, default=3, show_default=True, help=_for(command, {
        "plan": "Independent starts; the best by M_K is kept.",
        "campaign": "Independent starts per dive; the best by the objective is kept.",
        "evaluate": "Starts per run; the best by M_K is kept (the paper uses 3).",
    }, "--restarts"))


def expansion_option(command: str):
    """``--expansion`` (m): the planners' step."""
    planned = ("Expansion distance (m). Default: budget/25, at least 4 cells, at most the "
               "vehicle's longest leg.")
    return click.option("--expansion", type=float, default=None, help=_for(command, {
        "plan": planned, "campaign": planned}, "--expansion"))


def seed_option(command: str):
    """``--seed`` (default 0)."""
    return click.option("--seed", type=int, default=0, show_default=True, help=_for(command, {
        "plan": "Seed of every random choice.",
        "campaign": "Seed of every random choice (dive k plans with seed + k - 1).",
        "evaluate": "Seed of the feature space and of every run.",
        "plot": "Seed of the feature space (clusters).",
    }, "--seed"))


def param_option(command: str):
    """``--param``, repeatable: KEY=VALUE for the one planner, PLANNER.KEY=VALUE in evaluate."""
    one = ("KEY=VALUE", "Planner parameter, repeatable (e.g. --param k_nearest=30).")
    metavar, text = _for(command, {
        "plan": one, "campaign": one,
        "export": (one[0], "One-step export: planner parameter, repeatable (e.g. --param "
                           "k_nearest=30)."),
        "evaluate": ("PLANNER.KEY=VALUE", "Planner parameter, repeatable (e.g. --param "
                                          "rrt.k_nearest=30)."),
    }, "--param")
    return click.option("--param", "params", multiple=True, metavar=metavar, help=text)


def planning_options(func=None, *, command: str = "campaign"):
    """``--planner``, ``--features``, ``--iterations``, ``--time-limit``, ``--restarts``,
    ``--expansion``, ``--seed`` and ``--param``: how a plan is made, the same options for every
    command that makes plans with one planner (plan, export, campaign; only the wording of the
    help differs)."""
    if func is None:
        return lambda f: planning_options(f, command=command)
    return _apply(func, [opt(command) for opt in (
        planner_option, features_option, iterations_option, time_limit_option, restarts_option,
        expansion_option, seed_option, param_option)])


def habitat_option(command: str):
    """``--habitat``: a habitat label GeoTIFF, for M_H."""
    where = _for(command, {"plan": "summary", "evaluate": "table"}, "--habitat")
    return click.option("--habitat", default=None, type=click.Path(dir_okay=False),
                        help=f"Habitat label GeoTIFF: adds M_H (habitat classes visited) to the "
                        f"{where}.")


def output_option(command: str):
    """``-o``/``--output`` (required): the file (plan, export) or folder (campaign, evaluate)
    the command writes."""
    folder, text = _for(command, {
        "plan": (False, "Plan file to write (.geojson)."),
        "export": (False, "Mission file to write (e.g. dive.xml, dive.waypoints, dive.plan, "
                          "dive.csv)."),
        "campaign": (True, "Folder to write into (created if missing): diveN.geojson, the diveN "
                           "mission files, campaign.png, campaign.md and campaign.json."),
        "evaluate": (True, "Folder for results.json, results.md and the figures (created if "
                           "missing)."),
    }, "--output")
    kind = click.Path(file_okay=False) if folder else click.Path(dir_okay=False)
    return click.option("-o", "--output", required=True, type=kind, help=text)


def format_option(command: str):
    """``--format``: the mission format written (default: the vehicle's)."""
    return click.option("--format", "fmt", default=None, help=_for(command, {
        "export": "cola2, cola2-v1, mavlink, qgc-plan, csv, geojson or kml. Default: from the "
                  "output's extension, else the vehicle's default format.",
        "campaign": "Mission format of the dive files. Default: the vehicle's default format.",
    }, "--format"))


def vertical_mode_option(command: str):
    """``--vertical-mode``: hold the survey altitude or fly computed depths."""
    return click.option("--vertical-mode", type=click.Choice(["altitude", "depth"]),
                        default=None, help=_for(command, {
                            "export": "Hold the survey altitude (only where the vehicle software "
                                      "supports it) or fly computed depths. Default: altitude "
                                      "when the vehicle and the format support it, else depth.",
                            "campaign": "As for `export`: hold the survey altitude where the "
                                        "vehicle and the format support it, else fly computed "
                                        "depths.",
                        }, "--vertical-mode"))


def force_option(command: str):
    """``--force``: write even what fails validation."""
    return click.option("--force", is_flag=True, help=_for(command, {
        "export": "Write the mission even if validation fails.",
        "campaign": "Write the dive files even if a dive fails validation.",
    }, "--force"))


def launch_candidates_option(command: str):
    """``--launch-candidates``: points where the boat can deploy (CSV lat,lon or GeoJSON)."""
    return click.option("--launch-candidates", "launch_candidates", default=None,
                        type=click.Path(dir_okay=False), help=_for(command, {
                            "campaign": "Points where the boat can deploy: a CSV with lat,lon "
                                        "columns or a GeoJSON of Points. Each dive is planned "
                                        "from every one and starts from the one whose dive "
                                        "gives the lowest campaign objective (M_K over all "
                                        "dives so far).",
                            "evaluate": "With --campaign: the launch points to choose from (a "
                                        "CSV with lat,lon columns or a GeoJSON of Points).",
                        }, "--launch-candidates"))


def campaign_field_options(func):
    """:func:`field_options` for a campaign: ``--launch`` repeatable (one per dive, or one for
    all) and ``--recover launch`` meaning each dive's own launch."""
    return _apply(func, [opt("campaign") for opt in (
        launch_option, recover_option, recover_radius_option, avoid_option, avoid_buffer_option)])


# The site cache (auvmission.core.cache): where a site's features, fitted feature space and
# held-out fits are kept between runs, for every command that plans.

def cache_dir_option(command: str):
    """``--cache-dir DIR``: the site cache's folder (default: $AUVMISSION_CACHE, else the
    user's cache folder)."""
    default = ("Default: $AUVMISSION_CACHE, else the user's cache folder (~/.cache/auvmission "
               "on Linux).")

    def kept(what, prefix="Folder"):
        return (f"{prefix} of the site cache: {what} of a site (a raster file) are kept "
                "there and reused when it is planned on again with the same settings, with the "
                f"same results. {default}")

    return click.option("--cache-dir", "cache_dir", default=None, metavar="DIR",
                        type=click.Path(file_okay=False), help=_for(command, {
                            "plan": kept("the features, the fitted feature space and the "
                                         "held-out fits"),
                            "campaign": kept("the features, the fitted feature space and the "
                                             "held-out fits"),
                            "export": kept("the features and the fitted feature space",
                                           "One-step export: folder"),
                            "evaluate": kept("the features and the fitted feature space") +
                            " (The held-out fits of an evaluation are made afresh.)",
                            "cache": f"Folder of the site cache. {default}",
                        }, "--cache-dir"))


def no_cache_option(command: str):
    """``--no-cache``: neither read nor write the site cache."""
    def afresh(what, prefix="Neither"):
        return (f"{prefix} read nor write the site cache: compute {what} afresh (the results "
                "are the same).")

    planned = afresh("the features, the feature space and the held-out fits")
    return click.option("--no-cache", "no_cache", is_flag=True, default=False,
                        help=_for(command, {
                            "plan": planned, "campaign": planned,
                            "export": afresh("the features and the feature space",
                                             "One-step export: neither"),
                            "evaluate": afresh("the features and the feature space of each "
                                               "site"),
                        }, "--no-cache"))


def cache_options(command: str):
    """``--cache-dir`` and ``--no-cache`` (:func:`cache_dir_option`, :func:`no_cache_option`)."""
    return lambda func: _apply(func, [cache_dir_option(command), no_cache_option(command)])


def site_cache(cache_dir=None, no_cache: bool = False):
    """The :class:`~auvmission.core.cache.SiteCache` of a command's ``--cache-dir`` and
    ``--no-cache``."""
    from ..core.cache import SiteCache

    return SiteCache.from_options(cache_dir, no_cache)
