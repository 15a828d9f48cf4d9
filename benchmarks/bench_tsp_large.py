"""Cluster-TSP and templates on a large 2 m site and on the Duxbury sample, this checkout
against another commit, measured in one sitting.

The large site is the synthetic site of :func:`auvmission.terrain.synthetic.make_site` at 2 m
cells, 1700 x 1500 cells (3.4 x 3 km, depths 10-40 m), written to a temporary GeoTIFF; the other
is the Duxbury Hull 5 m sample. Each run is a fresh process that imports the package from its own
tree, builds the problem (``build_problem``: sparus2, 2500 m budget, geometric features) and
plans it as ``run_planner`` does (the planner's default iterations: 10 000 solutions for
``tsp``, 1000 candidates for ``templates``; ``--restarts`` starts, 1 by default). Runs of the two
trees alternate (baseline, this checkout, baseline, ...) so that both meet the same machine load.
Reported per site and planner: the median over ``--repeats`` of the wall time of
``build_problem`` and of the plan (and the plan's process time), the ratio baseline / this
checkout (> 1: faster now), M_K, and whether the two trees return the same waypoints. Goal for
``tsp`` on the 2 m site: 10 s per plan.

    python benchmarks/bench_tsp_large.py --baseline COMMIT [--repeats 3] [--seed 1]
        [--planners tsp,templates] [--sites large,duxbury] [--restarts 1]

Writes ``benchmarks/results/tsp_large.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import sample_path, git as _git  # noqa: E402

#: The large site: rows, columns, cell size (m), seed of the synthetic generator.
LARGE = (1500, 1700, 2.0, 0)

#: What one timed run executes (in a fresh interpreter, with the tree on PYTHONPATH).
RUN = r"""
import hashlib, json, sys, time
import numpy as np
from auvmission.pipeline import build_problem, run_planner
site, name, seed, restarts = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
t0 = time.perf_counter()
problem = build_problem(site, "sparus2", 2500.0, features="geometric", seed=0)
t1, c1 = time.perf_counter(), time.process_time()
res, _ = run_planner(problem, name, restarts=restarts, seed=seed)
t2, c2 = time.perf_counter(), time.process_time()
path = np.ascontiguousarray(np.asarray(res.path, dtype=float))
print(json.dumps({"build_s": t1 - t0, "plan_s": t2 - t1, "plan_cpu_s": c2 - c1,
                  "m_k": float(res.metrics["m_k"]), "length_m": float(res.length_m),
                  "waypoints": int(len(path)),
                  "path_sha1": hashlib.sha1(path.tobytes()).hexdigest()}))
"""

#: Writes the large site (in a fresh interpreter, with this checkout on PYTHONPATH).
MAKE = r"""
import sys
from auvmission.terrain.synthetic import make_site
rows, cols, cell, seed = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), int(sys.argv[5])
make_site(rows=rows, cols=cols, cell_size_m=cell, seed=seed).bathymetry.save(sys.argv[1])
"""



def _python(tree: Path, code: str, *args) -> str:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, check=True,
                         capture_output=True, text=True, cwd=tree)
    return out.stdout.strip()


def _run(tree: Path, site: Path, name: str, seed: int, restarts: int) -> dict:
    return json.loads(_python(tree, RUN, site, name, seed, restarts).splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the commit to compare against")
    ap.add_argument("--planners", default="tsp,templates")
    ap.add_argument("--sites", default="large,duxbury", help="large (the 2 m site), duxbury")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--restarts", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sample", default=None, help="the Duxbury sample (default: bundled)")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "tsp_large.json"))
    args = ap.parse_args(argv)
    head = _git("rev-parse", "--short", "HEAD")
    base = _git("rev-parse", "--short", args.baseline)
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    rows, cols, cell, site_seed = LARGE
    result = {"baseline": base, "current": head + ("+changes" if dirty else ""),
              "seed": args.seed, "restarts": args.restarts, "repeats": args.repeats,
              "budget_m": 2500.0, "vehicle": "sparus2", "features": "geometric",
              "large_site": {"rows": rows, "cols": cols, "cell_size_m": cell, "seed": site_seed,
                             "cells": rows * cols},
              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform()},
              "runs": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sites = {}
        for s in args.sites.split(","):
            if s == "large":
                sites[s] = tmp / "synthetic_2m.tif"
                print(f"writing the {cols} x {rows} cell site at {cell:g} m ...", flush=True)
                _python(ROOT, MAKE, sites[s], rows, cols, cell, site_seed)
            elif s == "duxbury":
                sites[s] = sample_path(args.sample).resolve()
            else:
                raise SystemExit(f"unknown site {s!r}: large or duxbury")
        wt = tmp / "baseline"
        _git("worktree", "add", "--detach", str(wt), args.baseline)
        try:
            for site, path in sites.items():
                for name in args.planners.split(","):
                    runs = {"baseline": [], "current": []}
                    for _ in range(args.repeats):
                        for which, tree in (("baseline", wt), ("current", ROOT)):
                            r = _run(tree, path, name, args.seed, args.restarts)
                            runs[which].append(r)
                            print(f"{site} {name} {which}: build {r['build_s']:.2f} s, plan "
                                  f"{r['plan_s']:.2f} s (cpu {r['plan_cpu_s']:.2f} s), "
                                  f"M_K {r['m_k']:.3f}", flush=True)
                    entry = {}
                    for which in ("baseline", "current"):
                        rs = runs[which]
                        entry[which] = {
                            "build_median_s": statistics.median(r["build_s"] for r in rs),
                            "plan_median_s": statistics.median(r["plan_s"] for r in rs),
                            "plan_cpu_median_s": statistics.median(r["plan_cpu_s"] for r in rs),
                            "plan_runs_s": [r["plan_s"] for r in rs],
                            "m_k": rs[-1]["m_k"], "length_m": rs[-1]["length_m"],
                            "waypoints": rs[-1]["waypoints"],
                        }
                    entry["plan_speedup"] = (entry["baseline"]["plan_median_s"]
                                             / entry["current"]["plan_median_s"])
                    entry["same_waypoints"] = all(
                        a["path_sha1"] == b["path_sha1"]
                        for a, b in zip(runs["baseline"], runs["current"]))
                    result["runs"][f"{site}/{name}"] = entry
                    print(f"{site} {name}: plan baseline {entry['baseline']['plan_median_s']:.2f}"
                          f" s, now {entry['current']['plan_median_s']:.2f} s, "
                          f"{entry['plan_speedup']:.2f}x, same waypoints: "
                          f"{entry['same_waypoints']}", flush=True)
        finally:
            _git("worktree", "remove", "--force", str(wt))
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
