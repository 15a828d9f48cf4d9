"""One dive of 2B or two dives of B? (``evaluate --campaign``)

For every planner and run (seed ``seed + run``), from the same launch candidates:

* **one dive of 2B**: a dive of twice the budget is planned from every candidate, and the one
  with the lowest M_K is kept;
* **two dives of B**: a campaign (:func:`auvmission.campaign.plan_campaign`) of two dives of the
  budget, each from the candidate giving the best dive given the earlier one (dive 2 treats dive
  1's features as collected), so the two launches are the best two for the campaign.

Both are scored by held-out M_K and M_C (the union of the two dives' samples for the campaign)
on the same feature-space fits, and by the in-sample ones. Without ``candidates`` the default
set is :func:`default_candidates`: the flyable points nearest the centres of the raster's four
quadrants.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..campaign import plan_campaign
from ..core.errors import PlanningError
from ..featurespace.heldout import held_out_fits, summarise
from ..core.io import atomic_write, jsonable
from ..featurespace.metrics import m_c, m_k
from .results import check_folder

#: Rows of the comparison table: (key, label, digits).
ROWS = (("m_k_held_out", "M_K held-out", 3), ("m_c_held_out", "M_C held-out", 3),
        ("m_k", "M_K in-sample", 3), ("m_c", "M_C in-sample", 3), ("length_m", "D (m)", 1))
ARMS = (("one", "one dive of 2B"), ("two", "two dives of B"))
OUTPUTS = ("campaign.json", "campaign.md")


def default_candidates(problem) -> np.ndarray:
    """The flyable points nearest the centres of the raster's four quadrants (duplicates and
    quadrants with none dropped)."""
    x0, y0, x1, y1 = problem.bathymetry.bounds
    out = []
    for fx in (0.25, 0.75):
        for fy in (0.25, 0.75):
            q = problem.nearest_flyable(np.array([x0 + fx * (x1 - x0), y0 + fy * (y1 - y0)]))
            if q is not None and not any(np.allclose(q, p) for p in out):
                out.append(np.asarray(q, dtype=float))
    if not out:
        raise PlanningError("no flyable launch point near the raster's quadrant centres; give "
                            "--launch-candidates")
    return np.asarray(out)


def _scores(problem, fits, z, length_m):
    held = summarise(fits.score_features(z))
    sp = problem.space
    z_w = sp.transform(z)
    return {"m_k_held_out": held["m_k"], "m_c_held_out": held["m_c"],
            "m_k": m_k(z_w, sp.centres_w_), "m_c": m_c(sp.labels(z), sp.n_clusters_),
            "length_m": float(length_m)}


@dataclass
class CampaignComparison:
    """Per planner, per run: the scores of one dive of 2B and of two dives of B."""

    budget_m: float
    candidates: list
    runs: dict = field(default_factory=dict)  # planner -> [{"seed", "one": {...}, "two": {...}}]
    settings: dict = field(default_factory=dict)

    def stats(self, planner, arm, key):
        v = np.asarray([r[arm][key] for r in self.runs[planner]], dtype=float)
        return float(v.mean()), (float(v.std(ddof=1)) if v.size > 1 else 0.0)

    def to_markdown(self) -> str:
        b = self.budget_m
        lines = [f"One dive of 2B = {2 * b:g} m against two dives of B = {b:g} m from the best "
                 f"launch points of {len(self.candidates)} candidates (mean ± std over "
                 f"{max(len(v) for v in self.runs.values())} runs)", ""]
        head = "| metric | " + " | ".join(f"{p}: {label}" for p in self.runs
                                          for _, label in ARMS) + " |"
        lines += [head, "|---|" + "---:|" * (len(self.runs) * len(ARMS))]
        for key, label, digits in ROWS:
            cells = []
            for p in self.runs:
                for arm, _ in ARMS:
                    m, s = self.stats(p, arm, key)
                    cells.append(f"{m:.{digits}f} ± {s:.{digits}f}")
            lines.append(f"| {label} | " + " | ".join(cells) + " |")
        return "\n".join(lines) + "\n"

    def to_json(self) -> dict:
        summary = {p: {arm: {key: dict(zip(("mean", "std"), self.stats(p, arm, key)))
                             for key, _, _ in ROWS} for arm, _ in ARMS} for p in self.runs}
        return jsonable({"budget_m": self.budget_m, "candidates": self.candidates,
                         "settings": self.settings, "summary": summary, "runs": self.runs})

    def save(self, folder, overwrite: bool = False) -> list:
        folder = Path(folder)
        check_folder(folder, [folder / n for n in OUTPUTS], overwrite)
        with atomic_write(folder / "campaign.json", overwrite) as fh:
            fh.write(json.dumps(self.to_json(), indent=1) + "\n")
        with atomic_write(folder / "campaign.md", overwrite) as fh:
            fh.write(self.to_markdown())
        return [folder / n for n in OUTPUTS]


def compare_one_and_two_dives(problem, planners, runs: int = 10, candidates=None, recover=None,
                              iterations=None, time_limit=None, restarts: int = 3, seed: int = 0,
                              params=None, n_fits: int = 5, n_centres: int = 10,
                              progress=None) -> CampaignComparison:
    """Score one dive of 2B against two dives of B (``problem.budget_m``) for each planner
    over ``runs`` seeds (module notes). ``candidates``: (n, 2) launch points (default
    :func:`default_candidates`); ``recover``: None, a point or ``"launch"``; ``params``:
    planner name -> its parameters; ``progress``: called with a line of text per run."""
    cands = default_candidates(problem) if candidates is None else \
        np.asarray(candidates, dtype=float).reshape(-1, 2)
    b = float(problem.budget_m)
    long = dataclasses.replace(problem, budget_m=2 * b, expansion_m=None, constraints=None,
                               router=None)
    fits = held_out_fits(problem, seed=seed, n_fits=n_fits, n_centres=n_centres)
    out = CampaignComparison(budget_m=b, candidates=cands.tolist(), settings={
        "runs": runs, "iterations": iterations, "time_limit_s": time_limit,
        "restarts": restarts, "seed": seed, "held_out": fits.settings(),
        "expansion_m": {"B": float(problem.expansion_m), "2B": float(long.expansion_m)}})
    for name in planners:
        out.runs[name] = []
        kw = dict(planner=name, iterations=iterations, time_limit=time_limit,
                  restarts=restarts, params=(params or {}).get(name), recover=recover,
                  candidates=cands)
        for r in range(int(runs)):
            s = seed + r
            if progress is not None:
                progress(f"{name}: run {r + 1}/{runs}")
            one = plan_campaign(long, 1, seed=s, **kw)
            two = plan_campaign(problem, 2, seed=s, **kw)
            d = one.dives[0]
            rec = {"seed": s,
                   "one": {**_scores(problem, fits, d.features, d.result.length_m),
                           "launch_candidates": [d.candidate + 1]},
                   "two": {**_scores(problem, fits, two.collected_after(2),
                                     sum(x.result.length_m for x in two.dives)),
                           "launch_candidates": [x.candidate + 1 for x in two.dives]}}
            out.runs[name].append(rec)
    return out
