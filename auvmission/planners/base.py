"""The one planner contract: declared parameters, termination, status, results and the registry.

Every planner is ``Planner(**params).plan(problem, stop, seed) -> PlanResult``, as OMPL's planners
are (``solve(ptc)`` returning a ``PlannerStatus``, parameters declared with a type and a range):

* **Parameters** are declared once, as :class:`Param` (type, range or choices, default, help);
  the base class checks every value given (``--param KEY=VALUE``), the CLI's ``--help`` and the
  README print the declarations (:func:`describe_parameters`). Constructors only store them
  (scikit-learn style).
* **Default iterations** per start are declared once per planner (``default_iterations``).
* **Termination** (:class:`Termination`): iterations, wall time or both. Planners are *anytime*:
  when it says so they return the best path found so far.
* **Status** (:class:`Status`) says why the planner stopped.
* **State** of one run lives in a per-run object inside ``_plan``, never on the planner.
* **Rejections** are counted by the problem's :class:`~auvmission.motion.constraints.Constraints`; the
  base class reports those counted during the run (``PlanResult.rejections``).
* **Checks** (:class:`Checks`): what the shared tests in ``tests/planners/`` run the planner with
  and hold it to, declared by the planner, so the tests keep no table of planners.

**A planner is one file.** A module (or a subpackage, e.g. ``mcts/``) directly under
``auvmission/planners/`` whose ``Planner`` subclass carries ``@register`` is found by the
registry with no list to edit: when a planner is first asked for (:func:`get_planner`,
:func:`planner_names`, ...) :func:`discover` imports every module and subpackage of the package
(names starting with ``_`` excepted); the helper modules (``toolkit``, ``start``, ``completion``)
register nothing and so add no planner. Third-party packages add planners through the entry-point
group ``auvmission.planners`` (:data:`ENTRY_POINT_GROUP`), e.g. in their ``pyproject.toml``::

    [project.entry-points."auvmission.planners"]
    spiral = "auvmission_spiral.planner:SpiralPlanner"   # or just the module, if it @registers

Nothing is imported before a planner is asked for, so the commands that plan nothing (``--help``,
``info``, ``export`` of a saved plan) never load the planners or the compiled kernels they use.
"""

from __future__ import annotations

import enum
import importlib
import math
import pkgutil
import sys
import time
import warnings
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from ..core.errors import InputError, PlanningError
from ..core.bounds import MAX_ITERATIONS, MAX_RESTARTS, SEARCH_MEMORY_BYTES, fmt_bytes
from ..limits import REASONS, reason_text
from ..motion.legs import incoming_headings
# what refuses every plan on a site lives with the precheck (and is imported from here too)
from .feasibility import (BLOCKED_SITE_CELLS, blocked_site, distance_text,  # noqa: F401
                          fmt_counts, grid_way_m, precheck, search_budget_m, step_m)

PLANNERS: dict = {}


class Status(str, enum.Enum):
    """Why a planner stopped (OMPL's ``PlannerStatus``, for informative planners)."""

    #: the planner's own goal met in full (a transect found; Cluster-TSP visits every cluster)
    EXACT_SOLUTION = "exact_solution"
    #: a plan, but the planner's goal only in part (Cluster-TSP: some clusters unreached)
    APPROXIMATE_SOLUTION = "approximate_solution"
    #: the iteration limit (templates: every candidate scored) was reached
    ITERATION_LIMIT = "iteration_limit"
    #: the time limit was reached
    TIME_LIMIT = "time_limit"
    #: nothing was left to expand before either limit
    TREE_EXHAUSTED = "tree_exhausted"
    #: no start the vehicle can leave (raised as :class:`NoFeasibleStart`, never returned)
    NO_FEASIBLE_START = "no_feasible_start"

    def __str__(self) -> str:
        return self.value


class NoFeasibleStart(PlanningError):
    """No start from which the vehicle can leave under its constraints."""

    status = Status.NO_FEASIBLE_START


