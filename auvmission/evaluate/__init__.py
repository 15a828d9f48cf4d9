"""Experiments: every planner run several times with different seeds against the random-transect
baseline L_B, as in the paper's Tables 1 and 2, and the paper's distance-budget study.

* :mod:`.tasks`: the tasks (a planner run or the baseline on one problem), their seeds;
* :mod:`.schedulers`: where the tasks run: a local process pool or a Dask cluster;
* :mod:`.journal`: every finished task's record, written as it arrives (``--resume``);
* :mod:`.runner`: :func:`evaluate` (one site, one budget) and :func:`evaluate_sites`;
* :mod:`.records`: the typed records of runs, transects and the baseline;
* :mod:`.results`: :class:`EvaluationResult` with its statistics, tables (held-out and
  in-sample) and figures;
* :mod:`.sweep`: :func:`budget_sweep` and :class:`BudgetSweepResult`;
* :mod:`.sites`: several sites in one evaluation, :class:`SitesResult`.
"""

from .records import BASELINE, BaselineRecord, RunRecord, TransectRecord
from .results import (
    FIGURES,
    HELD_OUT_ROWS,
    SUMMARY_KEYS,
    TABLE_ROWS,
    EvaluationResult,
    check_results_folder,
)
from .journal import JOURNAL, Journal
from .runner import PAPER_BUDGETS, evaluate, evaluate_sites
from .schedulers import DASK_HINT, check_scheduler, make_scheduler
from .sites import SitesResult, evaluate_site_list
from .sweep import BudgetSweepResult, budget_sweep
from .tasks import ProblemSpec, Task, machine_info, run_seed, transect_seed, with_budget

__all__ = [
    "BASELINE", "BaselineRecord", "BudgetSweepResult", "DASK_HINT", "EvaluationResult",
    "FIGURES", "HELD_OUT_ROWS", "JOURNAL", "Journal", "PAPER_BUDGETS", "ProblemSpec", "RunRecord",
    "SUMMARY_KEYS", "SitesResult", "TABLE_ROWS", "Task", "TransectRecord", "budget_sweep",
    "check_results_folder", "check_scheduler", "evaluate", "evaluate_site_list",
    "evaluate_sites", "machine_info", "make_scheduler", "run_seed", "transect_seed",
    "with_budget",
]
