"""Experiments: every planner run several times with different seeds against the random-transect
baseline L_B, as in the paper's Tables 1 and 2, and the paper's distance-budget study.

* :mod:`.runner`: the tasks, the process pool and :func:`evaluate`;
* :mod:`.records`: the typed records of runs, transects and the baseline;
* :mod:`.results`: :class:`EvaluationResult` with its statistics, tables (held-out and
  in-sample) and figures;
* :mod:`.sweep`: :func:`budget_sweep` and :class:`BudgetSweepResult`.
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
from .runner import (
    PAPER_BUDGETS,
    ProblemSpec,
    Task,
    evaluate,
    machine_info,
    run_seed,
    transect_seed,
    with_budget,
)
from .sweep import BudgetSweepResult, budget_sweep

__all__ = [
    "BASELINE", "BaselineRecord", "BudgetSweepResult", "EvaluationResult", "FIGURES",
    "HELD_OUT_ROWS", "PAPER_BUDGETS", "ProblemSpec", "RunRecord", "SUMMARY_KEYS", "TABLE_ROWS",
    "Task", "TransectRecord", "budget_sweep", "check_results_folder", "evaluate",
    "machine_info", "run_seed", "transect_seed", "with_budget",
]