@dataclass(frozen=True)
class Param:
    """One declared planner parameter.

    ``kind``: int, float, bool or str. Numbers may have a range (``low``/``high``, open ends with
    ``low_open``/``high_open``); strings ``choices`` (``multiple``: a comma-separated subset).
    ``optional``: None is allowed (it means "derived from the problem", said in ``help``).
    """

    default: object
    help: str
    kind: type = float
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    high_open: bool = False
    choices: tuple | None = None
    multiple: bool = False
    optional: bool = False

    def describe(self) -> str:
        """``float in (0, 1], default 0.8`` and the like."""
        if self.choices:
            what = ("comma-separated subset of " if self.multiple else "one of ") + \
                ", ".join(self.choices)
        else:
            what = {int: "whole number", float: "number", bool: "true or false",
                    str: "text"}[self.kind]
            if self.low is not None or self.high is not None:
                lo = "-inf" if self.low is None else f"{self.low:g}"
                hi = "inf" if self.high is None else f"{self.high:g}"
                lb = "(" if self.low_open or self.low is None else "["
                rb = ")" if self.high_open or self.high is None else "]"
                what += f" in {lb}{lo}, {hi}{rb}"
        default = "derived" if self.default is None else _fmt(self.default)
        return f"{what}, default {default}" + (" (or none)" if self.optional else "")

    def check(self, planner: str, name: str, value):
        """``value`` if it fits the declaration (ints are accepted for floats), else an
        InputError naming the planner, the parameter and what it takes."""
        if value is None and self.optional:
            return None
        ok = True
        kind = self.kind
        if kind is bool:
            ok = isinstance(value, (bool, np.bool_))
        elif kind is int:
            ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
        elif kind is float:
            ok = (isinstance(value, (int, float, np.integer, np.floating))
                  and not isinstance(value, (bool, np.bool_)) and math.isfinite(float(value)))
        elif kind is str:
            ok = isinstance(value, str)
        if ok and kind in (int, float):
            v = float(value)
            if self.low is not None:
                ok &= v > self.low if self.low_open else v >= self.low
            if self.high is not None:
                ok &= v < self.high if self.high_open else v <= self.high
        if ok and self.choices:
            items = [s.strip() for s in value.split(",")] if self.multiple else [value]
            ok = bool(items) and all(i in self.choices for i in items)
        if not ok:
            raise InputError(f"{planner}: {name} = {value!r}: it takes a {self.describe()}")
        if kind is float:
            return float(value)
        if kind is int:
            return int(value)
        return value


@dataclass(frozen=True)
class Checks:
    """What the shared planner tests (``tests/planners/``: the conformance suite, the checked
    legs, the field planning) run a planner with and hold it to. Each planner declares its own
    (:attr:`Planner.checks`), so a new planner brings its settings with it and no test keeps a
    table of planners.

    ``iterations``: iterations per start that keep the quick checks quick (budget, constraints,
    determinism, every leg checked); ``field_iterations`` the same for the launch, recovery and
    no-go-zone checks (None: ``iterations``). ``beats_transects_on``: the metric on which the
    planner beats random straight transects of the budget's length on the Duxbury crop, run with
    ``quality_iterations`` -- ``"m_k"`` (lower; the reward-driven planners) or ``"m_c"``
    (higher; cluster coverage), None for a baseline that claims neither.
    ``habitat_iterations``: iterations per start (3 restarts) with which the planner visits every
    habitat class of the synthetic site at an adequate budget; None where it does not claim to.
    """

    iterations: int = 50
    field_iterations: int | None = None
    beats_transects_on: str | None = "m_k"
    quality_iterations: int = 200
    habitat_iterations: int | None = None

    def __post_init__(self):
        if self.beats_transects_on not in (None, "m_k", "m_c"):
            raise ValueError(f"beats_transects_on {self.beats_transects_on!r}: 'm_k', 'm_c' "
                             "or None")


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def register(cls):
    """Class decorator: make a planner available by its ``name``. Two different classes may not
    claim one name (the same class registered again, e.g. its module reloaded, replaces itself)."""
    old = PLANNERS.get(cls.name)
    if old is not None and (old.__module__, old.__qualname__) != (cls.__module__,
                                                                   cls.__qualname__):
        raise ValueError(f"planner name {cls.name!r} is taken by {old.__module__}."
                         f"{old.__qualname__}; give {cls.__module__}.{cls.__qualname__} "
                         "another name")
    PLANNERS[cls.name] = cls
    return cls


#: The entry-point group in which other distributions declare planners: the value is a module
#: whose import registers them (``@register``) or a ``module:Class`` (registered on load).
ENTRY_POINT_GROUP = "auvmission.planners"

#: What :func:`discover` has done: the package folders it scanned, the modules it imported and
#: whether it read the entry points.
_found = {"path": None, "modules": set(), "entry_points": False}


