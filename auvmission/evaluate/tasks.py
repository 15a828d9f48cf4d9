"""The tasks of an evaluation and what one task runs, wherever it runs.

A task is one planner run (itself ``restarts`` starts, best by M_K) or the baseline (the random
transects of L_B) on one problem: one site at one budget. :func:`run_task` never raises: a
failure is recorded in the returned record with its seed and traceback.

Seeds: run ``i`` of every planner uses the same seed, ``SeedSequence(seed, spawn_key=(0, i))``,
so planners are compared on common random numbers and adding a planner, a budget or a site
changes no other task's result; the transects use ``SeedSequence(seed, spawn_key=(1,))``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import platform
import time
import traceback
from dataclasses import dataclass

import numpy as np

from .. import __version__
from ..core.errors import InputError
from ..core.io import jsonable
from ..pipeline import build_problem, run_planner
from ..planners.transects import random_transects
from .records import BASELINE, METRIC_KEYS, BaselineRecord, RunRecord, TransectRecord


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
    band: int | None = None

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


def _mp_context():
    """``fork`` where the platform has it (workers start at once and need no importable
    ``__main__``), else ``spawn``."""
    import multiprocessing as mp

    methods = mp.get_all_start_methods()
    return mp.get_context("fork" if "fork" in methods else "spawn")




def task_key(task: Task) -> dict:
    """The task's definition as JSON-able values (what a resumed sweep matches on)."""
    d = dataclasses.asdict(task)
    d["params"] = [list(p) for p in task.params]
    return jsonable(d)


def problem_fingerprint(problem) -> str:
    """A digest of what a task's result depends on besides the task: the site (its SHA-256,
    grid, features, feature space), the vehicle, the budget and expansion, the start, the
    recovery and the field."""
    fg = problem.field_geometry
    parts = {
        "info": jsonable(problem_info(problem)),
        "recover": None if problem.recover is None else [float(v) for v in problem.recover],
        "recover_radius_m": problem.recover_radius_m,
        "area_cells": None if problem.area_mask is None else int(np.count_nonzero(problem.area_mask)),
        "field": None if fg is None else repr(fg),
        "sample_spacing_m": problem.sample_spacing_m,
    }
    return hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()
