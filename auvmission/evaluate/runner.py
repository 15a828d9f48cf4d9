"""Running an evaluation: every planner ``runs`` times against the random-transect baseline L_B,
as in the paper's Tables 1 and 2.

Each planner run (itself ``restarts`` starts, best by M_K) and the baseline are one
:class:`Task`; tasks go to a process pool (the problem pickled once per worker) and one that
fails is recorded with its seed and error while the others go on. Then every path is scored on
the held-out feature-space fits (:class:`auvmission.heldout.HeldOutFits`), fitted once in this
process.

Seeds: run ``i`` of every planner uses the same seed, ``SeedSequence(seed, spawn_key=(0, i))``,
so planners are compared on common random numbers and adding a planner changes no other
planner's result; the transects use ``SeedSequence(seed, spawn_key=(1,))``; the held-out fits
derive theirs from ``seed`` and never use the planners' feature-space seed.
"""

from __future__ import annotations

import dataclasses
import os
import pickle
import platform
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..errors import AuvMissionError, InputError
from ..heldout import DEFAULT_K, DEFAULT_K_SWEEP, MIN_FITS, HeldOutFits, held_out_fits
from ..io import jsonable
from ..pipeline import build_problem, run_planner
from ..planners import Termination, default_iterations, get_planner, planner_names
from ..planners.transects import random_transects
from .records import (
    BASELINE,
    METRIC_KEYS,
    BaselineRecord,
    RunRecord,
    TransectRecord,
    path_records,
)
from .results import EvaluationResult

#: The paper's budgets (m).
PAPER_BUDGETS = (1000.0, 2500.0, 5000.0, 10000.0)


def run_seed(seed: int, run: int) -> int:
    """Seed of run ``run`` (the same for every planner)."""
    return int(np.random.SeedSequence(int(seed), spawn_key=(0, int(run))).generate_state(1)[0])


def transect_seed(seed: int) -> int:
    return int(np.random.SeedSequence(int(seed), spawn_key=(1,)).generate_state(1)[0])


# ---------------------------------------------------------------------------------------------
# Problems
# ---------------------------------------------------------------------------------------------

@dataclass
class ProblemSpec:
    """What :func:`auvmission.pipeline.build_problem` needs: paths and options, no arrays."""

    bathy: str
    vehicle: str = "sparus2"
    budget_m: float = 2500.0
    features: str | None = "geometric"
    habitat: str | None = None
    area: object = None
    values: str = "auto"
    crs: str | None = None
    start: tuple | None = None
    start_latlon: tuple | None = None
    expansion_m: float | None = None
    seed: int = 0
    launch: str | None = None
    recover: str | None = None
    recover_radius_m: float | None = None
    avoid: list | None = None
    avoid_buffer_m: float | None = None

    def build(self, **override):

        kw = dataclasses.asdict(self)
        kw.update(override)
        bathy = kw.pop("bathy")
        return build_problem(bathy, kw.pop("vehicle"), kw.pop("budget_m"), **kw)


def as_problem(problem_or_spec):
    if isinstance(problem_or_spec, ProblemSpec):
        return problem_or_spec.build()
    if not hasattr(problem_or_spec, "evaluate") or not hasattr(problem_or_spec, "budget_m"):
        raise InputError("evaluate needs a SurveyProblem or a ProblemSpec")
    return problem_or_spec


def with_budget(problem, budget_m, expansion_m=None):
    """The same problem with another budget (features, space and constraints shared)."""
    return dataclasses.replace(problem, budget_m=float(budget_m), expansion_m=expansion_m,
                               constraints=problem.constraints)


def problem_info(problem) -> dict:
    b = problem.bathymetry
    f = problem.features
    info = {
        "bathymetry": getattr(b, "source", None), "bathymetry_sha256": getattr(b, "sha256", None),
        "shape": list(b.shape), "cell_size_m": float(b.cell_size),
        "crs": b.crs.to_string() if hasattr(b.crs, "to_string") else str(b.crs),
        "budget_m": float(problem.budget_m), "expansion_m": float(problem.expansion_m),
        "vehicle": getattr(problem.vehicle, "name", None),
        "features": getattr(f, "kind", None), "feature_names": list(getattr(f, "names", [])),
        "n_clusters": int(problem.space.n_clusters_),
        "n_centres": int(len(problem.space.centres_w_)),
        "space_seed": int(problem.space.random_state),
        "habitat": problem.habitat is not None,
        "start": None if problem.start is None else [float(v) for v in problem.start],
        "warnings": list(getattr(problem, "warnings", [])),
    }
    if problem.habitat is not None:
        h = np.asarray(problem.habitat)
        info["n_habitat_classes"] = int(np.unique(h[h >= 0]).size)
    return info


def machine_info(jobs: int | None = None) -> dict:
    import sklearn

    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"platform": platform.platform(), "machine": platform.machine(), "cpu": cpu,
            "cpu_count": os.cpu_count(), "jobs": jobs, "python": platform.python_version(),
            "numpy": np.__version__, "scikit_learn": sklearn.__version__,
            "auvmission": __version__}