def discover(refresh: bool = False) -> None:
    """Import every planner so that its ``@register`` runs: each module and subpackage directly
    under the folders of ``auvmission.planners.__path__`` (private ``_names`` excepted), once,
    and the entry points of :data:`ENTRY_POINT_GROUP`, once (again with ``refresh``).

    The package is rescanned whenever its ``__path__`` changed, so a folder added to it is
    searched too. A planner module that fails to import raises (it is a bug in the package); an
    entry point that fails to load is skipped with a warning naming it (a broken plug-in does not
    take the built-in planners down)."""
    pkg = sys.modules[__package__]
    path = tuple(pkg.__path__)
    if refresh or path != _found["path"]:
        for info in pkgutil.iter_modules(path, prefix=f"{__package__}."):
            name = info.name
            if name.rpartition(".")[2].startswith("_") or name in _found["modules"]:
                continue
            importlib.import_module(name)
            _found["modules"].add(name)
        _found["path"] = path
    if refresh or not _found["entry_points"]:
        _found["entry_points"] = True
        from importlib import metadata  # stdlib; read only when a planner is asked for

        for ep in metadata.entry_points(group=ENTRY_POINT_GROUP):
            try:
                obj = ep.load()
                if isinstance(obj, type) and issubclass(obj, Planner) and \
                        PLANNERS.get(obj.name) is not obj:
                    register(obj)
            except Exception as exc:  # noqa: BLE001 - a plug-in's failure, whatever it is
                warnings.warn(f"planner entry point {ep.name} = {ep.value} "
                              f"({ENTRY_POINT_GROUP}) was not loaded: {exc}", RuntimeWarning,
                              stacklevel=2)


def get_planner(name: str, **params) -> "Planner":
    discover()
    if name not in PLANNERS:
        raise InputError(f"unknown planner {name!r}; choose one of {', '.join(sorted(PLANNERS))}")
    return PLANNERS[name](**params)


def planner_names() -> list:
    discover()
    return sorted(PLANNERS)


def default_iterations(name: str) -> int:
    """The iterations per start a planner runs when neither iterations nor a time limit is
    given (each planner declares its own: the paper's 10 000, 1000 candidate templates)."""
    discover()
    if name not in PLANNERS:
        raise InputError(f"unknown planner {name!r}; choose one of {', '.join(sorted(PLANNERS))}")
    return int(PLANNERS[name].default_iterations)


def describe_parameters(name: str | None = None) -> str:
    """Every planner's (or one planner's) declared parameters, one per line, for ``--help``."""
    discover()
    lines = []
    for n in ([name] if name else sorted(PLANNERS)):
        cls = PLANNERS[n]
        lines.append(f"{n} (default {cls.default_iterations} iterations per start):")
        if not cls.parameters:
            lines.append("  no parameters")
        for key, p in cls.parameters.items():
            lines.append(f"  {key}: {p.help} ({p.describe()})")
    return "\n".join(lines)


@dataclass
class Termination:
    """Stop after ``max_iterations`` and/or ``time_limit_s`` of wall time (whichever first)."""

    max_iterations: int | None = None
    time_limit_s: float | None = None
    #: the most iterations the search state may grow to (:meth:`Planner.bounded`) in a run
    #: bounded by time alone; unlike ``max_iterations`` it sizes nothing in advance
    iteration_cap: int | None = None
    _t0: float = field(default=0.0, repr=False)

    def __post_init__(self):
        if self.max_iterations is None and self.time_limit_s is None:
            raise InputError("a planner needs an iteration limit, a time limit, or both")
        if self.max_iterations is not None and self.max_iterations < 1:
            raise InputError("--iterations must be at least 1")
        if self.max_iterations is not None and self.max_iterations > MAX_ITERATIONS:
            raise InputError(f"--iterations {self.max_iterations}: at most {MAX_ITERATIONS} per "
                             "start (hours of planning; the paper's planners run 10000); give "
                             "fewer, or --time-limit")
        if self.time_limit_s is not None and self.time_limit_s <= 0:
            raise InputError("--time-limit must be positive (seconds)")

    def start(self) -> "Termination":
        self._t0 = time.perf_counter()
        return self

    @property
    def elapsed_s(self) -> float:
        return time.perf_counter() - self._t0

    def timed_out(self) -> bool:
        return self.time_limit_s is not None and self.elapsed_s >= self.time_limit_s

    def done(self, iterations: int) -> bool:
        if self.max_iterations is not None and iterations >= self.max_iterations:
            return True
        if self.iteration_cap is not None and iterations >= self.iteration_cap:
            return True
        return self.timed_out()

    def status(self) -> Status:
        """TIME_LIMIT when the time ran out, else ITERATION_LIMIT (for a planner that stopped
        because :meth:`done` said so)."""
        return Status.TIME_LIMIT if self.timed_out() else Status.ITERATION_LIMIT

    def split(self, parts: int) -> "Termination":
        """The share of this termination one of ``parts`` restarts gets."""
        return Termination(
            max_iterations=self.max_iterations,
            time_limit_s=None if self.time_limit_s is None else self.time_limit_s / parts,
        )


