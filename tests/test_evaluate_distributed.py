"""Evaluations on a Dask cluster (a LocalCluster of two worker processes, started once for the
module) against the local scheduler: the same records bit for bit, failures reported, a killed
worker's task rerun, Ctrl-C cancelling the tasks, several sites in one run, and resuming."""

from __future__ import annotations

import json
import os
import time

import pytest

distributed = pytest.importorskip("distributed")

from auvmission import evaluate as ev  # noqa: E402
from auvmission.core.errors import InputError, MissingDependencyError, SchedulerError  # noqa: E402
from auvmission.evaluate.journal import Journal  # noqa: E402
from auvmission.evaluate.schedulers import DaskScheduler  # noqa: E402
from auvmission.planners import base  # noqa: E402
from auvmission.terrain.synthetic import make_site  # noqa: E402

BUDGET_M = 400.0
FAST = dict(runs=2, iterations=20, restarts=1, n_transects=5, seed=5, progress=False)
TEMPLATES = {"templates": {"n_candidates": 40}}


@pytest.fixture(scope="module")
def cluster():
    import logging

    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                 dashboard_address=":0", silence_logs=logging.ERROR)
    yield c
    c.close()


@pytest.fixture(scope="module")
def address(cluster):
    return cluster.scheduler_address


@pytest.fixture(scope="module")
def client(address):
    cl = distributed.Client(address)
    yield cl
    cl.close()


@pytest.fixture(scope="module")
def problem(crop_path):
    return ev.ProblemSpec(bathy=str(crop_path), budget_m=BUDGET_M).build()


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    folder = tmp_path_factory.mktemp("site")
    bathy, _ = make_site(rows=100, cols=100, seed=0).save(folder, name="small")
    return ev.ProblemSpec(bathy=str(bathy), budget_m=BUDGET_M).build()


def comparable(rec) -> dict:
    """A record's dict without its wall times (the only thing a scheduler may change)."""
    d = rec.to_dict()
    d.pop("wall_s", None)
    if d.get("metrics"):
        d["metrics"].pop("time_s", None)
    return d


def same_records(a, b):
    assert [comparable(r) for r in a.runs] == [comparable(r) for r in b.runs]
    assert comparable(a.baseline) == comparable(b.baseline)
    sa, sb = a.summary(), b.summary()
    for s in (sa, sb):
        for name in s:
            s[name].pop("time_s", None)
    assert sa == sb


def planner_maker(kind, marker=None):
    """A function that defines a planner ``kind`` (a subclass of InfoRRT) in the planner table
    it is given: ``"failing"`` raises in every run; ``"killer"`` ends its worker process the
    first time any worker runs it (``marker``: the file created then) and plans as InfoRRT
    after. A closure, so that Dask sends it to the workers by value."""

    def define(planners_base):
        rrt = type(planners_base.get_planner("rrt"))

        class Failing(rrt):
            name = "failing"

            def plan(self, problem, stop, seed=0):
                raise RuntimeError(f"boom at seed {seed}")

        class Killer(rrt):
            name = "killer"

            def plan(self, problem, stop, seed=0):
                try:
                    fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
                except FileExistsError:
                    return super().plan(problem, stop, seed)
                os.close(fd)
                os._exit(1)  # the worker process dies mid-task

        cls = {"failing": Failing, "killer": Killer}[kind]
        planners_base.PLANNERS[kind] = cls
        return cls

    return define


def register(client, monkeypatch, kind, marker=None):
    """The planner here and on every worker, also on workers that join later."""
    from distributed.diagnostics.plugin import WorkerPlugin

    define = planner_maker(kind, marker)

    class Register(WorkerPlugin):
        def setup(self, worker):
            from auvmission.planners import base as planners_base

            define(planners_base)

    monkeypatch.setitem(base.PLANNERS, kind, define(base))
    client.register_plugin(Register(), name=f"auvmission-test-{kind}")


# ---------------------------------------------------------------------------------------------


