"""Brute force vs k-d tree for the farthest-first reward (min distance to a collected set).

Times :func:`auvmission.featurespace.reward.nearest_brute` and :func:`auvmission.featurespace.reward.nearest_kdtree` (tree
build included, one worker) over dimensions, candidate and collected-set sizes, on standard
normal data (whitened features are zero-mean, unit-covariance), median of several runs, and writes
``benchmarks/results/reward.json``. The crossover it finds is encoded in
``auvmission.featurespace.reward.use_kdtree``.

    python benchmarks/bench_reward.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np

from auvmission.featurespace.reward import nearest_brute, nearest_kdtree, use_kdtree

DIMS = (2, 5, 8, 12, 17, 24, 32)
CANDIDATES = (100, 1_000, 10_000)
COLLECTED = (10, 100, 300, 1_000, 3_000, 10_000)


def median_time(fn, *args, repeats=5, budget_s=1.0):
    times = []
    t_start = time.perf_counter()
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(*args)
        times.append(time.perf_counter() - t0)
        if time.perf_counter() - t_start > budget_s and len(times) >= 2:
            break
    return float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer sizes (a smoke run)")
    ap.add_argument("-o", "--output", default=str(Path(__file__).parent / "results" / "reward.json"))
    args = ap.parse_args(argv)
    dims = (5, 17) if args.quick else DIMS
    collected = (10, 1_000) if args.quick else COLLECTED
    rng = np.random.default_rng(0)
    rows = []
    for d in dims:
        for n in CANDIDATES:
            cand = rng.standard_normal((n, d))
            for m in collected:
                coll = rng.standard_normal((m, d))
                a = nearest_brute(cand, coll)
                b = nearest_kdtree(cand, coll)
                max_diff = float(np.abs(a - b).max())
                tb = median_time(nearest_brute, cand, coll)
                tk = median_time(nearest_kdtree, cand, coll)
                rows.append({"dim": d, "n_candidates": n, "n_collected": m,
                             "brute_s": tb, "kdtree_s": tk, "faster": "kdtree" if tk < tb else "brute",
                             "rule": "kdtree" if use_kdtree(n, m, d) else "brute",
                             "max_abs_diff": max_diff})
                print(f"d={d:3d} n={n:6d} m={m:6d}  brute {1e3 * tb:9.2f} ms  kdtree "
                      f"{1e3 * tk:9.2f} ms  -> {rows[-1]['faster']:6s} (rule {rows[-1]['rule']})",
                      flush=True)
    # Per (dim, n_candidates): smallest collected size from which the tree wins at every larger size.
    crossover = []
    for d in dims:
        for n in CANDIDATES:
            sub = [r for r in rows if r["dim"] == d and r["n_candidates"] == n]
            sub.sort(key=lambda r: r["n_collected"])
            m_cross = None
            for i, r in enumerate(sub):
                if all(s["faster"] == "kdtree" for s in sub[i:]):
                    m_cross = r["n_collected"]
                    break
            crossover.append({"dim": d, "n_candidates": n, "kdtree_from_n_collected": m_cross})
    regret = [max(r["brute_s"], r["kdtree_s"]) / min(r["brute_s"], r["kdtree_s"])
              for r in rows if r["rule"] != r["faster"]]
    out = {
        "benchmark": "farthest_first brute force vs cKDTree (build + query, workers=1)",
        "data": "standard normal candidates and collected sets",
        "machine": {"platform": platform.platform(), "processor": platform.processor(),
                    "cpu_count": os.cpu_count(), "python": platform.python_version(),
                    "numpy": np.__version__},
        "rows": rows,
        "crossover": crossover,
        "rule_disagreements": len(regret),
        "rule_worst_slowdown": max(regret) if regret else 1.0,
    }
    Path(args.output).parent.mkdir(parents=True, exist_ok=True)
    Path(args.output).write_text(json.dumps(out, indent=1) + "\n", encoding="utf-8")
    print(f"wrote {args.output}; rule disagrees with the measurement in {len(regret)} of "
          f"{len(rows)} cases (worst slowdown x{out['rule_worst_slowdown']:.2f})")


if __name__ == "__main__":
    main()