#: A search in which no leg has passed the vehicle's checks after this many iterations, or
#: :data:`EARLY_STOP_SHARE` of its iteration limit when that is more, stops there: a failing
#: search says why in a fraction of the time of a full one (:class:`_Watched`).
EARLY_STOP_ITERATIONS = 500
EARLY_STOP_SHARE = 0.1


class _Watched(Termination):
    """A run's termination (``stop``'s limits) that also ends a search in which no leg has
    passed the checks after :func:`early_stop_after` iterations. What passed is seen through
    the constraints' record of the legs that pass (:meth:`Constraints.recording`; an outer
    record, a test's, is watched and left as it is), which is let go as soon as one has
    passed. Planners that ask ``done(iterations)`` every iteration (the tree searches, the
    templates) stop so; the others run as before. Used as a context manager around the run."""

    def __init__(self, stop: Termination, constraints):
        super().__init__(max_iterations=stop.max_iterations, time_limit_s=stop.time_limit_s,
                         iteration_cap=stop.iteration_cap)
        self.patience = early_stop_after(stop)
        self.stopped_at = None
        self._root = getattr(constraints, "_parent", constraints)
        self._record = None
        self._base = 0
        self._owned = False
        self._grown = False

    def __enter__(self):
        root = self._root
        self._owned = getattr(root, "_passed", None) is None
        if self._owned:
            root._passed = []
        self._record = root._passed
        self._base = len(self._record)
        return self

    def __exit__(self, *exc):
        self._release()
        return False

    def _release(self):
        if self._owned and self._root._passed is self._record:
            self._root._passed = None
        self._owned = False

    def done(self, iterations: int) -> bool:
        if super().done(iterations):
            return True
        if self._grown:
            return False
        if self._record is not None and self._root._passed is not self._record:
            self._record = None  # another run let the record go: nothing known, no early stop
        if self._record is not None and len(self._record) > self._base:
            self._grown = True
            self._release()
            return False
        if self._record is not None and iterations >= self.patience:
            self.stopped_at = int(iterations)
            return True
        return False

    def note(self) -> str:
        """`` (the search stopped after N of M iterations: ...)`` when it stopped early."""
        if self.stopped_at is None:
            return ""
        of = f" of {self.max_iterations}" if self.max_iterations is not None else ""
        return (f" (the search stopped after {self.stopped_at}{of} iterations: no leg had "
                "passed the checks by then)")


def early_stop_after(stop: Termination) -> int:
    """Iterations after which a search in which nothing has passed the checks stops:
    ``max(EARLY_STOP_ITERATIONS, EARLY_STOP_SHARE x iterations)`` (the former alone for a run
    bounded by time)."""
    n = EARLY_STOP_ITERATIONS
    if stop.max_iterations is not None:
        n = max(n, int(math.ceil(EARLY_STOP_SHARE * int(stop.max_iterations))))
    return n


@dataclass
class PlanResult:
    path: np.ndarray  # (n, 2) projected waypoints, the start first
    status: Status
    iterations: int = 0
    reward: float = 0.0  # the planner's own objective for the returned path
    rewards: list = field(default_factory=list)  # best objective after each improvement
    timing: dict = field(default_factory=dict)
    rejections: Counter = field(default_factory=Counter)
    info: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    #: the planner's per-run state (e.g. InfoMCTS's search tree), for inspection; not saved
    run_state: object = field(default=None, repr=False, compare=False)
    #: "survey" or "transit" for every leg (None: all survey)
    leg_kinds: list | None = None

    @property
    def length_m(self) -> float:
        if len(self.path) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.path, axis=0).T).sum())


