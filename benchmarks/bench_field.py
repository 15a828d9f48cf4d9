"""Cost of launch, recovery and no-go zones: InfoRRT with and without them, in one sitting.

InfoRRT, 10 000 iterations on the Duxbury sample at a 2500 m budget (sparus2, geometric
features), seeds 1-3, each timed ``--repeats`` times in two set-ups that alternate so both meet
the same machine load:

- ``free``: the informative start, no recovery point, no zones (the planner as in the paper);
- ``field``: a launch point, ``--recover launch``, and ``--zones`` (20 by default) circular
  no-go zones of 20-60 m radius scattered over the valid seafloor (fixed seed, none within
  150 m of the launch), kept clear by the vehicle's ``zone_buffer_m``.

Both carry the vehicle's navigation drift (every check covers the drift radius). Timed: the
planner call only (the raster, features and zone files are loaded before). The goal is a
``field`` / ``free`` ratio of the medians within 1.5.

    python benchmarks/bench_field.py [--repeats 3] [--iterations 10000] [--zones 20]

Writes ``benchmarks/results/field.json`` and the zones used (``field_zones.geojson``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import Point, mapping

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import sample_path  # noqa: E402

from auvmission.terrain.bathymetry import Bathymetry  # noqa: E402
from auvmission.pipeline import build_problem, parse_point  # noqa: E402
from auvmission.planners import Termination, get_planner  # noqa: E402

LAUNCH = "42.243922,-70.705927"  # the demo's launch point, at the sample's south-west shore


def scatter_zones(bathy, launch_xy, n, seed=0, clear_m=150.0):
    """``n`` circular zones (20-60 m radius) over valid cells, none within ``clear_m`` of the
    launch, as a GeoJSON FeatureCollection in lon/lat."""
    rng = np.random.default_rng(seed)
    feats = []
    while len(feats) < n:
        x, y = bathy.random_valid_xy(1, rng)[0]
        if np.hypot(x - launch_xy[0], y - launch_xy[1]) < clear_m:
            continue
        poly = Point(x, y).buffer(float(rng.uniform(20.0, 60.0)), quad_segs=8)
        ll = shapely.transform(poly, lambda xy: np.column_stack(
            bathy.xy_to_lonlat(xy[:, 0], xy[:, 1])))
        feats.append({"type": "Feature", "properties": {"name": f"zone {len(feats) + 1}"},
                      "geometry": mapping(ll)})
    return {"type": "FeatureCollection", "features": feats}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--iterations", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--zones", type=int, default=20)
    ap.add_argument("--sample", default=None)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "field.json"))
    args = ap.parse_args(argv)
    sample = sample_path(args.sample)
    seeds = [int(s) for s in args.seeds.split(",")]
    bathy = Bathymetry.open(sample)
    launch_xy = parse_point(LAUNCH, bathy, "--launch")
    zones_path = Path(args.out).with_name("field_zones.geojson")
    zones_path.write_text(json.dumps(scatter_zones(bathy, launch_xy, args.zones)) + "\n")
    problems = {
        "free": build_problem(sample, "sparus2", 2500.0, seed=0),
        "field": build_problem(sample, "sparus2", 2500.0, seed=0, launch=LAUNCH,
                               recover="launch", avoid=[str(zones_path)]),
    }
    runs = {w: {s: [] for s in seeds} for w in problems}
    last = {}
    planner = get_planner("rrt")
    for _ in range(args.repeats):
        for s in seeds:
            for which, problem in problems.items():
                t0 = time.perf_counter()
                res = planner.plan(problem, Termination(max_iterations=args.iterations), seed=s)
                wall = time.perf_counter() - t0
                runs[which][s].append(wall)
                last[(which, s)] = res
                print(f"rrt seed {s} {which}: {wall:.2f} s, {res.length_m:.0f} m, "
                      f"M_K {res.metrics['m_k']:.3f}", flush=True)
    result = {"iterations": args.iterations, "seeds": seeds, "repeats": args.repeats,
              "sample": sample.name, "budget_m": 2500.0, "vehicle": "sparus2",
              "launch": LAUNCH, "zones": args.zones, "zones_file": zones_path.name,
              "machine": {"python": platform.python_version(), "cpus": os.cpu_count(),
                          "platform": platform.platform()}}
    for which in problems:
        all_runs = [t for s in seeds for t in runs[which][s]]
        result[which] = {
            "median_s": statistics.median(all_runs),
            "per_seed_median_s": {str(s): statistics.median(runs[which][s]) for s in seeds},
            "runs_s": {str(s): runs[which][s] for s in seeds},
            "length_m": {str(s): last[(which, s)].length_m for s in seeds},
            "m_k": {str(s): last[(which, s)].metrics["m_k"] for s in seeds},
        }
    result["ratio"] = result["field"]["median_s"] / result["free"]["median_s"]
    print(f"free {result['free']['median_s']:.2f} s, with launch, recovery and "
          f"{args.zones} zones {result['field']['median_s']:.2f} s: {result['ratio']:.2f}x")
    Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
