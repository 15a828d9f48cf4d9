"""The result of an evaluation: its records, their statistics, the tables and the figures.

Two sets of numbers, kept apart on purpose:

* **held-out** (the numbers to quote): every path scored on independent feature-space fits the
  planners never saw (:mod:`auvmission.featurespace.heldout`). M_K and M_C: mean +- standard deviation over
  the runs (a run's value is its mean over the fits). M_K / L_B: per fit, the planner's mean M_K
  over the runs divided by the transects' mean M_K on the same fit; mean +- standard deviation
  over the fits (how much the yardstick itself moves). The K sweep gives the same ratio at every
  K of the sweep, so a planner tuned to one K shows.
* **in-sample**: the paper's table (M_PD, M_K, M_C, D, M_H) in the planner's own feature space:
  the k-means centres and mixture its completion, scoring and restarts optimised against.

Standard deviations are sample standard deviations (``ddof=1``; 0 for a single value).
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from .. import plot
from ..core.errors import InputError, OutputExistsError
from ..core.io import atomic_write, jsonable
from .baselines import EQUIVALENCE_FIGURE, plot_equivalence
from .records import BASELINE, BaselineRecord, RunRecord

#: Metrics of the in-sample table: key -> (row label, better: "max" | "min" | None, decimals).
TABLE_ROWS = {
    "m_pd": ("M_PD", "max", 3),
    "m_k": ("M_K", "min", 3),
    "m_c": ("M_C", "max", 3),
    "length_m": ("D (m)", None, 1),
    "m_h": ("M_H", "max", 3),
}
#: Rows of the held-out table: key -> (row label, better, decimals).
HELD_OUT_ROWS = {
    "m_k": ("M_K (held-out)", "min", 3),
    "m_c": ("M_C (held-out)", "max", 3),
    "m_k_ratio": ("M_K / L_B (held-out)", "min", 3),
}
#: Every metric summarised in the JSON.
SUMMARY_KEYS = ("m_pd", "m_sd", "m_k", "m_c", "m_h", "length_m", "n_samples", "time_s")
#: Figures written by :meth:`EvaluationResult.save`.
FIGURES = ("paths_depth.png", "paths_clusters.png", "feature_distance.png", "tsne.png")


# ---------------------------------------------------------------------------------------------
# Statistics and tables
# ---------------------------------------------------------------------------------------------

def stats(values) -> dict:
    """``{"mean", "std", "n"}`` of the finite values (``None`` entries skipped)."""
    v = np.array([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "std": None, "n": 0}
    std = float(np.std(v, ddof=1)) if v.size > 1 else 0.0
    return {"mean": float(np.mean(v)), "std": std, "n": int(v.size)}


def fmt_cell(st, decimals, bold):
    if st is None or st.get("mean") is None:
        return "n/a"
    text = f"{st['mean']:.{decimals}f} ± {st['std']:.{decimals}f}"
    return f"**{text}**" if bold else text


def markdown_table(first: str, columns: dict, rows: dict) -> list:
    """Markdown lines: ``columns`` name -> {key: stats}, ``rows`` key -> (label, better,
    decimals); the best rounded mean of each row in bold."""
    names = list(columns)
    lines = [f"| {first} | " + " | ".join(names) + " |",
             "|---|" + "|".join("---:" for _ in names) + "|"]
    for key, (label, better, dec) in rows.items():
        cells = {n: columns[n].get(key) for n in names}
        means = {n: round(s["mean"], dec) for n, s in cells.items()
                 if s is not None and s.get("mean") is not None}
        best = None
        if better and len(means) > 1:
            best = max(means.values()) if better == "max" else min(means.values())
        row = [fmt_cell(cells[n], dec, best is not None and means.get(n) == best) for n in names]
        lines.append(f"| {label} | " + " | ".join(row) + " |")
    return lines


def _fit_means(records, key, k=None):
    """(n_fits,) mean over ``records`` of each fit's held-out value (None when none scored)."""
    rows = []
    for r in records:
        h = r.held_out
        if not h:
            continue
        rows.append(h["m_k_by_k"][str(k)] if k is not None else h[key])
    if not rows:
        return None
    return np.asarray(rows, dtype=float).mean(axis=0)


def _ratio_stats(num, den) -> dict:
    if num is None or den is None:
        return {"mean": None, "std": None, "n": 0}
    with np.errstate(divide="ignore", invalid="ignore"):
        # a baseline of 0 (a flat site, where every path scores alike) has no ratio: skipped
        return stats(num / den)


# ---------------------------------------------------------------------------------------------
# The result
# ---------------------------------------------------------------------------------------------