def test_dask_gives_the_local_results_bit_for_bit(problem, address):
    from auvmission.featurespace.heldout import held_out_fits

    planners = ["rrt", "templates", "mcts"]
    fits = held_out_fits(problem, seed=FAST["seed"])  # fitted here once, scoring both
    local = ev.evaluate(problem, planners, jobs=1, params=TEMPLATES, held_out=fits, **FAST)
    dask = ev.evaluate(problem, planners, scheduler=address, params=TEMPLATES, held_out=fits,
                       **FAST)
    assert all(r.held_out for r in dask.runs)
    assert dask.machine["scheduler"] == address and dask.machine["jobs"] == 2
    assert local.machine["scheduler"] == "local"
    assert all(r.ok for r in dask.runs) and dask.baseline.ok
    same_records(local, dask)
    assert local.to_markdown().split("Termination")[0] == dask.to_markdown().split("Termination")[0]


def test_several_sites_and_budgets_in_one_run(problem, synthetic, address, tmp_path):
    kw = dict(FAST, params=TEMPLATES, held_out=False)
    dask = ev.evaluate_site_list([problem, synthetic], ["templates"], [300, 400],
                                 scheduler=address, **kw)
    local = ev.evaluate_site_list([problem, synthetic], ["templates"], [300, 400], jobs=1, **kw)
    assert set(dask.results) == {(0, 300.0), (0, 400.0), (1, 300.0), (1, 400.0)}
    for key in dask.results:
        same_records(local.results[key], dask.results[key])
    # a cell equals the evaluation of that site at that budget on its own
    alone = ev.evaluate(ev.with_budget(synthetic, 300), ["templates"], jobs=1, **kw)
    same_records(alone, dask.results[(1, 300.0)])
    written = dask.save(tmp_path / "out")
    assert {p.name for p in written} == {"results.json", "results.md"}
    d = json.loads((tmp_path / "out" / "results.json").read_text())
    assert d["kind"] == "auvmission-sites-evaluation" and len(d["evaluations"]) == 4
    assert [s["name"] for s in d["sites"]] == ["duxbury_hull_5m_200x200.tif", "small_bathy.tif"]
    md = (tmp_path / "out" / "results.md").read_text()
    for site in ("duxbury_hull_5m_200x200.tif", "small_bathy.tif"):
        for b in (300, 400):
            assert f"## Feature-space exploration: {site}, budget {b} m" in md
    again = ev.SitesResult.from_dict(d)
    assert again.to_markdown() == md


def test_a_failing_task_is_reported_and_the_rest_go_on(problem, address, client, monkeypatch):
    register(client, monkeypatch, "failing")
    res = ev.evaluate(problem, ["failing", "templates"], scheduler=address, params=TEMPLATES,
                      held_out=False, **FAST)
    fails = res.failures
    assert [(f["planner"], f["run"]) for f in fails] == [("failing", 0), ("failing", 1)]
    assert [f["seed"] for f in fails] == [ev.run_seed(5, 0), ev.run_seed(5, 1)]
    d = res.to_dict()
    bad = [r for r in d["runs"] if r["planner"] == "failing"]
    assert all("RuntimeError: boom" in r["error"] and "Traceback" in r["traceback"]
               and "in plan" in r["traceback"] for r in bad)
    assert res.summary()["templates"]["runs_ok"] == 2 and res.baseline.ok


def test_a_killed_worker_has_its_task_rerun(problem, address, client, monkeypatch, tmp_path):
    marker = str(tmp_path / "killed-once")
    register(client, monkeypatch, "killer", marker)
    kw = dict(FAST, runs=2)
    res = ev.evaluate(problem, ["killer"], scheduler=address, held_out=False, **kw)
    assert os.path.exists(marker)  # a worker did die
    assert all(r.ok for r in res.runs), [(r.error, r.traceback) for r in res.runs]
    ref = ev.evaluate(problem, ["rrt"], jobs=1, held_out=False, **kw)
    assert [r.waypoints for r in res.runs] == [r.waypoints for r in ref.runs]
    assert [r.metrics["m_k"] for r in res.runs] == [r.metrics["m_k"] for r in ref.runs]
    client.wait_for_workers(2, timeout=60)


class StopAfterFirst(Journal):
    """A journal whose first recorded task is followed by Ctrl-C."""

    def add(self, key, record):
        super().add(key, record)
        raise KeyboardInterrupt