class Planner:
    """Base class: subclasses set ``name``, declare ``parameters`` and implement ``_plan``."""

    name = "base"
    #: parameter name -> :class:`Param`
    parameters: dict = {}
    #: iterations per start when the caller gives neither iterations nor a time limit
    default_iterations: int = 10_000
    #: what the shared planner tests run it with and hold it to (see :class:`Checks`)
    checks: Checks = Checks()

    def __init__(self, **params):
        unknown = set(params) - set(self.parameters)
        if unknown:
            raise InputError(
                f"planner {self.name!r} has no parameter(s) {', '.join(sorted(unknown))}; "
                f"it takes {', '.join(sorted(self.parameters)) or 'none'}"
            )
        self.params = {k: p.default for k, p in self.parameters.items()}
        for k, v in params.items():
            self.params[k] = self.parameters[k].check(self.name, k, v)

    def memory_estimate(self, problem, iterations: int) -> float:
        """Bytes the search state of one start holds after ``iterations`` iterations on
        ``problem`` (an upper estimate, computed before the run): what grows with the
        iterations (a tree's nodes) and what the parameters size (pools, rollouts). 0 for a
        planner whose memory does not grow with them (its batches are bounded by design)."""
        return 0.0

    def reach_from_launch_m(self, problem) -> float:
        """How far from the launch every plan of this planner reaches with its first leg (m),
        for :func:`~auvmission.planners.feasibility.precheck`, which refuses a launch whose
        connected water reaches less far. The planners that grow whole expansions from the
        launch (those that declare ``min_step_fraction``: only a path's last step may be
        shorter, and the budget is never shorter than one expansion) reach one expansion step;
        0 (nothing assumed) for the others. A planner may override it."""
        if "min_step_fraction" in self.parameters:
            return step_m(problem) * (1.0 - 1e-6)
        return 0.0

    def bounded(self, problem, stop: Termination) -> Termination:
        """``stop`` as this planner may run it on ``problem``: an InputError when its
        iterations would make the search state larger than :data:`SEARCH_MEMORY_BYTES`
        (:meth:`memory_estimate`); a run bounded by time alone also stops at the most
        iterations that fit (:attr:`Termination.iteration_cap`, status ``iteration_limit``).
        The estimate is made before anything is allocated."""
        limit = float(SEARCH_MEMORY_BYTES)
        if stop.max_iterations is not None:
            need = float(self.memory_estimate(problem, int(stop.max_iterations)))
            if need <= limit:
                return stop
            fit = self._iterations_within(problem, limit)
            per = need / max(int(stop.max_iterations), 1)
            if fit < 1:
                raise InputError(
                    f"{self.name}: even one iteration would hold about {fmt_bytes(need)} at this "
                    f"budget, expansion and these parameters, more than the "
                    f"{fmt_bytes(limit)} a start may hold; lower --budget, raise --expansion or "
                    "lower the planner's pool and rollout sizes (--param)")
            raise InputError(
                f"{self.name}: {stop.max_iterations} iterations would hold about "
                f"{fmt_bytes(need)} of search state (about {fmt_bytes(per)} an iteration at this "
                f"budget and expansion), more than the {fmt_bytes(limit)} a start may hold; "
                f"give --iterations {fit} or fewer")
        fit = self._iterations_within(problem, limit)
        if fit >= MAX_ITERATIONS:
            return stop
        if fit < 1:
            raise InputError(
                f"{self.name}: even one iteration would hold about "
                f"{fmt_bytes(self.memory_estimate(problem, 1))} at this budget, expansion and "
                f"these parameters, more than the {fmt_bytes(limit)} a start may hold; lower "
                "--budget, raise --expansion or lower the planner's pool and rollout sizes")
        return Termination(time_limit_s=stop.time_limit_s, iteration_cap=fit)

    def _iterations_within(self, problem, limit: float) -> int:
        """The most iterations (up to :data:`MAX_ITERATIONS`) whose :meth:`memory_estimate`
        is within ``limit`` (bisection: the estimate grows with the iterations); 0 if none."""
        if self.memory_estimate(problem, MAX_ITERATIONS) <= limit:
            return MAX_ITERATIONS
        lo, hi = 0, MAX_ITERATIONS
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if self.memory_estimate(problem, mid) <= limit:
                lo = mid
            else:
                hi = mid
        return lo

    def plan(self, problem, stop: Termination, seed: int = 0) -> PlanResult:
        stop = self.bounded(problem, stop)
        # what refuses every plan at once (kept on the problem: once per problem)
        precheck(problem, self.reach_from_launch_m(problem))
        stop.start()
        watched = _Watched(stop, problem.constraints).start()
        rng = np.random.default_rng(seed)
        with problem.constraints.tally() as rejections, _single_thread_blas(), watched:
            result = self._plan(problem, watched, rng)
            if getattr(problem, "recover", None) is not None and len(result.path) >= 2:
                finish_at_recovery(problem, result)
            fly_the_turn_arcs(problem, result)
        result.rejections = rejections
        result.timing.setdefault("wall_s", watched.elapsed_s)
        path = np.asarray(result.path, dtype=float).reshape(-1, 2)
        # a path that goes nowhere (a start, or a start and a recovery point at the launch)
        # is no survey: the same answer as no path at all
        flown = float(np.hypot(*np.diff(path, axis=0).T).sum()) if len(path) >= 2 else 0.0
        if len(path) < 2 or flown < 1e-6:
            start = path[0] if len(path) else getattr(problem, "start", None)
            why, fix = why_no_plan(problem, result.rejections, start=start)
            raise PlanningError(f"{self.name}: found no feasible plan: {why}; {fix}"
                                f"{watched.note()}")
        if watched.stopped_at is not None:
            result.info["stopped_early_at"] = watched.stopped_at
        result.metrics = problem.evaluate(result.path)
        return result

    def _plan(self, problem, stop, rng) -> PlanResult:  # pragma: no cover - abstract
        raise NotImplementedError