@dataclass
class EvaluationResult:
    planners: list
    runs: list  # RunRecord, one per planner run
    baseline: BaselineRecord
    settings: dict
    problem_info: dict
    machine: dict
    wall_s: float = 0.0
    created: str = field(default_factory=lambda: _dt.datetime.now(_dt.timezone.utc)
                         .replace(microsecond=0).isoformat())
    problem: object = field(default=None, repr=False, compare=False)  # not saved
    #: a :class:`~.baselines.BaselineStudy` (``evaluate --baseline``), or None
    baseline_study: object = field(default=None, repr=False, compare=False)

    # ----------------------------------------------------------------- summaries
    @property
    def has_habitat(self) -> bool:
        return bool(self.problem_info.get("habitat"))

    @property
    def held_out_settings(self) -> dict | None:
        return self.settings.get("held_out")

    @property
    def failures(self) -> list:
        out = [{"planner": r.planner, "run": r.run, "seed": r.seed, "error": r.error}
               for r in self.runs if not r.ok]
        if not self.baseline.ok:
            out.append({"planner": BASELINE, "run": None, "seed": self.baseline.seed,
                        "error": self.baseline.error})
        return out

    def ok_runs(self, planner: str) -> list:
        return [r for r in self.runs if r.planner == planner and r.ok]

    def summary(self) -> dict:
        """name -> {metric: {mean, std, n}, ..., "held_out": {...}} for every planner and L_B."""
        out = {}
        tr = self.baseline.transects
        lb_fits = _fit_means(tr, "m_k")
        ks = (self.held_out_settings or {}).get("k_sweep") or []
        lb_by_k = {k: _fit_means(tr, None, k) for k in ks}
        lb_mk = stats([t.metrics.get("m_k") for t in tr])["mean"]
        for name in self.planners:
            runs = self.ok_runs(name)
            s = {k: stats([r.metrics.get(k) for r in runs]) for k in SUMMARY_KEYS}
            s["runs_ok"] = len(runs)
            s["runs"] = len([r for r in self.runs if r.planner == name])
            mk = s["m_k"]["mean"]
            s["m_k_ratio"] = (None if mk is None or not lb_mk else mk / lb_mk)
            s["held_out"] = self._held_out(runs, lb_fits, lb_by_k)
            out[name] = s
        s = {k: stats([t.metrics.get(k) for t in tr]) for k in SUMMARY_KEYS if k != "time_s"}
        s["runs_ok"] = len(tr)
        s["runs"] = int(self.baseline.n_requested or 0)
        s["m_k_ratio"] = 1.0 if lb_mk else None
        s["held_out"] = self._held_out(tr, lb_fits, lb_by_k)
        out[BASELINE] = s
        return out

    @staticmethod
    def _held_out(records, lb_fits, lb_by_k) -> dict | None:
        scored = [r for r in records if r.held_out]
        if not scored:
            return None
        return {
            "m_k": stats([np.mean(r.held_out["m_k"]) for r in scored]),
            "m_c": stats([np.mean(r.held_out["m_c"]) for r in scored]),
            "m_k_ratio": _ratio_stats(_fit_means(scored, "m_k"), lb_fits),
            "m_k_ratio_by_k": {str(k): _ratio_stats(_fit_means(scored, None, k), lb)
                               for k, lb in lb_by_k.items()},
            "n_fits": len(scored[0].held_out["m_k"]),
        }

    def table_rows(self) -> dict:
        rows = {k: TABLE_ROWS[k] for k in ("m_pd", "m_k", "m_c", "length_m")}
        if self.has_habitat:
            rows["m_h"] = TABLE_ROWS["m_h"]
        return rows

    def held_out_columns(self, s=None) -> dict:
        """name -> {m_k, m_c, m_k_ratio} stats of the held-out table (empty where none)."""
        s = self.summary() if s is None else s
        return {n: {k: (s[n].get("held_out") or {}).get(k) for k in HELD_OUT_ROWS} for n in s}

    def to_markdown(self) -> str:
        s = self.summary()
        p = self.problem_info
        h = self.held_out_settings
        site = Path(p.get("bathymetry") or "site").name
        lines = [
            f"# Feature-space exploration: {site}, budget {p['budget_m']:g} m, "
            f"{p.get('vehicle') or 'vehicle'}",
            "",
            f"{self.settings['runs']} run(s) per planner (each the best of "
            f"{self.settings['restarts']} start(s) by M_K); {BASELINE}: {s[BASELINE]['runs_ok']} "
            f"random straight transects of the budget's length. Features: {p.get('features')} "
            f"({len(p.get('feature_names') or [])} bands). Best in bold: M_PD, M_C"
            + (", M_H" if self.has_habitat else "") + " higher is better, M_K and M_K / L_B "
            "lower is better; D is the path length.",
            "",
        ]
        for w in p.get("warnings") or []:
            lines += [f"Warning: {w}.", ""]
        if h:
            lines += [
                "## Held-out feature spaces",
                "",
                f"Every path scored on {h['n_fits']} feature-space fits the planners never saw "
                f"(their own seeds, so their own whitening sample, pool, {h['n_centres']} k-means "
                f"centres and {p.get('n_clusters')}-component mixture). M_K, M_C: mean ± std over "
                "the runs, each run's value the mean over the fits; M_K / L_B: the planner's mean "
                "over the transects' mean on each fit, mean ± std over the fits.",
                "",
            ]
            lines += markdown_table("metric", self.held_out_columns(s), HELD_OUT_ROWS)
            ks = h.get("k_sweep") or []
            if ks:
                cols = {n: {str(k): ((s[n].get("held_out") or {}).get("m_k_ratio_by_k") or {})
                            .get(str(k)) for k in ks} for n in self.planners}
                lines += ["", f"Held-out M_K / L_B at every K of the sweep (mean ± std over the "
                              f"{h['n_fits']} fits):", ""]
                lines += markdown_table("K", cols, {str(k): (str(k), "min", 3) for k in ks})
            lines += ["", "## In-sample (the planner's own feature space)", "",
                      f"The {p.get('n_centres')} k-means centres and {p.get('n_clusters')} "
                      "mixture clusters the planners' completion, scoring and restarts optimise "
                      "against; mean ± std over the runs.", ""]
        cols = {n: dict(s[n]) for n in s}
        lines += markdown_table("metric", cols, self.table_rows())
        ratios = " | ".join("n/a" if s[n].get("m_k_ratio") is None else f"{s[n]['m_k_ratio']:.3f}"
                            for n in s)
        lines.append(f"| M_K / L_B | {ratios} |")
        counts = ", ".join(f"{n} {s[n]['runs_ok']}/{s[n]['runs']}" for n in self.planners)
        lines += ["", f"Runs completed: {counts}; {BASELINE} {s[BASELINE]['runs_ok']}/"
                  f"{s[BASELINE]['runs']} transects."]
        lim = []
        if self.settings.get("iterations"):
            lim.append(f"{self.settings['iterations']} iterations per start")
        if self.settings.get("time_limit_s"):
            lim.append(f"{self.settings['time_limit_s']:g} s per run")
        if not lim:
            lim.append("each planner's default iterations")
        m = self.machine
        lines.append(f"Termination: {', '.join(lim)}. Seed {self.settings['seed']}. "
                     f"Ran in {self.wall_s:.0f} s on {m.get('cpu') or m.get('machine')} "
                     f"({m.get('cpu_count')} CPUs, {m.get('jobs')} worker(s)), "
                     f"{m.get('platform')}.")
        if self.baseline_study is not None:
            lines += [""] + self.baseline_study.markdown([float(p["budget_m"])])
        fails = self.failures
        if fails:
            lines += ["", "## Failed runs", ""]
            for f in fails:
                run = "" if f["run"] is None else f" run {f['run']}"
                lines.append(f"- {f['planner']}{run} (seed {f['seed']}): {f['error']}")
        return "\n".join(lines) + "\n"

    def to_dict(self) -> dict:
        return jsonable({
            "kind": "auvmission-evaluation",
            "auvmission_version": __version__,
            "created": self.created,
            "wall_s": self.wall_s,
            "settings": self.settings,
            "problem": self.problem_info,
            "machine": self.machine,
            "std_ddof": 1,
            "summary": self.summary(),
            "failures": self.failures,
            "runs": [r.to_dict() for r in self.runs],
            "baseline": self.baseline.to_dict(),
            **({"baseline_study": self.baseline_study.to_dict()}
               if self.baseline_study is not None else {}),
        })

    @classmethod
    def from_dict(cls, d: dict) -> "EvaluationResult":
        return cls(planners=list(d["settings"]["planners"]),
                   runs=[RunRecord.from_dict(r) for r in d["runs"]],
                   baseline=BaselineRecord.from_dict(d["baseline"]), settings=d["settings"],
                   problem_info=d["problem"], machine=d["machine"], wall_s=d.get("wall_s", 0.0),
                   created=d.get("created", ""))

    @classmethod
    def load(cls, folder) -> "EvaluationResult":
        p = Path(folder)
        p = p / "results.json" if p.is_dir() else p
        try:
            return cls.from_dict(json.loads(p.read_text()))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise InputError(f"{p}: not an evaluation results file ({text})") from None

    # ----------------------------------------------------------------- figures
    def example_paths(self) -> dict:
        """One path per planner (its run with the lowest held-out M_K, else in-sample M_K) and
        the random transect whose M_K is closest to the L_B mean."""

        def mk(r):
            return float(np.mean(r.held_out["m_k"])) if r.held_out else r.metrics["m_k"]

        out = {}
        for name in self.planners:
            runs = [r for r in self.ok_runs(name) if r.waypoints]
            if runs:
                best = min(runs, key=mk)
                out[f"{name} (run {best.run})"] = best.path
        tr = self.baseline.transects
        if tr:
            mean = np.mean([mk(t) for t in tr])
            t = min(tr, key=lambda t: abs(mk(t) - mean))
            out["random transect"] = t.path
        return out

    def write_figures(self, folder, overwrite=False, which=FIGURES,
                      tsne_points: int | None = None) -> list:

        if self.problem is None:
            raise InputError("figures need the problem the evaluation ran on (not saved in "
                             "results.json)")
        folder = Path(folder)
        pr = self.problem
        paths = self.example_paths()
        written = []
        if not paths:
            return written
        site = Path(self.problem_info.get("bathymetry") or "site").name
        budget = self.problem_info["budget_m"]
        if "paths_depth.png" in which:
            written.append(plot.plot_paths(
                pr.bathymetry, paths, folder / "paths_depth.png", background="depth",
                overwrite=overwrite, title=f"{site}: example paths, budget {budget:g} m"))
        if "paths_clusters.png" in which:
            clusters = pr.space.cluster_raster(pr.features)
            written.append(plot.plot_paths(
                pr.bathymetry, paths, folder / "paths_clusters.png", background="clusters",
                clusters=clusters, n_clusters=pr.space.n_clusters_, overwrite=overwrite,
                title=f"{site}: example paths over the feature-space clusters"))
        if "feature_distance.png" in which:
            written.append(plot.plot_feature_distance_grid(
                pr, paths, folder / "feature_distance.png", overwrite=overwrite,
                title=f"{site}: feature distance of every cell to each path's features"))
        if "tsne.png" in which:
            feats = {n: plot.path_features_w(pr.features, pr.space, xy, pr.sample_spacing_m)
                     for n, xy in paths.items()}
            kw = {} if tsne_points is None else {"n_pool": int(tsne_points)}
            written.append(plot.plot_tsne(pr.space, feats, folder / "tsne.png",
                                          overwrite=overwrite, **kw))
        return [Path(w) for w in written]

    def save(self, folder, overwrite: bool = False, figures=True,
             tsne_points: int | None = None) -> list:
        """Write ``results.json``, ``results.md`` and (``figures``: True, False or a list of
        names from :data:`FIGURES`) the figures into ``folder`` (created when missing)."""
        folder = Path(folder)
        which = FIGURES if figures is True else tuple(figures or ())
        if self.problem is None:
            which = ()
        outputs = [folder / "results.json", folder / "results.md"] + [folder / w for w in which]
        check_folder(folder, outputs, overwrite)
        write_results(folder, self.to_dict(), self.to_markdown(), overwrite)
        written = [folder / "results.json", folder / "results.md"]
        written += self.write_figures(folder, overwrite=overwrite, which=which,
                                      tsne_points=tsne_points)
        if self.baseline_study is not None and figures is True:
            site = Path(self.problem_info.get("bathymetry") or "site").name
            written.append(Path(plot_equivalence(
                self.baseline_study, folder / EQUIVALENCE_FIGURE, overwrite=overwrite,
                title=f"{site}: held-out M_K against distance flown")))
        return written


