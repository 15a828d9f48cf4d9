"""Evaluation scheduler benchmark: the same sweep on the local process pool and on a Dask
LocalCluster, and on Dask with 1 and 2 workers.

The sweep: the Duxbury sample at budgets 1000 and 2500 m, planners rrt and templates, ``--runs``
runs each (1 start of ``--iterations`` iterations; templates ``--candidates`` candidates), L_B of
20 transects: 2 x (1 + 2 x runs) tasks. Each timed run builds the problem (features, feature
space) as ``auvmission evaluate`` does (on Dask while the workers start); the held-out scoring
(the same work in this process whichever scheduler ran the tasks) is left out.

Timed, median of ``--repeat`` runs, in this order within one run of the script so the ratios
compare like with like:

* ``local``: ``--scheduler local`` with 2 worker processes (the pool started each time);
* ``dask``: ``--scheduler dask`` with 2 workers, the LocalCluster started and closed each time
  (what one ``auvmission evaluate --scheduler dask`` pays);
* ``dask_warm_2`` / ``dask_warm_1``: a cluster already running (2 or 1 workers), as on a
  cluster reached by address: the scheduler's own overhead without the start-up.

The records must be identical under every scheduler (checked). From the task durations the
script also estimates the wall time with more workers: the longest task, or the total task time
shared out over the workers, whichever is longer (plus the measured start-up).

Writes ``benchmarks/results/dask.json``. Usage::

    python benchmarks/bench_dask.py [--repeat 3] [--runs 6] [--iterations 1000]
        [--candidates 1000] [--sample PATH] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT))
from _common import sample_path  # noqa: E402

BUDGETS = (1000.0, 2500.0)
PLANNERS = ("rrt", "templates")


def sweep(spec, scheduler, args, jobs=2):
    from auvmission.evaluate import evaluate_sites

    t0 = time.perf_counter()
    results, _ = evaluate_sites([spec], list(PLANNERS), BUDGETS, runs=args.runs,
                                iterations=args.iterations, restarts=1, n_transects=20, seed=0,
                                jobs=jobs, progress=False, held_out=False, scheduler=scheduler,
                                params={"templates": {"n_candidates": args.candidates}})
    return time.perf_counter() - t0, results


def records(results):
    out = []
    for key in sorted(results):
        res = results[key]
        for r in res.runs + [res.baseline]:
            d = r.to_dict()
            d.pop("wall_s", None)
            if d.get("metrics"):
                d["metrics"].pop("time_s", None)
            out.append(d)
    return out


def task_seconds(results):
    return [r.wall_s for res in results.values() for r in res.runs + [res.baseline]]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--iterations", type=int, default=1000)
    ap.add_argument("--candidates", type=int, default=1000)
    ap.add_argument("--sample", default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "dask.json"))
    args = ap.parse_args(argv)

    import distributed

    from auvmission.evaluate import ProblemSpec, machine_info
    from auvmission.evaluate.schedulers import DaskScheduler

    problem = ProblemSpec(bathy=str(sample_path(args.sample)), budget_m=max(BUDGETS))
    times = {"local": [], "dask": [], "dask_warm_2": [], "dask_warm_1": []}
    reference = None
    durations = []

    def check(results):
        nonlocal reference
        rec = records(results)
        if reference is None:
            reference = rec
        elif rec != reference:
            raise SystemExit("the schedulers gave different records")

    for rep in range(args.repeat):
        t, res = sweep(problem, "local", args)
        times["local"].append(t)
        check(res)
        durations = task_seconds(res)
        t, res = sweep(problem, "dask", args)
        times["dask"].append(t)
        check(res)
        print(f"repeat {rep + 1}: local {times['local'][-1]:.1f} s, dask {t:.1f} s", flush=True)
    t_start = {}
    for n in (2, 1):
        t0 = time.perf_counter()
        with DaskScheduler("dask", jobs=n) as sch:
            sch.client.wait_for_workers(n)
            t_start[n] = time.perf_counter() - t0
            for _ in range(args.repeat):
                t, res = sweep(problem, sch, args)
                times[f"dask_warm_{n}"].append(t)
                check(res)
        print(f"warm, {n} worker(s): {statistics.median(times[f'dask_warm_{n}']):.1f} s "
              f"(cluster start {t_start[n]:.1f} s)", flush=True)

    med = {k: statistics.median(v) for k, v in times.items()}
    total = sum(durations)
    longest = max(durations)
    startup = max(med["dask"] - med["dask_warm_2"], 0.0)
    projected = {str(n): round(startup + max(longest, total / n), 2) for n in (1, 2, 4, 8, 16)}
    out = {
        "benchmark": "evaluation sweep: local process pool vs Dask LocalCluster",
        "sweep": {"site": Path(problem.bathy).name, "budgets_m": list(BUDGETS),
                  "planners": list(PLANNERS), "runs": args.runs, "iterations": args.iterations,
                  "templates_candidates": args.candidates, "transects": 20, "restarts": 1,
                  "tasks": len(durations), "held_out": False},
        "repeat": args.repeat,
        "seconds": {k: [round(x, 3) for x in v] for k, v in times.items()},
        "median_s": {k: round(v, 3) for k, v in med.items()},
        "ratio_dask_over_local": round(med["dask"] / med["local"], 3),
        "ratio_dask_warm_over_local": round(med["dask_warm_2"] / med["local"], 3),
        "speedup_2_over_1_workers": round(med["dask_warm_1"] / med["dask_warm_2"], 3),
        "cluster_start_s": {str(k): round(v, 2) for k, v in t_start.items()},
        "task_s": {"total": round(total, 2), "longest": round(longest, 2),
                   "median": round(statistics.median(durations), 2), "n": len(durations)},
        "projected_wall_s_by_workers": projected,
        "records_identical": True,
        "machine": machine_info(2),
        "distributed": distributed.__version__,
        "load_average_at_end": list(os.getloadavg()),
    }
    Path(args.out).write_text(json.dumps(out, indent=1) + "\n")
    print(json.dumps({k: out[k] for k in ("median_s", "ratio_dask_over_local",
                                          "ratio_dask_warm_over_local",
                                          "speedup_2_over_1_workers", "task_s",
                                          "projected_wall_s_by_workers")}, indent=1))


if __name__ == "__main__":
    logging.getLogger("distributed").setLevel(logging.ERROR)
    main()
