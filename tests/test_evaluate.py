"""``auvmission.evaluate``: planners x runs against L_B on a small synthetic site, real planners."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from matplotlib.image import imread

from auvmission import evaluate as ev
from auvmission.core.errors import InputError, OutputExistsError
from auvmission.pipeline import build_problem
from auvmission.planners import base
from auvmission.terrain.synthetic import make_site

BUDGET_M = 400.0
PLANNERS = ["rrt", "mcts"]


def _rrt_class():
    return type(base.get_planner("rrt"))


@pytest.fixture(scope="module")
def problem():
    site = make_site(rows=100, cols=100, seed=0)
    return build_problem(site.bathymetry, "sparus2", BUDGET_M, habitat=site.habitat, seed=0)


@pytest.fixture(scope="module")
def result(problem):
    return ev.evaluate(problem, PLANNERS, runs=2, iterations=40, restarts=1, n_transects=10,
                       seed=0, jobs=1, progress=False)


@pytest.fixture(scope="module")
def saved(result, tmp_path_factory):
    folder = tmp_path_factory.mktemp("eval") / "results"
    written = result.save(folder, tsne_points=300)
    return folder, written


def parse_table(md: str, after: str | None = "## In-sample") -> dict:
    """The first Markdown table after the line starting with ``after`` (None: the first of the
    text): {row label: {column: (mean, std, bold) | None}}."""
    text = md
    if after is not None:
        text = md[md.index(after):]
    block = []
    for ln in text.splitlines():
        if ln.startswith("|"):
            block.append(ln)
        elif block:
            break
    lines = block
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    cols = header[1:]
    out = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        row = {}
        for col, cell in zip(cols, cells[1:]):
            m = re.fullmatch(r"(\*\*)?(-?[0-9.]+) ± ([0-9.]+)(\*\*)?", cell)
            row[col] = None if m is None else (float(m.group(2)), float(m.group(3)), bool(m.group(1)))
        out[cells[0]] = row
    return out


def test_writes_json_markdown_and_figures(saved):
    folder, written = saved
    names = {p.name for p in written}
    assert {"results.json", "results.md", *ev.FIGURES} <= names
    for fig in ev.FIGURES:
        img = imread(folder / fig)
        assert img.shape[0] > 300 and img.shape[1] > 300
        assert float(np.std(img[..., :3])) > 0.02  # not blank


def test_json_records_every_run(saved, result):
    folder, _ = saved
    d = json.loads((folder / "results.json").read_text())
    assert d["kind"] == "auvmission-evaluation"
    assert d["machine"]["cpu_count"] >= 1 and d["machine"]["platform"]
    assert d["settings"]["planners"] == PLANNERS and d["settings"]["runs"] == 2
    assert len(d["runs"]) == 4 and not d["failures"]
    seeds = {(r["planner"], r["run"]): r["seed"] for r in d["runs"]}
    # Common random numbers: run i has the same seed for every planner; runs differ.
    assert seeds[("rrt", 0)] == seeds[("mcts", 0)] == ev.run_seed(0, 0)
    assert seeds[("rrt", 0)] != seeds[("rrt", 1)]
    for r in d["runs"]:
        assert r["ok"] and r["wall_s"] >= 0 and len(r["waypoints"]) >= 2
        assert set(r["metrics"]) >= {"m_pd", "m_k", "m_c", "m_h", "length_m"}
        assert r["metrics"]["length_m"] <= BUDGET_M + 1e-6
    assert d["baseline"]["ok"] and len(d["baseline"]["transects"]) == 10
    for t in d["baseline"]["transects"]:
        assert t["metrics"]["length_m"] == pytest.approx(BUDGET_M, abs=1e-6)
    # The summary is the runs' mean and sample standard deviation.
    mk = [r["metrics"]["m_k"] for r in d["runs"] if r["planner"] == "rrt"]
    assert d["summary"]["rrt"]["m_k"]["mean"] == pytest.approx(np.mean(mk))
    assert d["summary"]["rrt"]["m_k"]["std"] == pytest.approx(np.std(mk, ddof=1))
    lb = [t["metrics"]["m_c"] for t in d["baseline"]["transects"]]
    assert d["summary"]["L_B"]["m_c"]["mean"] == pytest.approx(np.mean(lb))


def test_markdown_numbers_equal_the_json(saved):
    folder, _ = saved
    d = json.loads((folder / "results.json").read_text())
    table = parse_table((folder / "results.md").read_text())
    assert set(table) == {"M_PD", "M_K", "M_C", "D (m)", "M_H", "M_K / L_B"}
    for key, (label, better, dec) in ev.TABLE_ROWS.items():
        row = table[label]
        assert list(row) == PLANNERS + ["L_B"]
        for col, cell in row.items():
            st = d["summary"][col][key]
            assert cell is not None
            assert cell[0] == pytest.approx(round(st["mean"], dec), abs=10 ** -dec / 2)
            assert cell[1] == pytest.approx(round(st["std"], dec), abs=10 ** -dec / 2)
        bold = [c for c, cell in row.items() if cell[2]]
        means = {c: round(d["summary"][c][key]["mean"], dec) for c in row}
        if better is None:
            assert not bold
        else:
            best = (max if better == "max" else min)(means.values())
            assert bold and all(means[c] == best for c in bold)


def test_reloaded_results_give_the_same_table(saved):
    folder, _ = saved
    again = ev.EvaluationResult.load(folder)
    assert again.to_markdown() == (folder / "results.md").read_text()


def test_no_habitat_no_m_h_row(problem):
    import dataclasses

    prob = dataclasses.replace(problem, habitat=None, constraints=problem.constraints)
    res = ev.evaluate(prob, ["mcts"], runs=1, iterations=10, restarts=1, n_transects=3,
                      jobs=1, progress=False, held_out=False)
    md = res.to_markdown()
    assert "Held-out" not in md  # not computed, not shown
    table = parse_table(md, after=None)
    assert "M_H" not in table and "M_K" in table


def test_failing_run_is_reported_and_the_rest_go_on(problem, monkeypatch):
    rrt = _rrt_class()
    calls = {"n": 0}

    class Flaky(rrt):
        name = "flaky"

        def plan(self, problem, stop, seed=0):
            calls["n"] += 1
            if calls["n"] == 1:
                raise RuntimeError("boom in the first run")
            return super().plan(problem, stop, seed)

    monkeypatch.setitem(base.PLANNERS, "flaky", Flaky)
    res = ev.evaluate(problem, ["flaky", "mcts"], runs=2, iterations=15, restarts=1,
                      n_transects=3, seed=5, jobs=1, progress=False, held_out=False)
    assert len(res.runs) == 4
    fails = res.failures
    assert len(fails) == 1
    assert fails[0]["planner"] == "flaky" and fails[0]["run"] == 0
    assert fails[0]["seed"] == ev.run_seed(5, 0)
    assert "RuntimeError: boom in the first run" in fails[0]["error"]
    s = res.summary()
    assert s["flaky"]["runs_ok"] == 1 and s["flaky"]["m_k"]["n"] == 1
    assert s["mcts"]["runs_ok"] == 2
    md = res.to_markdown()
    assert "Failed runs" in md and str(ev.run_seed(5, 0)) in md and "flaky 1/2" in md
    d = res.to_dict()
    json.dumps(d, allow_nan=False)
    assert d["failures"][0]["error"].startswith("RuntimeError")


def test_baseline_that_does_not_fit_is_reported(problem):
    # No straight 1000 m line fits a 500 m x 500 m site: L_B is n/a, the planners still run.
    long = ev.with_budget(problem, 1000.0)
    res = ev.evaluate(long, ["mcts"], runs=1, iterations=10, restarts=1, n_transects=3,
                      jobs=1, progress=False)
    assert res.runs[0].ok
    assert any(f["planner"] == "L_B" for f in res.failures)
    table = parse_table(res.to_markdown())
    assert table["M_K"]["L_B"] is None and table["M_K"]["mcts"] is not None
    held = parse_table(res.to_markdown(), after="## Held-out")
    assert held["M_K (held-out)"]["mcts"] is not None
    assert held["M_K / L_B (held-out)"]["mcts"] is None  # no transect to divide by


def test_parallel_runs_match_sequential(problem):
    kw = dict(runs=2, iterations=15, restarts=1, n_transects=4, seed=3, progress=False)
    seq = ev.evaluate(problem, ["mcts"], jobs=1, **kw)
    par = ev.evaluate(problem, ["mcts"], jobs=2, **kw)
    assert par.machine["jobs"] == 2
    assert [r.metrics["m_k"] for r in par.runs] == [r.metrics["m_k"] for r in seq.runs]
    assert [r.held_out for r in par.runs] == [r.held_out for r in seq.runs]
    assert par.summary()["L_B"] == seq.summary()["L_B"]


def test_save_refuses_existing_results(saved, result):
    folder, _ = saved
    with pytest.raises(OutputExistsError):
        result.save(folder, figures=False)
    with pytest.raises(OutputExistsError):
        ev.check_results_folder(folder)
    written = result.save(folder, overwrite=True, figures=False)
    assert {p.name for p in written} == {"results.json", "results.md"}


@pytest.mark.parametrize("kw, fragment", [
    ({"planners": ["nope"]}, "unknown planner"),
    ({"planners": []}, "at least one planner"),
    ({"runs": 0}, "--runs"),
    ({"n_transects": 0}, "--transects"),
    ({"params": {"rrt": {"no_such_param": 1}}}, "no parameter"),
    ({"params": {"mcts": {"c_uct": 1.0}}}, "not evaluated"),
    ({"iterations": 0}, "--iterations"),
])
def test_bad_arguments(problem, kw, fragment):
    args = dict(planners=["rrt"], runs=1, iterations=5, n_transects=2, jobs=1, progress=False)
    args.update(kw)
    planners = args.pop("planners")
    with pytest.raises(InputError, match=re.escape(fragment)):
        ev.evaluate(problem, planners, **args)


def test_budget_sweep(problem, tmp_path):
    sweep = ev.budget_sweep(problem, ["mcts"], budgets=[400, 200, 1000], runs=1, iterations=10,
                            restarts=1, n_transects=3, jobs=1, progress=False)
    # one set of held-out fits for every budget
    assert len({json.dumps(r.settings["held_out"]) for r in sweep.results.values()}) == 1
    assert sweep.budgets == [200.0, 400.0, 1000.0]
    st = sweep.stats()
    assert all(v is not None for v in st["mcts"]["m_k"])
    assert st["L_B"]["m_k"][-1] is None  # no 1000 m transect fits the site
    assert sweep.results[200.0].problem_info["budget_m"] == 200.0
    written = sweep.save(tmp_path / "sweep")
    names = {p.name for p in written}
    assert {"sweep.json", "sweep.md", "budget_sweep.png", "paths_depth.png"} <= names
    assert (tmp_path / "sweep" / "budget_200m" / "results.md").exists()
    md = (tmp_path / "sweep" / "sweep.md").read_text()
    d = json.loads((tmp_path / "sweep" / "sweep.json").read_text())
    for mk in (d["summary"]["400"]["mcts"]["m_k"], d["summary"]["400"]["mcts"]["held_out"]["m_k"]):
        assert f"| 400 | **{mk['mean']:.3f} ± {mk['std']:.3f}** |" in md or \
            f"| 400 | {mk['mean']:.3f} ± {mk['std']:.3f} |" in md
    assert imread(tmp_path / "sweep" / "budget_sweep.png").shape[1] > 500


def test_budget_sweep_rejects_bad_budgets(problem):
    with pytest.raises(InputError):
        ev.budget_sweep(problem, ["mcts"], budgets=[0, 100])


def test_held_out_summary_equals_a_hand_computation(saved):
    folder, _ = saved
    d = json.loads((folder / "results.json").read_text())
    h = d["settings"]["held_out"]
    assert h["n_fits"] == 5 and h["n_centres"] == 10 and h["k_sweep"] == [5, 10, 20]
    assert d["problem"]["space_seed"] not in h["seeds"]
    tr = d["baseline"]["transects"]
    lb = np.mean([t["held_out"]["m_k"] for t in tr], axis=0)  # per fit
    for name in PLANNERS:
        runs = [r for r in d["runs"] if r["planner"] == name]
        assert all(len(r["held_out"]["m_k"]) == 5 for r in runs)
        per_run = [np.mean(r["held_out"]["m_k"]) for r in runs]
        s = d["summary"][name]["held_out"]
        assert s["m_k"]["mean"] == pytest.approx(np.mean(per_run))
        ratio = np.mean([r["held_out"]["m_k"] for r in runs], axis=0) / lb
        assert s["m_k_ratio"]["mean"] == pytest.approx(np.mean(ratio))
        assert s["m_k_ratio"]["std"] == pytest.approx(np.std(ratio, ddof=1))
        k5 = np.mean([r["held_out"]["m_k_by_k"]["5"] for r in runs], axis=0) / np.mean(
            [t["held_out"]["m_k_by_k"]["5"] for t in tr], axis=0)
        assert s["m_k_ratio_by_k"]["5"]["mean"] == pytest.approx(np.mean(k5))
    held = parse_table((folder / "results.md").read_text(), after="## Held-out")
    assert set(held) == {"M_K (held-out)", "M_C (held-out)", "M_K / L_B (held-out)"}
    for key, (label, _, dec) in ev.HELD_OUT_ROWS.items():
        for col, cell in held[label].items():
            st = d["summary"][col]["held_out"][key]
            assert cell[0] == pytest.approx(round(st["mean"], dec), abs=10 ** -dec / 2)
    sweep = parse_table((folder / "results.md").read_text(), after="Held-out M_K / L_B at every K")
    assert set(sweep) == {"5", "10", "20"} and list(sweep["5"]) == PLANNERS