#: Legs a plan may lose from its end when no checked way back is found from there.
MAX_BACK_OFF_LEGS = 8


#: Times a finished path is cut before a turn arc the checks refuse and finished again.
MAX_ARC_REPAIRS = 8


def first_refused_arc(problem, path) -> int | None:
    """The first leg of a finished ``path`` (n, 2) that the checks refuse once the turn arc at
    its start is flown (the check :func:`fly_the_turn_arcs` makes), or None when every leg
    passes."""
    path = np.asarray(path, dtype=float).reshape(-1, 2)
    if len(path) < 3:
        return None
    d = np.diff(path, axis=0)
    along = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))[:-1]])
    codes = problem.constraints.leg_codes(path[:-1], path[1:], incoming_headings(path),
                                          along_m=along, arcs=True, record=False)
    bad = np.flatnonzero(codes != 0)
    return int(bad[0]) if bad.size else None


def fly_the_turn_arcs(problem, result) -> None:
    """Check ``result``'s finished path with the turn arcs the vehicle flies at its corners (the
    search leaves them out, :mod:`auvmission.motion.constraints`); where one is refused, cut the
    path before that leg and finish it again (at the recovery point, when there is one). The
    cuts are counted in ``result.info["cut_at_turn_arcs"]``."""
    cons = problem.constraints
    kinds = list(result.leg_kinds or [])
    cuts = 0
    for attempt in range(MAX_ARC_REPAIRS + 1):
        path = np.asarray(result.path, dtype=float).reshape(-1, 2)
        if len(path) < 3:
            break
        d = np.diff(path, axis=0)
        along = np.concatenate([[0.0], np.cumsum(np.hypot(d[:, 0], d[:, 1]))[:-1]])
        # a check of the finished path, not of the search: not recorded as the legs it checked
        codes = cons.leg_codes(path[:-1], path[1:], incoming_headings(path), along_m=along,
                               arcs=True, record=False)
        bad = np.flatnonzero(codes != 0)
        if bad.size == 0:
            break
        if attempt == MAX_ARC_REPAIRS:
            raise PlanningError(
                f"the plan's turn arcs at its corners fail the vehicle's checks "
                f"({REASONS[int(codes[bad[0]]) - 1]}) after {cuts} cuts; try another start, "
                "a longer budget or a recovery point in gentler terrain")
        cut = int(bad[0])  # the legs before it pass
        result.path = path[:cut + 1]
        if kinds:
            kinds = kinds[:cut]
            result.leg_kinds = kinds
        cuts += 1
        if getattr(problem, "recover", None) is not None and len(result.path) >= 2:
            finish_at_recovery(problem, result)
            kinds = list(result.leg_kinds or [])
    if cuts:
        result.info["cut_at_turn_arcs"] = cuts


def finish_at_recovery(problem, result) -> None:
    """End ``result``'s path at the problem's recovery point: unless it already ends within
    ``recover_radius_m`` of it, append the checked way back (:meth:`Router.way_back`, transit
    legs), dropping the last survey legs when none fits from their end (at most
    :data:`MAX_BACK_OFF_LEGS`). PlanningError when no way back fits the budget."""
    path = np.asarray(result.path, dtype=float)
    kinds = list(result.leg_kinds or ["survey"] * (len(path) - 1))
    goal = problem.recover
    # the validator's own allowance (its recovery_position rule), for a dive as long as the
    # budget: the drift radius never grows past that
    radius = problem.constraints.drift.recovery_allowed_m(
        float(problem.recover_radius_m), float(problem.budget_m),
        float(problem.vehicle.waypoint_tolerance_m))
    if np.hypot(*(path[-1] - goal)) <= radius + 1e-9:
        result.leg_kinds = kinds
        return
    for drop in range(0, min(MAX_BACK_OFF_LEGS, len(path) - 2) + 1):
        keep = path[:len(path) - drop]
        cost = float(np.hypot(*np.diff(keep, axis=0).T).sum())
        h = float(np.arctan2(*(keep[-1] - keep[-2]))) if len(keep) >= 2 else None
        back = problem.router.way_back(keep[-1], heading=h, along=cost,
                                       budget_left=problem.budget_m - cost)
        if back is not None:
            result.path = np.vstack([keep, back])
            result.leg_kinds = kinds[:len(keep) - 1] + ["transit"] * len(back)
            result.info["way_back_m"] = float(np.hypot(*np.diff(np.vstack([keep[-1:], back]),
                                                              axis=0).T).sum())
            result.info["legs_dropped_for_the_way_back"] = drop
            return
    raise PlanningError(
        f"no checked way back to the recovery point fits the {problem.budget_m:g} m budget "
        f"from the end of the plan; raise --budget, move --recover nearer, or widen the area")


