"""Planner speed of this checkout against another commit, measured in one sitting.

InfoRRT and InfoMCTS, 10 000 iterations per start on the Duxbury sample at a 2500 m budget
(sparus2, geometric features), seeds 1-3, each timed ``--repeats`` times. The other commit is
checked out in a temporary git worktree; runs of the two alternate (baseline, this checkout,
baseline, ...) so both meet the same machine load. Each run is a fresh process that imports the
package from its own tree. Reported: per planner the median over seeds and repeats for each
commit, the per-seed medians, and the ratio baseline / this checkout (> 1: faster now).

    python benchmarks/bench_speedup.py --baseline COMMIT [--repeats 3] [--iterations 10000]

Writes ``benchmarks/results/speedup.json``.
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

#: What one timed run executes (in a fresh interpreter, with the tree on PYTHONPATH).
RUN = r"""
import json, sys, time
from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner
name, iterations, seed, sample = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
problem = build_problem(sample, "sparus2", 2500.0, seed=0)
t0 = time.perf_counter()
res = get_planner(name).plan(problem, Termination(max_iterations=iterations), seed=seed)
wall = time.perf_counter() - t0
print(json.dumps({"wall_s": wall, "m_k": res.metrics["m_k"], "length_m": res.length_m}))
"""



def _run(tree: Path, name: str, iterations: int, seed: int, sample: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    out = subprocess.run([sys.executable, "-c", RUN, name, str(iterations), str(seed),
                          str(sample)], env=env, check=True, capture_output=True, text=True,
                         cwd=tree)
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", required=True, help="the commit to compare against")
    ap.add_argument("--planners", default="rrt,mcts")
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--iterations", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sample", default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "speedup.json"))
    args = ap.parse_args(argv)
    sample = sample_path(args.sample).resolve()
    seeds = [int(s) for s in args.seeds.split(",")]
    head = _git("rev-parse", "--short", "HEAD")
    base = _git("rev-parse", "--short", args.baseline)
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no"))
    result = {"baseline": base, "current": head + ("+changes" if dirty else ""),
              "iterations": args.iterations, "seeds": seeds, "repeats": args.repeats,
              "sample": sample.name, "budget_m": 2500.0, "vehicle": "sparus2",
              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform()},
              "planners": {}}
    with tempfile.TemporaryDirectory() as tmp:
        wt = Path(tmp) / "baseline"
        _git("worktree", "add", "--detach", str(wt), args.baseline)
        try:
            for name in args.planners.split(","):
                runs = {"baseline": {s: [] for s in seeds}, "current": {s: [] for s in seeds}}
                quality = {}
                for _ in range(args.repeats):
                    for s in seeds:
                        for which, tree in (("baseline", wt), ("current", ROOT)):
                            r = _run(tree, name, args.iterations, s, sample)
                            runs[which][s].append(r["wall_s"])
                            quality[(which, s)] = r
                            print(f"{name} seed {s} {which}: {r['wall_s']:.2f} s, "
                                  f"M_K {r['m_k']:.3f}", flush=True)
                entry = {}
                for which in ("baseline", "current"):
                    all_runs = [t for s in seeds for t in runs[which][s]]
                    entry[which] = {
                        "median_s": statistics.median(all_runs),
                        "per_seed_median_s": {str(s): statistics.median(runs[which][s])
                                              for s in seeds},
                        "runs_s": {str(s): runs[which][s] for s in seeds},
                        "m_k": {str(s): quality[(which, s)]["m_k"] for s in seeds},
                    }
                entry["speedup"] = entry["baseline"]["median_s"] / entry["current"]["median_s"]
                result["planners"][name] = entry
                print(f"{name}: baseline {entry['baseline']['median_s']:.2f} s, now "
                      f"{entry['current']['median_s']:.2f} s, {entry['speedup']:.2f}x", flush=True)
        finally:
            _git("worktree", "remove", "--force", str(wt))
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
