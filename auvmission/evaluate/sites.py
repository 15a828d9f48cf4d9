"""Several sites in one evaluation: every planner on every site at every budget, all the tasks on
one scheduler (:func:`~.runner.evaluate_sites`), written as one ``results.json`` and one
``results.md`` with the tables of each site and budget."""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass, field
from pathlib import Path

from .. import __version__
from ..core.io import jsonable
from .results import EvaluationResult, check_folder, write_results
from .runner import evaluate_sites

#: Files :meth:`SitesResult.save` writes.
OUTPUTS = ("results.json", "results.md")


def site_name(info: dict, index: int) -> str:
    return Path(info.get("bathymetry") or f"site {index + 1}").name


@dataclass
class SitesResult:
    sites: list  # per site: {"name", "bathymetry", "bathymetry_sha256"}
    budgets: list
    planners: list
    results: dict  # (site index, budget) -> EvaluationResult
    errors: dict  # (site index, budget) -> why it was not evaluated
    wall_s: float = 0.0
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.timezone.utc)
                         .replace(microsecond=0).isoformat())

    @property
    def failures(self) -> list:
        out = []
        for (i, b), res in sorted(self.results.items()):
            out += [dict(f, site=self.sites[i]["name"], budget_m=b) for f in res.failures]
        return out

    def to_markdown(self) -> str:
        names = ", ".join(s["name"] for s in self.sites)
        lines = [f"# Feature-space exploration: {len(self.sites)} sites, "
                 f"{len(self.budgets)} budget(s)", "",
                 f"Sites: {names}; budgets (m): {', '.join(f'{b:g}' for b in self.budgets)}. "
                 f"One section per site and budget, each with its held-out and in-sample tables; "
                 f"the overview gives the held-out M_K / L_B (lower is better).", ""]
        lines += ["## Overview: held-out M_K / L_B", "",
                  "| site | budget (m) | " + " | ".join(self.planners) + " |",
                  "|---|---:|" + "|".join("---:" for _ in self.planners) + "|"]
        for (i, b), res in sorted(self.results.items()):
            s = res.summary()
            cells = []
            for n in self.planners:
                st = (s[n].get("held_out") or {}).get("m_k_ratio") or {}
                cells.append("n/a" if st.get("mean") is None
                             else f"{st['mean']:.3f} ± {st['std']:.3f}")
            lines.append(f"| {self.sites[i]['name']} | {b:g} | " + " | ".join(cells) + " |")
        lines.append("")
        for (i, b), res in sorted(self.results.items()):
            for ln in res.to_markdown().splitlines():
                lines.append("#" + ln if ln.startswith("#") else ln)
            lines.append("")
        if self.errors:
            lines += ["## Not evaluated", ""]
            lines += [f"- {self.sites[i]['name']} at {b:g} m: {e}"
                      for (i, b), e in sorted(self.errors.items())]
            lines.append("")
        return "\n".join(lines).rstrip() + "\n"

    def to_dict(self) -> dict:
        return jsonable({
            "kind": "auvmission-sites-evaluation", "auvmission_version": __version__,
            "created": self.created, "wall_s": self.wall_s, "sites": self.sites,
            "budgets": self.budgets, "planners": self.planners, "failures": self.failures,
            "evaluations": [dict(site=i, budget_m=b, **res.to_dict())
                            for (i, b), res in sorted(self.results.items())],
            "errors": [{"site": i, "budget_m": b, "error": e}
                       for (i, b), e in sorted(self.errors.items())],
        })

    @classmethod
    def from_dict(cls, d: dict) -> "SitesResult":
        results = {(e["site"], float(e["budget_m"])): EvaluationResult.from_dict(e)
                   for e in d["evaluations"]}
        errors = {(e["site"], float(e["budget_m"])): e["error"] for e in d.get("errors") or []}
        return cls(sites=d["sites"], budgets=d["budgets"], planners=d["planners"],
                   results=results, errors=errors, wall_s=d.get("wall_s", 0.0),
                   created=d.get("created", ""))

    def save(self, folder, overwrite: bool = False) -> list:
        folder = Path(folder)
        outputs = [folder / n for n in OUTPUTS]
        check_folder(folder, outputs, overwrite)
        write_results(folder, self.to_dict(), self.to_markdown(), overwrite)
        return outputs


def evaluate_site_list(sites, planners, budgets, **kwargs) -> SitesResult:
    """:func:`~.runner.evaluate_sites` as a :class:`SitesResult` (budgets sorted)."""
    budgets = sorted({float(b) for b in budgets})
    results, errors = evaluate_sites(sites, planners, budgets, **kwargs)
    infos = {}
    for (i, _b), res in results.items():
        infos.setdefault(i, res.problem_info)
    site_list = []
    for i, s in enumerate(sites):
        info = infos.get(i) or {"bathymetry": getattr(s, "bathy", None)}
        site_list.append({"name": site_name(info, i), "bathymetry": info.get("bathymetry"),
                          "bathymetry_sha256": info.get("bathymetry_sha256")})
    planners = next(iter(results.values())).planners if results else list(planners)
    wall = max((r.wall_s for r in results.values()), default=0.0)
    return SitesResult(sites=site_list, budgets=budgets, planners=planners, results=results,
                       errors=errors, wall_s=wall)