def _single_thread_blas():
    """Planners multiply small matrices thousands of times; a multi-threaded BLAS spends more
    on waking its threads than on the work (measured: 26 ms instead of 0.3 ms for a 21 x 6 by
    6 x 10 000 product on a busy 2-core machine), so planning runs BLAS on one thread."""
    return threadpool_limits(limits=1, user_api="blas")


def why_no_plan(problem, rejections, start=None) -> tuple[str, str]:
    """``(what refused the plan, what to try)`` for a search that found none: the site
    itself (:func:`blocked_site`), else the constraint that refused most legs, in words with
    its numbers and the rejection counts, and the change that would let it pass (never
    "rejections: none": a search that counted none refused every candidate before checking a
    leg). ``start``: where the search started (default the problem's launch)."""
    blocked = blocked_site(problem)
    if blocked is not None:
        why, _, fix = blocked.partition("; ")
        return why, fix
    recover = getattr(problem, "recover", None) is not None
    budget = float(problem.budget_m)
    if not rejections:
        room = " and back to the recovery point" if recover else ""
        return (f"no candidate reached the leg checks: each was refused before, the "
                f"{budget:g} m budget leaving it no room for the transits from "
                f"the start{room}", "try a longer --budget, another start"
                + (" or a recovery point nearer the survey" if recover else ""))
    top, n = rejections.most_common(1)[0]
    total = sum(rejections.values())
    lead = (f"most legs the checks refused ({n} of {total})" if 2 * n > total
            else f"the most of the legs the checks refused ({n} of {total})")
    counts = f"rejections: {fmt_counts(rejections)}"
    what, fix = _rule_words(problem, top, start)
    return f"{lead} {what} ({counts})", fix


def _rule_words(problem, rule: str, start=None) -> tuple[str, str]:
    """What the legs refused under ``rule`` did, with the numbers, and what to change."""
    v, cons = problem.vehicle, problem.constraints
    budget = float(problem.budget_m)
    recover = getattr(problem, "recover", None)
    if start is None:
        start = getattr(problem, "start", None)
    if rule == "recovery_position" and recover is not None:
        goal = np.asarray(recover, dtype=float).reshape(2)
        if start is None:
            return ("left no way back to the recovery point within the "
                    f"{budget:g} m budget"), "raise --budget or move --recover nearer"
        start = np.asarray(start, dtype=float).reshape(2)
        line = float(np.hypot(*(goal - start)))
        way = grid_way_m(problem, start)
        way = max(way, line) if math.isfinite(way) else line
        need = search_budget_m(problem, way)
        return (f"left no way back to the recovery point {distance_text(line)} away within the "
                f"{budget:g} m budget (about {way:.0f} m by the checked way, and the search "
                "keeps a tenth of it in hand for the turns)",
                f"raise --budget to at least ~{need} m or move --recover nearer")
    if rule == "outside_operating_area":
        # most paths leave the raster: a longer budget cannot help
        return ("left the survey area or the raster",
                "try a shorter budget (most paths leave the raster) or another start, or give "
                "a larger --area")
    if rule == "inside_no_go_zone":
        zones = [z.name for z in getattr(cons.field, "zones", ()) or ()][:3]
        named = (" (" + ", ".join(repr(z) for z in zones) + ")") if zones else ""
        return (f"came within {cons.zone_margin_m:g} m and the position uncertainty of a no-go "
                f"zone's buffer{named}",
                "try another start, smaller zones or a lower --avoid-buffer (most legs near a "
                "zone)")
    if rule == "seafloor_unknown":
        return ("ran over land or nodata",
                "try a launch farther from the shore or the raster's holes, or a shorter "
                "--expansion")
    if rule == "shallower_than_operating":
        need = float(v.survey_altitude_m) + float(v.min_operating_depth_m)
        return (f"crossed seafloor shallower than the {need:g} m the vehicle needs (survey "
                f"altitude {float(v.survey_altitude_m):g} m plus minimum operating depth "
                f"{float(v.min_operating_depth_m):g} m)",
                "try a launch in deeper water, a shorter --expansion or a vehicle profile that "
                "flies shallower")
    if rule == "depth_beyond_rating":
        return (f"crossed seafloor deeper than the {float(cons.max_seafloor_depth_m):g} m the "
                f"vehicle's {float(v.max_depth_m):g} m rating allows at its survey altitude",
                "try a launch in shallower water or a vehicle rated deeper")
    if rule in ("rise_too_steep", "descent_too_steep"):
        up = rule == "rise_too_steep"
        pct = float(v.max_rise_pct if up else v.max_descent_pct)
        held = 100.0 * float(cons.max_rise if up else cons.max_descent)
        return (f"{'climbed' if up else 'dived'} more steeply than the vehicle's {pct:g} % "
                f"(plans hold {held:.3g} %)",
                "try a launch in gentler terrain, a shorter --expansion or a vehicle with "
                "looser incline limits")
    if rule == "turn":
        return ("needed sharper turns than the vehicle flies within its "
                f"{float(v.waypoint_tolerance_m):g} m waypoint tolerance",
                "try a longer --expansion or a vehicle that turns tighter")
    if rule == "leg_too_long":
        return (f"were longer than the vehicle's {float(cons.max_leg_length_m):g} m longest leg",
                "try a shorter --expansion")
    if rule == "unsafe_within_drift":
        far = float(cons.radius(budget))
        return (f"came within the navigation-drift radius (up to {far:.3g} m at the budget's "
                "end) of unsafe seafloor, a zone or the area's edge",
                "try a shorter --budget (the drift grows with the distance flown), another "
                "start or a vehicle with less drift")
    return (f"were refused as {reason_text(rule)}",
            "try another start, a longer budget or a vehicle with looser limits")


