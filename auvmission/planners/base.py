"""The one planner interface, termination, results and the registry.

Every planner is ``Planner(**params).plan(problem, stop, seed) -> PlanResult``. Planners are
*anytime*: when ``stop`` says so (iterations, wall time, or both) they return the best path found
so far. Constructors only store parameters (scikit-learn style).
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, PlanningError

PLANNERS: dict = {}


def register(cls):
    """Class decorator: make a planner available by its ``name``."""
    PLANNERS[cls.name] = cls
    return cls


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


def _load_builtin():
    # Importing the modules registers their planners.
    import importlib

    for mod in ("transects", "rrt", "mcts", "templates", "cluster_tsp"):
        try:
            importlib.import_module(f"{__package__}.{mod}")
        except ModuleNotFoundError as exc:  # a planner module not present in this build
            if exc.name != f"{__package__}.{mod}":
                raise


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

    def split(self, parts: int) -> "Termination":
        """The share of this termination one of ``parts`` restarts gets."""
        return Termination(
            max_iterations=self.max_iterations,
            time_limit_s=None if self.time_limit_s is None else self.time_limit_s / parts,
        )


@dataclass
class PlanResult:
    path: np.ndarray  # (n, 2) projected waypoints, the start first
    status: str  # "ok", "time_limit", "iteration_limit", "partial" ...
    iterations: int = 0
    reward: float = 0.0  # the planner's own objective for the returned path
    rewards: list = field(default_factory=list)  # best objective after each improvement
    timing: dict = field(default_factory=dict)
    rejections: Counter = field(default_factory=Counter)
    info: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)

    @property
    def length_m(self) -> float:
        if len(self.path) < 2:
            return 0.0
        return float(np.hypot(*np.diff(self.path, axis=0).T).sum())


class Planner:
    """Base class: subclasses set ``name`` and implement ``_plan``."""

    name = "base"
    #: parameter name -> (default, help) for ``--help`` and the README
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
        self.params = {k: v for k, (v, _) in self.parameters.items()}
        self.params.update(params)

    def plan(self, problem, stop: Termination, seed: int = 0) -> PlanResult:
        stop.start()
        rng = np.random.default_rng(seed)
        with _single_thread_blas():
            result = self._plan(problem, stop, rng)
        result.timing.setdefault("wall_s", stop.elapsed_s)
        if len(result.path) < 2:
            raise PlanningError(
                f"{self.name}: found no feasible plan "
                f"(rejections: {_fmt_counts(result.rejections)}); try another start, a longer "
                "budget or a vehicle with looser limits"
            )
        result.metrics = problem.evaluate(result.path)
        return result

    def _plan(self, problem, stop, rng) -> PlanResult:  # pragma: no cover - abstract
        raise NotImplementedError


def _single_thread_blas():
    """Planners multiply small matrices thousands of times; a multi-threaded BLAS spends more
    on waking its threads than on the work (measured: 26 ms instead of 0.3 ms for a 21 x 6 by
    6 x 10 000 product on a busy 2-core machine), so planning runs BLAS on one thread."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def _fmt_counts(counter) -> str:
    if not counter:
        return "none"
    return ", ".join(f"{k} {v}" for k, v in counter.most_common())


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
        if best is None or res.metrics["m_k"] < best.metrics["m_k"]:
            best = res
        if progress is not None:
            progress(i + 1, restarts)
    best.rejections = total
    best.info["restarts"] = restarts
    best.info["restart_m_k"] = all_mk
    best.timing["wall_s"] = time.perf_counter() - t0
    return best
