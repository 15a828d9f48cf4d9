"""Encoding the whole Duxbury sample: fully convolutional pass vs patch-by-patch batches.

Trains the default network briefly on the Duxbury Hull 5 m raster (1125 x 661 cells) to get
realistic weights (the training time is reported too), then times
:func:`auvmission.terrain.features.encoded.encoded_features` (one fully convolutional pass in row strips)
and :func:`auvmission.terrain.features.encoded.encoded_features_patchwise` (4096-patch batches), median of
several runs, checks that they agree, and writes ``benchmarks/results/encoded.json``. Goal: the
default network encodes the whole sample in under 60 s on a 2-core CPU.

    python benchmarks/bench_encoded.py [--quick] [--threads 2] [--repeats 3]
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
from auvmission.terrain.features.encoded import (encoded_features, encoded_features_patchwise, get_config,
                                         train)

ROOT = Path(__file__).resolve().parent.parent
CANDIDATES = (ROOT / "samples" / "duxbury_hull_5m.tif",
              Path("/work/shared/data/duxbury_hull_5m.tif"))


def timed(fn, *args, repeats=3, **kwargs):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return out, float(np.median(times)), times


def main(argv=None):
    import torch

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--raster", default=None, help="bathymetry GeoTIFF (default: Duxbury sample)")
    ap.add_argument("--config", default="default", help="encoder configuration name")
    ap.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    ap.add_argument("--repeats", type=int, default=3, help="timed runs per method (median)")
    ap.add_argument("--train-epochs", type=int, default=2, help="brief training (default 2)")
    ap.add_argument("--train-patches", type=int, default=20000)
    ap.add_argument("--quick", action="store_true", help="a 200-row crop, one run (smoke test)")
    ap.add_argument("-o", "--output",
                    default=str(Path(__file__).parent / "results" / "encoded.json"))
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    path = Path(args.raster) if args.raster else next((p for p in CANDIDATES if p.exists()), None)
    if path is None:
        raise SystemExit("no Duxbury sample found; pass --raster")
    bathy = Bathymetry.open(path)
    if args.quick:
        bathy = Bathymetry.from_array(bathy.depth[:200], bathy.transform, bathy.crs,
                                      sha256=bathy.sha256)
        args.repeats = 1
    cfg = get_config(args.config)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    print(f"{path.name}: {bathy.cols} x {bathy.rows} cells, config {args.config}, "
          f"{args.threads} threads, {device}", flush=True)

    t0 = time.perf_counter()
    model = train(bathy, cfg, epochs=args.train_epochs, n_patches=args.train_patches, seed=0,
                  progress=False)
    train_s = time.perf_counter() - t0
    n_train = int(round(args.train_patches * 0.9))
    print(f"training: {len(model.history)} epochs of {n_train} patches in {train_s:.1f} s "
          f"(val MSE {model.history[0]['val_mse']:.4f} -> {model.history[-1]['val_mse']:.4f})",
          flush=True)

    fc, fc_s, fc_all = timed(encoded_features, bathy, model, repeats=args.repeats)
    print(f"fully convolutional: median {fc_s:.2f} s  {[round(t, 2) for t in fc_all]}", flush=True)
    pw, pw_s, pw_all = timed(encoded_features_patchwise, bathy, model, repeats=args.repeats,
                             batch_size=4096)
    print(f"patch by patch (4096): median {pw_s:.2f} s  {[round(t, 2) for t in pw_all]}",
          flush=True)
    ok = pw.valid
    same_mask = bool(np.array_equal(fc.valid, ok))
    diff = np.abs(fc.data[:, ok] - pw.data[:, ok]).max(axis=1)
    rel = float((diff / np.maximum(np.abs(pw.data[:, ok]).max(axis=1), 1e-12)).max())
    speedup = pw_s / fc_s
    result = {
        "raster": path.name, "cols": bathy.cols, "rows": bathy.rows,
        "cells_encoded": int(ok.sum()), "config": args.config, "config_values": cfg.to_dict(),
        "device": device, "torch": torch.__version__, "threads": args.threads,
        "cpu": platform.processor() or platform.machine(), "cpu_count": os.cpu_count(),
        "train": {"epochs": len(model.history), "patches": n_train, "seconds": train_s,
                  "val_mse_first": model.history[0]["val_mse"],
                  "val_mse_last": model.history[-1]["val_mse"]},
        "fully_convolutional_s": fc_s, "fully_convolutional_runs_s": fc_all,
        "patchwise_s": pw_s, "patchwise_runs_s": pw_all, "patchwise_batch_size": 4096,
        "speedup": speedup, "max_rel_err": rel, "same_nan_mask": same_mask,
        "goal_s": 60.0, "meets_goal": fc_s < 60.0, "quick": bool(args.quick),
    }
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2) + "\n")
    print(f"speed-up {speedup:.1f}x (max relative difference {rel:.1e}, same NaN mask: "
          f"{same_mask}); goal < 60 s: {'met' if fc_s < 60 else 'NOT met'}; wrote {out}")


if __name__ == "__main__":
    main()