def _objective(result) -> float:
    """What the restarts are ranked by: the problem's objective (M_K, centre-weighted and with
    the features collected before, see :meth:`SurveyProblem.objective_of`)."""
    m = result.metrics
    return m.get("objective", m["m_k"])


def plan_multistart(planner: Planner, problem, stop: Termination, seed: int = 0,
                    restarts: int = 3, progress=None) -> PlanResult:
    """Run ``restarts`` independent plans (seeds derived from ``seed``) and keep the best by M_K
    (lower is better), as the paper does with three starts.

    What refuses every plan at once is said before the first start
    (:func:`~auvmission.planners.feasibility.precheck`). When the first start finds no plan
    (a PlanningError) the others are not run, as they face the same site, and the error says
    so; a later start that finds none leaves the best of those that did
    (``info["failed_restarts"]``)."""
    if restarts < 1:
        raise InputError("--restarts must be at least 1")
    if restarts > MAX_RESTARTS:
        raise InputError(f"--restarts {restarts}: at most {MAX_RESTARTS} (the starts run one "
                         "after another; the paper keeps the best of 3)")
    # every start's limits are checked before the first one runs (and its seeds are drawn)
    planner.bounded(problem, stop.split(restarts))
    precheck(problem, planner.reach_from_launch_m(problem))
    seeds = np.random.SeedSequence(seed).spawn(restarts)
    best = None
    total = Counter()
    all_mk = []
    sub = stop.split(restarts)
    t0 = time.perf_counter()
    failed = 0
    for i, ss in enumerate(seeds):
        s = int(ss.generate_state(1)[0])
        try:
            res = planner.plan(problem, Termination(sub.max_iterations, sub.time_limit_s),
                               seed=s)
        except PlanningError as exc:
            if best is None:
                if restarts > 1:
                    left = restarts - 1
                    raise type(exc)(f"{exc} (the other {left} restart"
                                    f"{'s were' if left > 1 else ' was'} not run: "
                                    f"{'they face' if left > 1 else 'it faces'} the same "
                                    "site)") from None
                raise
            failed += 1
            if progress is not None:
                progress(i + 1, restarts)
            continue
        total.update(res.rejections)
        all_mk.append(res.metrics.get("m_k"))
        if best is None or _objective(res) < _objective(best):
            best = res
        if progress is not None:
            progress(i + 1, restarts)
    best.rejections = total
    best.info["restarts"] = restarts
    if failed:
        best.info["failed_restarts"] = failed
    best.info["restart_m_k"] = all_mk
    best.timing["wall_s"] = time.perf_counter() - t0
    return best
