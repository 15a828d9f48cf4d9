"""Validator benchmark: replay a 10 km mission over the Duxbury sample (sparus2).

A lawnmower of 300 m east-west legs 100 m apart (about 10 km) inside the valid area of
``samples/duxbury_hull_5m.tif`` (1125 x 661 cells of 5 m) becomes a sparus2 mission in depth mode
and in altitude mode (``Mission.from_plan``); ``validate(mission, bathy, vehicle)`` is timed,
median of ``--runs`` runs (7 by default), the raster load and the mission build excluded. The goal
is under 1 s.

Writes ``benchmarks/results/validate.json`` and prints the numbers. Usage::

    python benchmarks/bench_validate.py [--runs 7] [--length-km 10] [--profile]
        [--sample PATH] [--out PATH]

``--profile`` also prints the top of a cProfile of one replay per mode.
"""

from __future__ import annotations

import argparse
import sys
import cProfile
import io
import json
import platform
import pstats
import statistics
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))
from _common import sample_path  # noqa: E402
LEG_M = 300.0
STEP_M = 100.0


def lawnmower(bathy, length_m, leg_m=LEG_M, step_m=STEP_M, margin_m=150.0):
    """Boustrophedon of ``leg_m`` legs ``step_m`` apart, about ``length_m`` long, in blocks of
    columns so that it stays inside the raster; every waypoint over valid bathymetry."""
    xmin, ymin, xmax, ymax = bathy.bounds
    x0, y0 = xmin + margin_m, ymin + margin_m
    rows_per_block = int((ymax - ymin - 2 * margin_m) // step_m) + 1
    pts = []
    total = 0.0
    block = 0
    while total < length_m:
        bx = x0 + block * (leg_m + step_m)
        if bx + leg_m > xmax - margin_m:
            raise SystemExit("the raster is too small for the requested length")
        for r in range(rows_per_block):
            # blocks alternate going north and going south, so consecutive blocks join
            j = r if block % 2 == 0 else rows_per_block - 1 - r
            y = y0 + j * step_m
            xa, xb = (bx, bx + leg_m) if r % 2 == 0 else (bx + leg_m, bx)
            for p in ((xa, y), (xb, y)):
                if pts:
                    total += float(np.hypot(p[0] - pts[-1][0], p[1] - pts[-1][1]))
                pts.append(p)
                if total >= length_m:
                    break
            if total >= length_m:
                break
        block += 1
    wp = np.array(pts, dtype=float)
    ok = bathy.valid_at(wp[:, 0], wp[:, 1])
    if not ok.all():
        raise SystemExit(f"{int((~ok).sum())} lawnmower waypoints over invalid bathymetry")
    return wp


def _time(fn, runs):
    times = []
    out = None
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return times, out


def _profile(fn, top=15) -> str:
    pr = cProfile.Profile()
    pr.enable()
    fn()
    pr.disable()
    buf = io.StringIO()
    pstats.Stats(pr, stream=buf).sort_stats("cumulative").print_stats(top)
    return buf.getvalue()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sample", default=None)
    ap.add_argument("--runs", type=int, default=7)
    ap.add_argument("--length-km", type=float, default=10.0)
    ap.add_argument("--vehicle", default="sparus2")
    ap.add_argument("--profile", action="store_true", help="print a cProfile of one replay per mode")
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "results" / "validate.json"))
    args = ap.parse_args(argv)

    from auvmission.terrain.bathymetry import Bathymetry
    from auvmission.mission.model import Mission
    from auvmission.planners.plan import SurveyPlan
    from auvmission.predive.validate import validate
    from auvmission.vehicle.profile import load_vehicle

    sample = sample_path(args.sample)
    t0 = time.perf_counter()
    bathy = Bathymetry.open(sample)
    load_s = time.perf_counter() - t0
    vehicle = load_vehicle(args.vehicle)
    wp = lawnmower(bathy, args.length_km * 1000.0)
    plan = SurveyPlan(wp, bathy.crs, planner="lawnmower", vehicle=vehicle.name,
                      bathymetry_sha256=bathy.sha256)
    print(f"{sample.name} {bathy.cols} x {bathy.rows} cells of {bathy.cell_size:.2f} m "
          f"(loaded in {load_s:.2f} s); plan {len(wp)} waypoints, {plan.length_m:.0f} m", flush=True)

    rows = []
    for mode in ("depth", "altitude"):
        t0 = time.perf_counter()
        mission = Mission.from_plan(plan, vehicle, bathy, vertical_mode=mode)
        build_s = time.perf_counter() - t0
        times, rep = _time(lambda: validate(mission, bathy, vehicle), args.runs)
        med = statistics.median(times)
        row = {
            "vertical_mode": mode,
            "mission_waypoints": len(mission.waypoints),
            "mission_build_s": build_s,
            "samples": rep.totals["samples"],
            "distance_m": rep.totals["distance_m"],
            "verdict": rep.verdict,
            "errors": len(rep.errors),
            "warnings": len(rep.warnings),
            "rules_fired": sorted(rep.rules_fired()),
            "runs": args.runs,
            "times_s": times,
            "median_s": med,
            "min_s": min(times),
            "goal_s": 1.0,
            "under_goal": med < 1.0,
        }
        rows.append(row)
        print(f"{mode:8} {row['mission_waypoints']:4d} waypoints, {row['samples']} samples, "
              f"{row['distance_m']:.0f} m, {rep.verdict} ({row['errors']} errors, "
              f"{row['warnings']} warnings): validate median {med * 1000:.0f} ms "
              f"(min {min(times) * 1000:.0f} ms, {args.runs} runs)", flush=True)
        if args.profile:
            print(_profile(lambda: validate(mission, bathy, vehicle)))

    results = {
        "benchmark": "validate() replay of a ~10 km lawnmower mission (median of runs; raster "
                     "load and mission build excluded)",
        "data": f"{sample.name} ({bathy.cols} x {bathy.rows} cells, {bathy.cell_size:.2f} m)",
        "vehicle": vehicle.name,
        "plan": {"waypoints": len(wp), "length_m": plan.length_m, "leg_m": LEG_M, "step_m": STEP_M},
        "raster_load_s": load_s,
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor(),
            "cpu_count": __import__("os").cpu_count(),
            "python": platform.python_version(),
            "numpy": np.__version__,
        },
        "rows": rows,
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(results, indent=1) + "\n")
    print(f"written {out}")


if __name__ == "__main__":
    main()