def test_ctrl_c_cancels_the_tasks_and_keeps_what_finished(problem, address, cluster, tmp_path):
    journal = StopAfterFirst(tmp_path / "tasks.json")
    clients = set(cluster.scheduler.clients)
    with pytest.raises(KeyboardInterrupt):
        ev.evaluate(problem, ["rrt", "mcts"], scheduler=address, journal=journal,
                    **dict(FAST, runs=3, iterations=60))
    kept = json.loads((tmp_path / "tasks.json").read_text())["tasks"]
    assert len(kept) == 1
    deadline = time.monotonic() + 30
    while cluster.scheduler.tasks and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not cluster.scheduler.tasks  # nothing left queued or running on the cluster
    while set(cluster.scheduler.clients) != clients and time.monotonic() < deadline:
        time.sleep(0.1)
    assert set(cluster.scheduler.clients) == clients  # the evaluation's client is closed


def test_ctrl_c_on_the_local_pool_stops_its_workers(problem, tmp_path):
    import multiprocessing

    journal = StopAfterFirst(tmp_path / "tasks.json")
    others = set(multiprocessing.active_children())  # e.g. the Dask workers of this module

    def pool_processes():
        return set(multiprocessing.active_children()) - others

    with pytest.raises(KeyboardInterrupt):
        ev.evaluate(problem, ["rrt", "mcts"], jobs=2, journal=journal,
                    **dict(FAST, runs=3, iterations=60))
    assert len(json.loads((tmp_path / "tasks.json").read_text())["tasks"]) == 1
    deadline = time.monotonic() + 30
    while pool_processes() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not pool_processes()  # the pool's workers were stopped, not left running


def test_resume_skips_finished_tasks_and_gives_the_same_results(problem, synthetic, tmp_path):
    kw = dict(FAST, params=TEMPLATES, jobs=1, held_out=False)
    path = tmp_path / "tasks.json"
    full = ev.evaluate_site_list([problem, synthetic], ["rrt", "templates"], [300, 400],
                                 journal=Journal(path), **kw)
    entries = json.loads(path.read_text())["tasks"]
    assert len(entries) == 4 * (1 + 2 * 2)  # 4 (site, budget) x (L_B + 2 planners x 2 runs)
    keep = dict(list(entries.items())[::2])  # an interrupted run: every other task finished
    path.write_text(json.dumps({"kind": "auvmission-evaluation-tasks", "tasks": keep}))
    journal = Journal(path, resume=True)
    resumed = ev.evaluate_site_list([problem, synthetic], ["rrt", "templates"], [300, 400],
                                    journal=journal, **kw)
    assert journal.resumed == len(keep)
    assert set(resumed.results) == set(full.results)
    for key, res in full.results.items():
        same_records(res, resumed.results[key])
    assert len(json.loads(path.read_text())["tasks"]) == len(entries)
    # other settings are other tasks: nothing is taken from the journal
    other = Journal(path, resume=True)
    ev.evaluate(synthetic, ["templates"], journal=other, **dict(kw, seed=6, runs=1))
    assert other.resumed == 0


def test_scheduler_specs():
    assert ev.check_scheduler(None) == "local" and ev.check_scheduler("Dask") == "dask"
    assert ev.check_scheduler("tcp://10.0.0.5:8786") == "tcp://10.0.0.5:8786"
    with pytest.raises(InputError, match="tcp://"):
        ev.check_scheduler("cluster9")
    with pytest.raises(SchedulerError, match="cannot reach a Dask scheduler"):
        with DaskScheduler("tcp://127.0.0.1:9", timeout_s=2.0):
            pass
    empty = distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=":0")
    try:
        with pytest.raises(SchedulerError, match="no worker joined"):
            with DaskScheduler(empty.scheduler_address, timeout_s=1.0):
                pass
    finally:
        empty.close()


def test_missing_dask_is_one_clear_error(monkeypatch, problem):
    import sys

    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(MissingDependencyError, match=r"auvmission\[distributed\]"):
        ev.evaluate(problem, ["templates"], scheduler="dask", **FAST)
