"""Geometric feature extraction vs ``gdaldem`` slope + aspect + TRI on a 4096 x 4096 raster.

Builds a 4096 x 4096 float32 GeoTIFF by mirror-tiling the Duxbury-Hull sample (real relief,
seamless because each copy is mirrored), then times, median of ``--repeats`` runs taken in
rotation (one run of each job per round, so a change of load touches all of them alike), after
one warm-up run of each:

* ``arrays``: :func:`auvmission.terrain.features.geometric.geometric_arrays` on the depth grid in memory
  (all five bands);
* ``tiled_file``: :func:`~auvmission.terrain.features.geometric.write_geometric_tiled`, file to file
  (scan, tiled read with halo, compute, deflate-compressed 5-band GeoTIFF), with the compiled
  passes of :mod:`auvmission.terrain.features.compiled` (the path wherever numba is loaded: ``plan``,
  ``evaluate``, ``campaign``, and any raster of ``compiled.MIN_CELLS`` cells or more);
* ``tiled_file_numpy``: the same with the numpy passes (where numba is not installed, and what
  ``auvmission features`` runs on a raster too small to repay loading numba; ``default_path``
  in the results says which one a fresh process takes at this size);
* ``tiled_file_uncompressed``: the compiled path writing an uncompressed GeoTIFF, as gdaldem does;
* ``cli``: ``python -m auvmission features SRC -o OUT --overwrite`` in a fresh process, start-up
  and imports included (gdaldem's runs are fresh processes too);
* ``gdaldem slope -alg Horn``, ``gdaldem aspect -alg Horn`` and ``gdaldem TRI -alg Wilson`` on the
  same file (uncompressed GeoTIFF outputs, gdaldem's default).

Every job is timed twice per round (``--outputs both``): replacing the output files of its
previous run (the filesystem frees the old file inside the timing, as on a rerun with
``--overwrite``) and writing new ones (the old outputs deleted before the timed run).

Writes ``benchmarks/results/features.json`` (``files``: the sizes of our two outputs and the
layout of the compressed one; ``modes``: medians, runs and ratios per output mode) and prints
each ratio ours / (sum of the three gdaldem runs). Needs
``gdaldem`` on the PATH (Debian: ``apt-get install -y gdal-bin``); without it only our timings
are recorded.

    python benchmarks/bench_features.py [--size 4096] [--repeats 5] [--outputs both]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rasterio

from auvmission.terrain.features import compiled
from auvmission.terrain.features.geometric import geometric_arrays, write_geometric_tiled

ROOT = Path(__file__).resolve().parent.parent
SAMPLE = ROOT / "samples" / "duxbury_hull_5m.tif"
GDALDEM = {
    "slope": ["slope", "-alg", "Horn"],
    "aspect": ["aspect", "-alg", "Horn"],
    "tri": ["TRI", "-alg", "Wilson"],
}


def build_raster(path: Path, size: int) -> None:
    """Mirror-tile the sample to ``size`` x ``size`` cells (elevations, nodata -9999)."""
    with rasterio.open(SAMPLE) as src:
        z = src.read(1, masked=True).filled(np.nan).astype(np.float32)
        crs, t = src.crs, src.transform
    block = np.block([[z, z[:, ::-1]], [z[::-1], z[::-1, ::-1]]])
    reps = (-(-size // block.shape[0]), -(-size // block.shape[1]))
    big = np.tile(block, reps)[:size, :size]
    big = np.where(np.isfinite(big), big, -9999.0).astype(np.float32)
    with rasterio.open(path, "w", driver="GTiff", width=size, height=size, count=1,
                       dtype="float32", crs=crs, transform=t, nodata=-9999.0, tiled=True,
                       blockxsize=256, blockysize=256) as dst:
        dst.write(big, 1)


def gdal_version(exe: str) -> str:
    try:
        return subprocess.run([exe, "--version"], capture_output=True, text=True,
                              timeout=30).stdout.strip()
    except OSError:
        return "unknown"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=4096, help="raster side in cells (default 4096)")
    ap.add_argument("--repeats", type=int, default=5, help="runs per timing (default 5)")
    ap.add_argument("--outputs", choices=("overwrite", "new", "both"), default="both",
                    help="overwrite: each run replaces the previous run's output files (the "
                         "filesystem frees them inside the timing); new: they are deleted "
                         "before the timed run; both (default)")
    ap.add_argument("-o", "--output",
                    default=str(Path(__file__).parent / "results" / "features.json"))
    args = ap.parse_args(argv)

    gdaldem = shutil.which("gdaldem")
    result = {
        "benchmark": "geometric features vs gdaldem slope + aspect + TRI (Wilson)",
        "raster": {"size": [args.size, args.size], "cells": args.size * args.size,
                   "source": "samples/duxbury_hull_5m.tif mirror-tiled", "dtype": "float32"},
        "repeats": args.repeats,
        "machine": {"cpus": len(os.sched_getaffinity(0)), "platform": platform.platform(),
                    "python": platform.python_version(), "numpy": np.__version__,
                    "rasterio": rasterio.__version__, "rasterio_gdal": rasterio.__gdal_version__,
                    "load_avg_start": os.getloadavg()},
    }
    with tempfile.TemporaryDirectory(prefix="bench_features_") as tmp:
        tmp = Path(tmp)
        src = tmp / "bathy.tif"
        build_raster(src, args.size)
        with rasterio.open(src) as ds:
            z = ds.read(1).astype(np.float64)
            res = abs(ds.transform.a)
        z[z == -9999.0] = np.nan
        depth = -z
        depth[~(depth > 0)] = np.nan
        del z

        out = tmp / "features.tif"
        out_numpy = tmp / "features_numpy.tif"
        out_none = tmp / "features_none.tif"
        out_cli = tmp / "features_cli.tif"
        cells = args.size * args.size
        result["default_path"] = {
            "fresh_process": "compiled" if compiled.use_for(cells) else "numpy",
            "numba_loaded": "compiled" if compiled.AVAILABLE else "numpy",
            "min_cells": compiled.MIN_CELLS,
        }

        def tiled(path, path_kind="compiled", **kw):
            # the compute path chosen explicitly: compiled (as wherever numba is loaded) or numpy
            saved = compiled.AVAILABLE, compiled.MIN_CELLS
            if path_kind == "numpy":
                compiled.AVAILABLE = False
            else:
                compiled.MIN_CELLS = 0
            try:
                write_geometric_tiled(src, path, overwrite=True, progress=False, **kw)
            finally:
                compiled.AVAILABLE, compiled.MIN_CELLS = saved

        jobs = {
            "arrays": lambda: geometric_arrays(depth, res, res),
            "tiled_file": lambda: tiled(out),
            "tiled_file_numpy": lambda: tiled(out_numpy, "numpy"),
            "tiled_file_uncompressed": lambda: tiled(out_none, compress=None),
            # the command a user runs, in a fresh process (start-up, imports, the default path)
            "cli": lambda: subprocess.run(
                [sys.executable, "-m", "auvmission", "features", str(src), "-o", str(out_cli),
                 "--overwrite", "--no-progress"], check=True, timeout=600,
                capture_output=True, cwd=ROOT),
        }
        if not compiled.AVAILABLE:
            del jobs["tiled_file_numpy"]  # the same as tiled_file here
        outputs = {"tiled_file": [out], "tiled_file_numpy": [out_numpy],
                   "tiled_file_uncompressed": [out_none], "cli": [out_cli]}
        if gdaldem:
            for name, alg in GDALDEM.items():
                dst = tmp / f"gdaldem_{name}.tif"

                def run(alg=alg, dst=dst):
                    subprocess.run([gdaldem, *alg, "-q", str(src), str(dst)], check=True,
                                   timeout=600)

                jobs[f"gdaldem_{name}"] = run
                outputs[f"gdaldem_{name}"] = [dst]
        modes = ("overwrite", "new") if args.outputs == "both" else (args.outputs,)
        for job in jobs.values():  # warm-up: compile, page cache, first outputs
            job()
        timings = {mode: {name: [] for name in jobs} for mode in modes}
        for _ in range(args.repeats):
            for mode in modes:
                for name, job in jobs.items():
                    if mode == "new":
                        for f in outputs.get(name, []):
                            f.unlink(missing_ok=True)
                    t0 = time.perf_counter()
                    job()
                    timings[mode][name].append(time.perf_counter() - t0)

        with rasterio.open(out) as ds:
            prof = ds.profile
        result["files"] = {
            "tiled_file_bytes": out.stat().st_size,
            "tiled_file_layout": {k: prof.get(k) for k in
                                  ("compress", "interleave", "blockxsize", "blockysize")},
            "tiled_file_uncompressed_bytes": out_none.stat().st_size,
        }
        if gdaldem:
            result["gdaldem_version"] = gdal_version(gdaldem.replace("gdaldem", "gdalinfo"))
        else:
            print("gdaldem not found (apt-get install -y gdal-bin); only our timings recorded")
        result["modes"] = {}
        for mode in modes:
            med = {name: float(np.median(ts)) for name, ts in timings[mode].items()}
            entry = {"median_s": med,
                     "runs_s": {k: [round(x, 4) for x in v] for k, v in timings[mode].items()}}
            print(f"outputs {mode}: " + ", ".join(f"{k} {v:.3f} s" for k, v in med.items()
                                                   if not k.startswith("gdaldem")))
            if gdaldem:
                total = sum(med[f"gdaldem_{name}"] for name in GDALDEM)
                entry["gdaldem_sum_s"] = total
                entry["ratio"] = {f"{k}_over_gdaldem_sum": v / total for k, v in med.items()
                                  if not k.startswith("gdaldem")}
                print("  gdaldem " + ", ".join(f"{name} {med['gdaldem_' + name]:.3f} s"
                                               for name in GDALDEM) + f"; sum {total:.3f} s")
                for k, v in entry["ratio"].items():
                    print(f"  ratio {k}: {v:.3f}")
            result["modes"][mode] = entry
    result["machine"]["load_avg_end"] = os.getloadavg()
    out_path = Path(args.output)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