def write_results(folder: Path, data: dict, markdown: str, overwrite: bool = False) -> None:
    """``folder/results.json`` (``data``) and ``folder/results.md``, each written atomically."""
    with atomic_write(folder / "results.json", overwrite=overwrite) as fh:
        json.dump(data, fh, indent=1, allow_nan=False)
        fh.write("\n")
    with atomic_write(folder / "results.md", overwrite=overwrite) as fh:
        fh.write(markdown)


def check_results_folder(folder, overwrite: bool = False, sweep: bool = False) -> Path:
    """Refuse, before any work, a results folder that already holds results (unless
    ``overwrite``) or whose parent does not exist."""
    folder = Path(folder)
    names = ["sweep.json", "sweep.md", "budget_sweep.png"] if sweep else \
        ["results.json", "results.md", *FIGURES]
    check_folder(folder, [folder / n for n in names], overwrite, create=False)
    return folder


def check_folder(folder: Path, outputs, overwrite, create=True):
    if folder.exists() and not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder; give a folder for the results")
    if not folder.parent.is_dir():
        raise InputError(f"{folder}: its parent folder {folder.parent} does not exist; create "
                         "it first")
    if not overwrite:
        existing = [p for p in outputs if p.exists()]
        if existing:
            raise OutputExistsError(f"{existing[0]}: already exists; choose another folder or "
                                    "pass --overwrite")
    if create:
        folder.mkdir(exist_ok=True)
