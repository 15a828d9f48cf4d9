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
* **Rejections** are counted by the problem's :class:`~auvmission.constraints.Constraints`; the
  base class reports those counted during the run (``PlanResult.rejections``).
"""

from __future__ import annotations

import enum
import importlib
import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import InputError, PlanningError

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


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:g}"
    return str(v)


def register(cls):
    """Class decorator: make a planner available by its ``name``."""
    PLANNERS[cls.name] = cls
    return cls


def _load_builtin():
    # Importing the modules registers their planners.
    for mod in ("transects", "rrt", "mcts", "templates", "cluster_tsp"):
        importlib.import_module(f"{__package__}.{mod}")


def get_planner(name: str, **params) -> "Planner":
    _load_builtin()
    if name not in PLANNERS:
        raise InputError(f"unknown planner {name!r}; choose one of {', '.join(sorted(PLANNERS))}")
    return PLANNERS[name](**params)


def planner_names() -> list:
    _load_builtin()
    return sorted(PLANNERS)


def default_iterations(name: str) -> int:
    """The iterations per start a planner runs when neither iterations nor a time limit is
    given (each planner declares its own: the paper's 10 000, 1000 candidate templates)."""
    _load_builtin()
    if name not in PLANNERS:
        raise InputError(f"unknown planner {name!r}; choose one of {', '.join(sorted(PLANNERS))}")
    return int(PLANNERS[name].default_iterations)


def describe_parameters(name: str | None = None) -> str:
    """Every planner's (or one planner's) declared parameters, one per line, for ``--help``."""
    _load_builtin()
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
    _t0: float = field(default=0.0, repr=False)

    def __post_init__(self):
        if self.max_iterations is None and self.time_limit_s is None:
            raise InputError("a planner needs an iteration limit, a time limit, or both")
        if self.max_iterations is not None and self.max_iterations < 1:
            raise InputError("--iterations must be at least 1")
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

    def plan(self, problem, stop: Termination, seed: int = 0) -> PlanResult:
        stop.start()
        rng = np.random.default_rng(seed)
        with problem.constraints.tally() as rejections, _single_thread_blas():
            result = self._plan(problem, stop, rng)
            if getattr(problem, "recover", None) is not None and len(result.path) >= 2:
                finish_at_recovery(problem, result)
        result.rejections = rejections
        result.timing.setdefault("wall_s", stop.elapsed_s)
        if len(result.path) < 2:
            raise PlanningError(
                f"{self.name}: found no feasible plan "
                f"(rejections: {fmt_counts(result.rejections)}); try another start, a longer "
                "budget or a vehicle with looser limits"
            )
        result.metrics = problem.evaluate(result.path)
        return result

    def _plan(self, problem, stop, rng) -> PlanResult:  # pragma: no cover - abstract
        raise NotImplementedError


#: Legs a plan may lose from its end when no checked way back is found from there.
MAX_BACK_OFF_LEGS = 8


def finish_at_recovery(problem, result) -> None:
    """End ``result``'s path at the problem's recovery point: unless it already ends within
    ``recover_radius_m`` of it, append the checked way back (:meth:`Router.way_back`, transit
    legs), dropping the last survey legs when none fits from their end (at most
    :data:`MAX_BACK_OFF_LEGS`). PlanningError when no way back fits the budget."""
    path = np.asarray(result.path, dtype=float)
    kinds = list(result.leg_kinds or ["survey"] * (len(path) - 1))
    goal, radius = problem.recover, float(problem.recover_radius_m)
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


def fmt_counts(counter) -> str:
    if not counter:
        return "none"
    return ", ".join(f"{k} {v}" for k, v in counter.most_common())


def _objective(result) -> float:
    """What the restarts are ranked by: the problem's objective (M_K, centre-weighted and with
    the features collected before, see :meth:`SurveyProblem.objective_of`)."""
    m = result.metrics
    return m.get("objective", m["m_k"])


def plan_multistart(planner: Planner, problem, stop: Termination, seed: int = 0,
                    restarts: int = 3, progress=None) -> PlanResult:
    """Run ``restarts`` independent plans (seeds derived from ``seed``) and keep the best by M_K
    (lower is better), as the paper does with three starts."""
    if restarts < 1:
        raise InputError("--restarts must be at least 1")
    seeds = np.random.SeedSequence(seed).spawn(restarts)
    best = None
    total = Counter()
    all_mk = []
    sub = stop.split(restarts)
    t0 = time.perf_counter()
    for i, ss in enumerate(seeds):
        s = int(ss.generate_state(1)[0])
        res = planner.plan(problem, Termination(sub.max_iterations, sub.time_limit_s), seed=s)
        total.update(res.rejections)
        all_mk.append(res.metrics.get("m_k"))
        if best is None or _objective(res) < _objective(best):
            best = res
        if progress is not None:
            progress(i + 1, restarts)
    best.rejections = total
    best.info["restarts"] = restarts
    best.info["restart_m_k"] = all_mk
    best.timing["wall_s"] = time.perf_counter() - t0
    return best
