"""Wall time and quality of ``mcts`` (10 000 iterations) and ``templates`` (1000 candidates).

On the Duxbury Hull 5 m sample (1125 x 661 cells) with geometric features, the Sparus II profile
and a 2500 m budget: each planner runs with ``--repeats`` seeds (one start each, no restarts); the
median wall time (set-up included: start choice and aim pool) and M_K, M_PD, M_C of each run are
recorded, with the mean M_K of ``--transects`` random transects for reference. Goals on a 2-core
machine: MCTS 30 s, templates 5 s per plan. Writes ``benchmarks/results/mcts_templates.json``.

    python benchmarks/bench_mcts_templates.py [--quick] [--repeats 3] [--transects 100]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from auvmission.terrain.bathymetry import Bathymetry
from auvmission.terrain.features.geometric import geometric_features
from auvmission.planners.base import Termination, get_planner
from auvmission.planners.transects import random_transects
from auvmission.planners.problem import SurveyProblem
from auvmission.featurespace.space import FeatureSpace
from auvmission.vehicle.profile import load_vehicle

ROOT = Path(__file__).resolve().parent.parent
CANDIDATES = (ROOT / "samples" / "duxbury_hull_5m.tif",
              Path("/work/shared/data/duxbury_hull_5m.tif"))
OUT = ROOT / "benchmarks" / "results" / "mcts_templates.json"


def problem(budget_m):
    path = next((p for p in CANDIDATES if p.exists()), None)
    if path is None:
        raise SystemExit("the Duxbury sample is missing: expected samples/duxbury_hull_5m.tif")
    bathy = Bathymetry.open(path)
    fr = geometric_features(bathy)
    space = FeatureSpace(random_state=0).fit(fr)
    return SurveyProblem(bathy, fr, space, load_vehicle("sparus2"), budget_m=budget_m), path


def bench(prob, name, stop_kw, repeats):
    runs = []
    for seed in range(repeats):
        t0 = time.perf_counter()
        res = get_planner(name).plan(prob, Termination(**stop_kw), seed=seed)
        wall = time.perf_counter() - t0
        ok, _ = prob.constraints.path_valid(res.path)
        runs.append({"seed": seed, "wall_s": wall, "iterations": res.iterations,
                     "status": res.status, "length_m": res.length_m, "valid": bool(ok),
                     **{k: res.metrics[k] for k in ("m_k", "m_pd", "m_c")},
                     "info": {k: v for k, v in res.info.items() if not isinstance(v, np.ndarray)}})
        print(f"{name} seed {seed}: {wall:.1f} s, M_K {res.metrics['m_k']:.2f}, "
              f"{res.iterations} iterations, {res.status}", flush=True)
    walls = [r["wall_s"] for r in runs]
    mk = [r["m_k"] for r in runs]
    return {"stop": stop_kw, "median_wall_s": float(np.median(walls)),
            "m_k_mean": float(np.mean(mk)), "m_k_std": float(np.std(mk)), "runs": runs}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="1000 MCTS iterations, 1 repeat")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--transects", type=int, default=100)
    ap.add_argument("--budget", type=float, default=2500.0)
    args = ap.parse_args()
    repeats = 1 if args.quick else args.repeats
    prob, path = problem(args.budget)
    out = {"machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
           "sample": str(path.name), "budget_m": args.budget, "vehicle": "sparus2",
           "features": "geometric"}
    out["mcts"] = bench(prob, "mcts", {"max_iterations": 1000 if args.quick else 10_000},
                        repeats)
    out["templates"] = bench(prob, "templates", {"max_iterations": 1000}, repeats)
    if args.transects:
        t0 = time.perf_counter()
        lines = random_transects(prob, args.transects, seed=0)
        mk = [prob.evaluate(p)["m_k"] for p in lines]
        out["transects"] = {"n": len(lines), "m_k_mean": float(np.mean(mk)),
                            "m_k_std": float(np.std(mk)), "wall_s": time.perf_counter() - t0}
        print(f"transects: mean M_K {np.mean(mk):.2f} over {len(lines)}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2, default=float) + "\n")
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
