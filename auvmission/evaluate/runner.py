"""Running an evaluation: every planner ``runs`` times against the random-transect baseline L_B,
as in the paper's Tables 1 and 2, on one site at one budget (:func:`evaluate`) or on several
sites and budgets in one go (:func:`evaluate_sites`).

Each planner run and the baseline are one :class:`~.tasks.Task`; every task of every (site,
budget) goes to one scheduler (:mod:`.schedulers`: the local process pool or a Dask cluster, the
problems sent to the workers once) and one that fails is recorded with its seed and error while
the others go on. Finished tasks are written to the journal (:mod:`.journal`) as they arrive, and
a resumed evaluation skips them. Then every path is scored on the held-out feature-space fits
(:class:`auvmission.featurespace.heldout.HeldOutFits`), fitted once per site in this process; the held-out
fits derive their seeds from ``seed`` and never use the planners' feature-space seed.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from ..core.errors import AuvMissionError, InputError
from ..featurespace.heldout import DEFAULT_K, DEFAULT_K_SWEEP, MIN_FITS, HeldOutFits, held_out_fits
from ..core.io import jsonable
from ..planners import Termination, default_iterations, get_planner, planner_names
from .baselines import DEFAULT_SIDE_OVERLAP, baseline_study
from .journal import Journal, entry_key
from .records import BASELINE, path_records
from .results import EvaluationResult
from .schedulers import LocalScheduler, make_scheduler
from .tasks import (
    ProblemSpec,
    Task,
    as_problem,
    error_text,
    lost,
    machine_info,
    problem_fingerprint,
    problem_info,
    run_seed,
    run_task,
    task_key,
    transect_seed,
    with_budget,
)

__all__ = ["PAPER_BUDGETS", "Cell", "Options", "ProblemSpec", "Task", "as_problem",
           "check_planners", "error_text", "evaluate", "evaluate_sites", "execute", "lost",
           "machine_info", "problem_info", "run_cells", "run_seed", "run_task", "transect_seed",
           "with_budget", "attach_baseline"]

#: The paper's budgets (m).
PAPER_BUDGETS = (1000.0, 2500.0, 5000.0, 10000.0)


# ---------------------------------------------------------------------------------------------
# Options and tasks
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


@dataclass
class Options:
    """The settings every (site, budget) of an evaluation shares, checked."""

    planners: list
    params: dict
    runs: int = 10
    iterations: int | None = None
    time_limit: float | None = None
    restarts: int = 3
    n_transects: int = 100
    seed: int = 0

    @classmethod
    def check(cls, planners, runs=10, iterations=None, time_limit=None, restarts=3,
              n_transects=100, seed=0, params=None) -> "Options":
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
        return cls(planners=planners, params=params, runs=runs, iterations=iterations,
                   time_limit=time_limit, restarts=int(restarts), n_transects=int(n_transects),
                   seed=int(seed))

    def tasks(self) -> list:
        """The baseline, then run ``r`` of every planner for each ``r``."""
        tasks = [Task(planner=BASELINE, seed=transect_seed(self.seed), n_transects=self.n_transects)]
        limited = self.iterations is not None or self.time_limit is not None
        for r in range(self.runs):
            for name in self.planners:
                it = self.iterations if limited else default_iterations(name)
                tasks.append(Task(planner=name, seed=run_seed(self.seed, r), run=r, iterations=it,
                                  time_limit=self.time_limit, restarts=self.restarts,
                                  params=tuple(sorted(self.params[name].items()))))
        return tasks

    def settings(self) -> dict:
        return {"planners": self.planners, "runs": self.runs, "iterations": self.iterations,
                "time_limit_s": self.time_limit, "restarts": self.restarts,
                "n_transects": self.n_transects, "seed": self.seed, "params": self.params,
                "run_seeds": [run_seed(self.seed, r) for r in range(self.runs)],
                "transect_seed": transect_seed(self.seed), "held_out": None}


@dataclass
class Cell:
    """One site at one budget: its problem (built here), where the workers find it (``site``:
    the key of the site's problem they were sent; ``budget_m`` None: that problem as it is) and
    its tasks."""

    site: str
    problem: object
    budget_m: float | None
    expansion_m: float | None
    tasks: list
    records: list = field(default_factory=list)

    def keys(self) -> list:
        fp = problem_fingerprint(self.problem)
        return [entry_key(fp, task_key(t)) for t in self.tasks]


def run_cells(shared: dict, cells: list, scheduler=None, progress=True, journal=None,
              desc="evaluating") -> None:
    """Run every task of every cell on ``scheduler`` (an entered scheduler of
    :mod:`.schedulers`; default the local pool), filling each cell's ``records`` (completion
    order). ``shared``: site key -> problem, sent to the workers once. ``journal``: a
    :class:`~.journal.Journal`: its finished tasks are taken as they are, every task that
    finishes here is added to it."""
    from tqdm.auto import tqdm

    scheduler = scheduler or LocalScheduler(1)
    items, where = [], {}
    n = 0
    for c, cell in enumerate(cells):
        keys = cell.keys() if journal is not None else [None] * len(cell.tasks)
        for task, key in zip(cell.tasks, keys):
            rec = journal.finished(key) if journal is not None else None
            if rec is not None:
                cell.records.append(rec)
                continue
            where[n] = (c, key)
            items.append((n, cell.site, cell.budget_m, cell.expansion_m, task))
            n += 1
    total = sum(len(c.tasks) for c in cells)
    bar = tqdm(total=total, initial=total - len(items), desc=desc, unit="task",
               disable=not progress, leave=False)
    failed = 0

    def done(item_id, rec):
        nonlocal failed
        c, key = where[item_id]
        cells[c].records.append(rec)
        if journal is not None:
            journal.add(key, rec)
        failed += 0 if rec.ok else 1
        bar.update(1)
        if failed:
            bar.set_postfix(failed=failed)

    try:
        scheduler.run(shared, items, done)
    finally:
        bar.close()


def execute(problem, tasks, jobs, progress, desc="evaluating", scheduler="local") -> list:
    """Every task's record on one problem, in completion order (``jobs`` worker processes;
    1 = this one)."""
    cell = Cell("site", problem, None, None, list(tasks))
    with make_scheduler(scheduler, jobs) as sch:
        run_cells({"site": problem}, [cell], sch, progress, desc=desc)
    return cell.records


def assemble(cell: Cell, options: Options, fits, machine: dict, wall_s: float) -> EvaluationResult:
    """The EvaluationResult of a cell whose tasks have run (held-out scores added when
    ``fits``)."""
    records = cell.records
    problem = cell.problem
    baseline = next(r for r in records if r.planner == BASELINE)
    run_recs = [r for r in records if r.planner != BASELINE]
    order = {n: i for i, n in enumerate(options.planners)}
    run_recs.sort(key=lambda r: (order[r.planner], r.run))
    settings = options.settings()
    if fits is not None:
        score_held_out(fits, problem, path_records(run_recs, baseline))
        settings["held_out"] = fits.settings()
    return EvaluationResult(planners=list(options.planners), runs=run_recs, baseline=baseline,
                            settings=jsonable(settings),
                            problem_info=jsonable(problem_info(problem)), machine=machine,
                            wall_s=wall_s, problem=problem)


def _machine(scheduler) -> dict:
    info = scheduler.info()
    m = machine_info(info["jobs"])
    m["scheduler"] = info["scheduler"]
    return m


# ---------------------------------------------------------------------------------------------
# The evaluations
# ---------------------------------------------------------------------------------------------

def evaluate(problem, planners, runs: int = 10, iterations: int | None = None,
             time_limit: float | None = None, restarts: int = 3, n_transects: int = 100,
             seed: int = 0, jobs: int | None = None, progress=True,
             params: dict | None = None, held_out=True, n_fits: int = MIN_FITS,
             eval_centres: int = DEFAULT_K, k_sweep=DEFAULT_K_SWEEP, scheduler="local",
             journal: Journal | None = None) -> EvaluationResult:
    """Run every planner ``runs`` times and draw ``n_transects`` random transects (L_B).

    ``problem``: a SurveyProblem or a :class:`ProblemSpec` (built here). ``iterations`` /
    ``time_limit``: per start / per run; when neither is given each planner gets its default
    iterations (its declared ``default_iterations``). ``params``: planner name -> parameters.
    ``jobs``: worker processes (default ``os.cpu_count()``; 1 runs everything in this process).
    ``scheduler``: ``"local"`` (a process pool), ``"dask"`` (a Dask LocalCluster of ``jobs``
    processes) or a Dask scheduler's address. ``held_out``: True (fit ``n_fits`` held-out spaces
    with ``eval_centres`` k-means centres and the ``k_sweep``), a fitted
    :class:`~auvmission.featurespace.heldout.HeldOutFits` (shared, e.g. by the budgets of a sweep) or False
    (in-sample metrics only). ``journal``: record finished tasks there, skip those it holds.
    """

    t_start = time.perf_counter()
    options = Options.check(planners, runs, iterations, time_limit, restarts, n_transects, seed,
                            params)
    if held_out is True:  # check the settings before any work
        HeldOutFits(n_fits=n_fits, n_centres=eval_centres, k_sweep=tuple(k_sweep))
    with make_scheduler(scheduler, jobs) as sch:  # Dask workers start while the problem is built
        problem = as_problem(problem)
        cell = Cell("site", problem, None, None, options.tasks())
        run_cells({"site": problem}, [cell], sch, progress, journal)
        machine = _machine(sch)
    fits = None
    if held_out is not False and held_out is not None:
        fits = held_out if isinstance(held_out, HeldOutFits) else held_out_fits(
            problem, seed=seed, n_fits=n_fits, n_centres=eval_centres, k_sweep=k_sweep)
    return assemble(cell, options, fits, machine, time.perf_counter() - t_start)


def evaluate_sites(sites, planners, budgets, expansion_m=None, runs: int = 10,
                   iterations: int | None = None, time_limit: float | None = None,
                   restarts: int = 3, n_transects: int = 100, seed: int = 0,
                   jobs: int | None = None, progress=True, params: dict | None = None,
                   held_out=True, n_fits: int = MIN_FITS, eval_centres: int = DEFAULT_K,
                   k_sweep=DEFAULT_K_SWEEP, scheduler="local", journal: Journal | None = None):
    """Every planner ``runs`` times with L_B on every site at every budget, all the tasks on one
    scheduler. ``sites``: SurveyProblems (or ProblemSpecs, built at the largest budget); each
    budget's problem is :func:`with_budget` of its site's (``expansion_m``: None, the default per
    budget). The held-out fits (``held_out`` True) are fitted once per site and shared by its
    budgets. Returns ``(results, errors)``: ``{(site index, budget): EvaluationResult}`` and
    ``{(site index, budget): why it could not be evaluated}``."""

    t_start = time.perf_counter()
    options = Options.check(planners, runs, iterations, time_limit, restarts, n_transects, seed,
                            params)
    if held_out is True:
        HeldOutFits(n_fits=n_fits, n_centres=eval_centres, k_sweep=tuple(k_sweep))
    budgets = [float(b) for b in budgets]
    with make_scheduler(scheduler, jobs) as sch:  # Dask workers start while problems are built
        problems = [s.build(budget_m=max(budgets)) if isinstance(s, ProblemSpec)
                    else as_problem(s) for s in sites]
        shared = {f"site{i}": p for i, p in enumerate(problems)}
        cells, errors = {}, {}
        for i, base in enumerate(problems):
            for b in budgets:
                try:
                    prob = with_budget(base, b, expansion_m)
                except AuvMissionError as exc:
                    errors[(i, b)] = str(exc)
                    continue
                cells[(i, b)] = Cell(f"site{i}", prob, b, expansion_m, options.tasks())
        run_cells(shared, list(cells.values()), sch, progress, journal)
        machine = _machine(sch)
    results = {}
    for i, base in enumerate(problems):
        fits = None
        if held_out is not False and held_out is not None:
            fits = held_out if isinstance(held_out, HeldOutFits) else held_out_fits(
                base, seed=seed, n_fits=n_fits, n_centres=eval_centres, k_sweep=k_sweep)
        for b in budgets:
            if (i, b) in cells:
                results[(i, b)] = assemble(cells[(i, b)], options, fits, machine,
                                           time.perf_counter() - t_start)
    return results, errors


def attach_baseline(result, problem, fits, kind: str = "lawnmower", line_spacing=None,
                    overlap=None, seed: int = 0):
    """Score the baseline ``kind`` (:mod:`.baselines`) against an evaluation's planners on the
    same held-out ``fits`` and attach it to ``result`` (an EvaluationResult, or a
    BudgetSweepResult and each of its budgets' results), whose tables, JSON and figures then
    carry it. ``problem``: the site's problem (at the largest budget). Returns the study."""
    if fits is None:
        raise InputError("a baseline is scored on the planners' held-out fits: evaluate with "
                         "held-out metrics")
    per_budget = result.results if hasattr(result, "results") else \
        {float(result.problem_info["budget_m"]): result}
    study = baseline_study(problem, per_budget, fits, kind, line_spacing=line_spacing,
                           overlap=DEFAULT_SIDE_OVERLAP if overlap is None else overlap,
                           seed=seed)
    result.baseline_study = study
    for r in per_budget.values():
        r.baseline_study = study
    return study