# ---------------------------------------------------------------------------------------------
# Tasks
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Task:
    """One unit of work: a planner run (``planner`` set) or the baseline (``planner`` L_B)."""

    planner: str
    seed: int
    run: int | None = None
    iterations: int | None = None
    time_limit: float | None = None
    restarts: int = 1
    params: tuple = ()  # (key, value) pairs, so the task is hashable and picklable
    n_transects: int = 0

    @property
    def is_baseline(self) -> bool:
        return self.planner == BASELINE


def error_text(exc) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__


def run_task(task: Task, problem):
    """Run one task; never raises (a failure is recorded in the returned record)."""
    t0 = time.perf_counter()
    if task.is_baseline:
        return _baseline(task, problem, t0)

    rec = RunRecord(planner=task.planner, run=task.run, seed=task.seed,
                    params=dict(task.params), iterations_limit=task.iterations,
                    time_limit_s=task.time_limit, restarts=task.restarts)
    try:
        result, _plan = run_planner(problem, task.planner, iterations=task.iterations,
                                    time_limit=task.time_limit, restarts=task.restarts,
                                    seed=task.seed, params=dict(task.params), progress=None)
        metrics = {k: result.metrics.get(k) for k in METRIC_KEYS}
        rec.wall_s = time.perf_counter() - t0
        metrics["time_s"] = rec.wall_s
        rec.ok, rec.status, rec.metrics = True, str(result.status), jsonable(metrics)
        rec.iterations = int(result.iterations)
        rec.restart_m_k = jsonable(result.info.get("restart_m_k"))
        rec.waypoints = jsonable(np.round(np.asarray(result.path, dtype=float), 3))
    except Exception as exc:  # noqa: BLE001 - a failed run is reported, the others go on
        rec.error = error_text(exc)
        rec.traceback = traceback.format_exc(limit=6)[-2000:]
        rec.wall_s = time.perf_counter() - t0
    return rec


def _baseline(task: Task, problem, t0):

    rec = BaselineRecord(seed=task.seed, n_requested=task.n_transects)
    try:
        for wp in random_transects(problem, task.n_transects, seed=task.seed):
            m = problem.evaluate(wp)
            rec.transects.append(TransectRecord(
                metrics=jsonable({k: m.get(k) for k in METRIC_KEYS}),
                waypoints=jsonable(np.round(np.asarray(wp, dtype=float), 3))))
        rec.ok = True
    except Exception as exc:  # noqa: BLE001 - reported in the results
        rec.error = error_text(exc)
        rec.traceback = traceback.format_exc(limit=6)[-2000:]
    rec.wall_s = time.perf_counter() - t0
    return rec


def lost(task: Task, exc):
    """The record of a task whose worker process died."""
    err = f"the worker process failed ({error_text(exc)})"
    if task.is_baseline:
        return BaselineRecord(seed=task.seed, n_requested=task.n_transects, error=err)
    return RunRecord(planner=task.planner, run=task.run, seed=task.seed,
                     params=dict(task.params), error=err)


# ---------------------------------------------------------------------------------------------
# Execution (a local process pool)
# ---------------------------------------------------------------------------------------------

_WORKER_PROBLEM = None


def _init_worker(payload):
    """Process-pool initializer: unpickle the problem once per worker, one BLAS thread each."""
    global _WORKER_PROBLEM
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
    _WORKER_PROBLEM = pickle.loads(payload)


def _worker_task(task):
    return run_task(task, _WORKER_PROBLEM)


def _mp_context():
    """``fork`` where the platform has it (workers start at once and need no importable
    ``__main__``), else ``spawn``."""
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")


def execute(problem, tasks, jobs, progress, desc="evaluating") -> list:
    """Every task's record, in completion order (``jobs`` worker processes; 1 = this one)."""
    from tqdm.auto import tqdm

    results = []
    failed = 0
    bar = tqdm(total=len(tasks), desc=desc, unit="run", disable=not progress, leave=False)

    def done(rec):
        nonlocal failed
        results.append(rec)
        failed += 0 if rec.ok else 1
        bar.update(1)
        if failed:
            bar.set_postfix(failed=failed)

    try:
        payload = None
        if jobs > 1:
            try:
                payload = pickle.dumps(problem, protocol=pickle.HIGHEST_PROTOCOL)
            except Exception:  # noqa: BLE001 - an unpicklable problem runs in this process
                payload = None
        if payload is None:
            for task in tasks:
                done(run_task(task, problem))
            return results
        with ProcessPoolExecutor(max_workers=jobs, mp_context=_mp_context(),
                                 initializer=_init_worker, initargs=(payload,)) as pool:
            futures = {pool.submit(_worker_task, t): t for t in tasks}
            for fut in as_completed(futures):
                try:
                    rec = fut.result()
                except Exception as exc:  # noqa: BLE001 - a worker died; report this run
                    rec = lost(futures[fut], exc)
                done(rec)
        return results
    finally:
        bar.close()


