"""``auvmission evaluate`` over several sites, on the Dask scheduler, and resumed."""

from __future__ import annotations

import json
import sys

import pytest

from auvmission.terrain.synthetic import make_site
from cli_helpers import CROP, assert_clean_error, run

FAST = ["--planners", "templates,rrt", "--runs", "2", "--iterations", "15", "--restarts", "1",
        "--transects", "4", "--param", "templates.n_candidates=30", "--eval-fits", "5"]


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """Two small synthetic sites (100 x 100 cells)."""
    folder = tmp_path_factory.mktemp("s")
    return [make_site(rows=100, cols=100, seed=s).save(folder, name=f"small{s}")[0]
            for s in (0, 1)]


def _records(d):
    """Every record of a several-sites results.json without its wall times."""
    out = []
    for e in d["evaluations"]:
        for r in e["runs"] + [e["baseline"]]:
            r = dict(r)
            r.pop("wall_s", None)
            if r.get("metrics"):
                r["metrics"] = {k: v for k, v in r["metrics"].items() if k != "time_s"}
            out.append(((e["site"], e["budget_m"], r["planner"], r.get("run")), r))
    return sorted(out, key=lambda x: str(x[0]))


def test_two_sites_two_budgets_then_resume(small, tmp_path):
    out = tmp_path / "res"
    args = ["evaluate", *small, "--budgets", "300,400", *FAST, "--jobs", "1", "-o", out]
    res = run(*args)
    assert res.exit_code == 0, res.output
    assert sorted(p.name for p in out.iterdir()) == ["results.json", "results.md", "tasks.json"]
    d = json.loads((out / "results.json").read_text())
    assert d["kind"] == "auvmission-sites-evaluation"
    assert [(e["site"], e["budget_m"]) for e in d["evaluations"]] == \
        [(0, 300.0), (0, 400.0), (1, 300.0), (1, 400.0)]
    md = (out / "results.md").read_text()
    assert md.count("### Held-out feature spaces") == 4 and md.count("| M_K (held-out) |") == 4
    assert "| small0_bathy.tif | 300 |" in md and "| small1_bathy.tif | 400 |" in md
    tasks = json.loads((out / "tasks.json").read_text())["tasks"]
    assert len(tasks) == 4 * 5 and all(t["ok"] for t in tasks.values())

    # The same folder again: refused, the way to go on is named.
    assert_clean_error(run(*args), "already exists", "--overwrite")

    # An interrupted run: only some tasks recorded, no results yet. --resume finishes it.
    keep = dict(list(tasks.items())[1::3])
    (out / "tasks.json").write_text(json.dumps({"kind": "auvmission-evaluation-tasks",
                                                "tasks": keep}))
    (out / "results.json").unlink()
    (out / "results.md").unlink()
    assert_clean_error(run(*args), "tasks.json", "--resume")
    again = run(*args, "--resume")
    assert again.exit_code == 0, again.output
    assert f"{len(keep)} task(s) taken from" in again.stderr
    d2 = json.loads((out / "results.json").read_text())
    assert _records(d2) == _records(d)
    assert [e["summary"]["rrt"]["held_out"] for e in d2["evaluations"]] == \
        [e["summary"]["rrt"]["held_out"] for e in d["evaluations"]]


def test_one_site_on_a_dask_local_cluster(small, tmp_path):
    pytest.importorskip("distributed")
    out = tmp_path / "res"
    res = run("evaluate", small[0], "--budget", "400", *FAST, "--scheduler", "dask", "--workers", "2",
              "--no-figures", "-o", out)
    assert res.exit_code == 0, res.output
    d = json.loads((out / "results.json").read_text())
    assert d["kind"] == "auvmission-evaluation"
    assert d["machine"]["scheduler"] == "dask" and d["machine"]["jobs"] == 2
    assert len(d["runs"]) == 4 and all(r["ok"] for r in d["runs"])
    local = run("evaluate", small[0], "--budget", "400", *FAST, "--jobs", "1", "--no-figures",
                "-o", tmp_path / "local")
    assert local.exit_code == 0, local.output
    dl = json.loads((tmp_path / "local" / "results.json").read_text())
    assert [r["waypoints"] for r in dl["runs"]] == [r["waypoints"] for r in d["runs"]]
    assert dl["summary"]["L_B"] == d["summary"]["L_B"]


@pytest.mark.parametrize("spec, fragment", [("cluster9", "--scheduler 'cluster9'"),
                                            ("tcp://127.0.0.1:9", "cannot reach a Dask scheduler")])
def test_bad_scheduler(spec, fragment, tmp_path):
    import contextlib

    quick = contextlib.nullcontext()
    if spec.startswith("tcp"):
        dask = pytest.importorskip("dask")
        pytest.importorskip("distributed")
        quick = dask.config.set({"distributed.comm.timeouts.connect": "2s"})
    with quick:
        res = run("evaluate", CROP, "--budget", "400", *FAST, "--scheduler", spec, "-o",
                  tmp_path / "r")
    assert_clean_error(res, fragment)
    assert not (tmp_path / "r" / "results.json").exists()


def test_dask_not_installed(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)
    res = run("evaluate", CROP, "--budget", "400", *FAST, "--scheduler", "dask", "-o",
              tmp_path / "r")
    assert_clean_error(res, "pip install 'auvmission[distributed]'")
    assert not (tmp_path / "r").exists()
