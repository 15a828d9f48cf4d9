"""The paper's distance-budget study: the evaluation at several budgets, and M_K and
M_C plotted against the budget. Features, feature space, constraints and the held-out fits are
computed once and shared by every budget."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from .. import plot
from ..core.errors import InputError
from ..core.io import atomic_write, jsonable
from .baselines import EQUIVALENCE_FIGURE, plot_equivalence
from .records import BASELINE
from .results import HELD_OUT_ROWS, TABLE_ROWS, check_folder, markdown_table
from .runner import (
    PAPER_BUDGETS,
    ProblemSpec,
    check_planners,
    evaluate_sites,
    machine_info,
)


def budget_dir(b) -> str:
    return f"budget_{b:g}m"


@dataclass
class BudgetSweepResult:
    budgets: list
    results: dict  # budget (float) -> EvaluationResult
    errors: dict  # budget (float) -> error text (the problem could not be built)
    planners: list
    #: a :class:`~.baselines.BaselineStudy` (``evaluate --baseline``), or None
    baseline_study: object = field(default=None, repr=False, compare=False)

    def _cell(self, budget, name, key, held_out):
        res = self.results.get(budget)
        if res is None:
            return None
        s = res.summary().get(name, {})
        return (s.get("held_out") or {}).get(key) if held_out else s.get(key)

    def stats(self) -> dict:
        """name -> {"m_k": [(mean, std) | None per budget], "m_c": [...]} for the figure: the
        held-out numbers where they were computed, else the in-sample ones."""
        names = list(self.planners) + [BASELINE]
        out = {n: {"m_k": [], "m_c": []} for n in names}
        for b in self.budgets:
            res = self.results.get(b)
            held = bool(res is not None and res.held_out_settings)
            for n in names:
                for k in ("m_k", "m_c"):
                    st = self._cell(b, n, k, held)
                    out[n][k].append(None if not st or st.get("mean") is None
                                     else (st["mean"], st["std"]))
        return out

    def to_markdown(self) -> str:
        names = list(self.planners) + [BASELINE]
        held = any(r.held_out_settings for r in self.results.values())
        lines = ["# Budget study", "",
                 "Mean ± standard deviation for each distance budget; "
                 f"{BASELINE}: random transects of the budget's length (n/a where none fits the "
                 "area). Held-out: scored on feature-space fits the planners never saw "
                 "(see each budget's results.md); in-sample: the planner's own feature space. "
                 "Best in bold.", ""]
        tables = []
        if held:
            tables += [(k, HELD_OUT_ROWS[k], True) for k in ("m_k", "m_k_ratio", "m_c")]
        tables += [(k, (f"{TABLE_ROWS[k][0]} (in-sample)",) + TABLE_ROWS[k][1:], False)
                   for k in ("m_k", "m_c")]
        for key, (label, better, dec), ho in tables:
            cols = {n: {f"{b:g}": self._cell(b, n, key, ho) for b in self.budgets} for n in names}
            rows = {f"{b:g}": (f"{b:g}", better, dec) for b in self.budgets}
            lines += [f"## {label}", ""]
            lines += markdown_table("budget (m)", cols, rows)
            lines.append("")
        if self.errors:
            lines += ["## Budgets not evaluated", ""]
            lines += [f"- {b:g} m: {e}" for b, e in self.errors.items()]
            lines.append("")
        if self.baseline_study is not None:
            lines += self.baseline_study.markdown()
        for b in self.budgets:
            res = self.results.get(b)
            if res is not None and res.failures:
                lines.append(f"- {b:g} m: {len(res.failures)} failed run(s), see "
                             f"{budget_dir(b)}/results.md")
        return "\n".join(lines).rstrip() + "\n"

    def to_dict(self) -> dict:
        return jsonable({
            "kind": "auvmission-budget-sweep", "auvmission_version": __version__,
            "budgets": self.budgets, "planners": self.planners,
            "summary": {f"{b:g}": self.results[b].summary() for b in self.budgets
                        if b in self.results},
            "folders": {f"{b:g}": budget_dir(b) for b in self.budgets if b in self.results},
            "errors": {f"{b:g}": e for b, e in self.errors.items()},
            "machine": next(iter(self.results.values())).machine if self.results else
            machine_info(),
            **({"baseline_study": self.baseline_study.to_dict()}
               if self.baseline_study is not None else {}),
        })

    def save(self, folder, overwrite: bool = False, figures=True) -> list:
        """``sweep.json``, ``sweep.md``, ``budget_sweep.png`` and one ``budget_<b>m/`` folder
        per budget (its results and path maps)."""

        folder = Path(folder)
        outputs = [folder / "sweep.json", folder / "sweep.md"]
        if figures:
            outputs.append(folder / "budget_sweep.png")
        check_folder(folder, outputs, overwrite)
        written = []
        for b in self.budgets:
            res = self.results.get(b)
            if res is not None:
                written += res.save(folder / budget_dir(b), overwrite=overwrite,
                                    figures=("paths_depth.png", "paths_clusters.png")
                                    if figures else False)
        with atomic_write(folder / "sweep.json", overwrite=overwrite) as fh:
            json.dump(self.to_dict(), fh, indent=1, allow_nan=False)
            fh.write("\n")
        with atomic_write(folder / "sweep.md", overwrite=overwrite) as fh:
            fh.write(self.to_markdown())
        written += [folder / "sweep.json", folder / "sweep.md"]
        if figures:
            written.append(Path(plot.plot_budget_sweep(self.budgets, self.stats(),
                                                       folder / "budget_sweep.png",
                                                       overwrite=overwrite)))
        if figures and self.baseline_study is not None:
            written.append(Path(plot_equivalence(self.baseline_study,
                                                 folder / EQUIVALENCE_FIGURE,
                                                 overwrite=overwrite)))
        return written


def budget_sweep(spec, planners, budgets=PAPER_BUDGETS, **kwargs) -> BudgetSweepResult:
    """:func:`evaluate` at each budget (the paper's budget study), every budget's tasks on one
    scheduler. ``spec``: a ProblemSpec or a SurveyProblem. A budget whose problem cannot be built
    (e.g. shorter than one expansion) is recorded and skipped; ``kwargs`` go to
    :func:`~.runner.evaluate_sites`."""
    try:
        budgets = sorted({float(b) for b in budgets})
    except (TypeError, ValueError):
        raise InputError(f"budgets {budgets!r}: give distances in metres") from None
    if not budgets or any(not (math.isfinite(b) and b > 0) for b in budgets):
        raise InputError("budgets must be positive distances in metres")
    planners, _ = check_planners(planners, kwargs.get("params"))
    expansion = spec.expansion_m if isinstance(spec, ProblemSpec) else None
    results, errors = evaluate_sites([spec], planners, budgets, expansion_m=expansion, **kwargs)
    return BudgetSweepResult(budgets=budgets, results={b: r for (_, b), r in results.items()},
                             errors={b: e for (_, b), e in errors.items()}, planners=planners)