# ---------------------------------------------------------------------------------------------
# The evaluation
# ---------------------------------------------------------------------------------------------

def check_planners(planners, params):

    if isinstance(planners, str):
        planners = [p.strip() for p in planners.split(",") if p.strip()]
    planners = list(dict.fromkeys(planners))
    if not planners:
        raise InputError("give at least one planner (e.g. --planners rrt,mcts)")
    names = planner_names()
    for p in planners:
        if p not in names:
            raise InputError(f"unknown planner {p!r}; choose from {', '.join(names)}")
    params = dict(params or {})
    unknown = set(params) - set(planners)
    if unknown:
        raise InputError(f"parameters given for planner(s) not evaluated: "
                         f"{', '.join(sorted(unknown))}")
    for p in planners:
        get_planner(p, **(params.get(p) or {}))  # unknown parameters fail here, not in a run
    return planners, {p: dict(params.get(p) or {}) for p in planners}


def score_held_out(fits: HeldOutFits, problem, records) -> None:
    """Score every record's path on the held-out fits (in place)."""
    for r in records:
        try:
            r.held_out = jsonable(fits.score(r.path, problem.features, problem.sample_spacing_m))
        except AuvMissionError:
            r.held_out = None


def evaluate(problem, planners, runs: int = 10, iterations: int | None = None,
             time_limit: float | None = None, restarts: int = 3, n_transects: int = 100,
             seed: int = 0, jobs: int | None = None, progress=True,
             params: dict | None = None, held_out=True, n_fits: int = MIN_FITS,
             eval_centres: int = DEFAULT_K, k_sweep=DEFAULT_K_SWEEP) -> EvaluationResult:
    """Run every planner ``runs`` times and draw ``n_transects`` random transects (L_B).

    ``problem``: a SurveyProblem or a :class:`ProblemSpec` (built here). ``iterations`` /
    ``time_limit``: per start / per run; when neither is given each planner gets its default
    iterations (its declared ``default_iterations``). ``params``: planner name -> parameters.
    ``jobs``: worker processes (default ``os.cpu_count()``; 1 runs everything in this process).
    ``held_out``: True (fit ``n_fits`` held-out spaces with ``eval_centres`` k-means centres and
    the ``k_sweep``), a fitted :class:`~auvmission.heldout.HeldOutFits` (shared, e.g. by the
    budgets of a sweep) or False (in-sample metrics only).
    """

    t_start = time.perf_counter()
    runs = int(runs)
    if runs < 1:
        raise InputError("--runs must be at least 1")
    if int(n_transects) < 1:
        raise InputError("--transects must be at least 1")
    if int(restarts) < 1:
        raise InputError("--restarts must be at least 1")
    if iterations is not None or time_limit is not None:
        Termination(iterations, time_limit)  # validates the limits
    planners, params = check_planners(planners, params)
    if held_out is True:  # check the settings before any work
        HeldOutFits(n_fits=n_fits, n_centres=eval_centres, k_sweep=tuple(k_sweep))
    problem = as_problem(problem)
    jobs = (os.cpu_count() or 1) if jobs is None else int(jobs)
    if jobs < 1:
        raise InputError("--jobs must be at least 1")

    tasks = [Task(planner=BASELINE, seed=transect_seed(seed), n_transects=int(n_transects))]
    for r in range(runs):
        for name in planners:
            it = iterations if (iterations is not None or time_limit is not None) \
                else default_iterations(name)
            tasks.append(Task(planner=name, seed=run_seed(seed, r), run=r, iterations=it,
                              time_limit=time_limit, restarts=int(restarts),
                              params=tuple(sorted(params[name].items()))))
    records = execute(problem, tasks, min(jobs, len(tasks)), progress)
    baseline = next(r for r in records if r.planner == BASELINE)
    run_recs = [r for r in records if r.planner != BASELINE]
    order = {n: i for i, n in enumerate(planners)}
    run_recs.sort(key=lambda r: (order[r.planner], r.run))
    settings = {"planners": planners, "runs": runs, "iterations": iterations,
                "time_limit_s": time_limit, "restarts": int(restarts),
                "n_transects": int(n_transects), "seed": int(seed), "params": params,
                "run_seeds": [run_seed(seed, r) for r in range(runs)],
                "transect_seed": transect_seed(seed), "held_out": None}
    if held_out is not False and held_out is not None:
        fits = held_out if isinstance(held_out, HeldOutFits) else held_out_fits(
            problem, seed=seed, n_fits=n_fits, n_centres=eval_centres, k_sweep=k_sweep)
        score_held_out(fits, problem, path_records(run_recs, baseline))
        settings["held_out"] = fits.settings()
    return EvaluationResult(planners=planners, runs=run_recs, baseline=baseline,
                            settings=jsonable(settings), problem_info=jsonable(problem_info(problem)),
                            machine=machine_info(jobs), wall_s=time.perf_counter() - t_start,
                            problem=problem)
