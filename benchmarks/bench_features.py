"""Geometric feature extraction vs ``gdaldem`` slope + aspect + TRI on a 4096 x 4096 raster.

Builds a 4096 x 4096 float32 GeoTIFF by mirror-tiling the Duxbury-Hull sample (real relief,
seamless because each copy is mirrored), then times, median of ``--repeats`` runs:

* ``arrays``: :func:`auvmission.features.geometric.geometric_arrays` on the depth grid in memory
  (all five bands);
* ``tiled_file``: :func:`~auvmission.features.geometric.write_geometric_tiled`, file to file
  (scan, tiled read with halo, compute, deflate-compressed 5-band GeoTIFF);
* ``tiled_file_uncompressed``: the same writing an uncompressed GeoTIFF, as gdaldem does;
* ``gdaldem slope -alg Horn``, ``gdaldem aspect -alg Horn`` and ``gdaldem TRI -alg Wilson`` on the
  same file (uncompressed GeoTIFF outputs, gdaldem's default).

Writes ``benchmarks/results/features.json`` (``files``: the sizes of our two outputs and the
layout of the compressed one) and prints each ratio ours / (sum of the three gdaldem runs). Needs
``gdaldem`` on the PATH (Debian: ``apt-get install -y gdal-bin``); without it only our timings
are recorded.

    python benchmarks/bench_features.py [--size 4096] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np
import rasterio

from auvmission.features.geometric import geometric_arrays, write_geometric_tiled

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


def median_time(fn, repeats: int) -> tuple[float, list]:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), [round(x, 4) for x in times]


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

        ours = {}
        ours["arrays_s"], ours["arrays_runs"] = median_time(
            lambda: geometric_arrays(depth, res, res), args.repeats)
        out = tmp / "features.tif"
        ours["tiled_file_s"], ours["tiled_file_runs"] = median_time(
            lambda: write_geometric_tiled(src, out, overwrite=True, progress=False), args.repeats)
        with rasterio.open(out) as ds:
            prof = ds.profile
        files = {"tiled_file_bytes": out.stat().st_size,
                 "tiled_file_layout": {k: prof.get(k) for k in
                                       ("compress", "interleave", "blockxsize", "blockysize")}}
        ours["tiled_file_uncompressed_s"], ours["tiled_file_uncompressed_runs"] = median_time(
            lambda: write_geometric_tiled(src, out, overwrite=True, progress=False, compress=None),
            args.repeats)
        result["ours"] = ours
        files["tiled_file_uncompressed_bytes"] = out.stat().st_size
        result["files"] = files
        print(f"ours: arrays {ours['arrays_s']:.3f} s, tiled file {ours['tiled_file_s']:.3f} s "
              f"(deflate), {ours['tiled_file_uncompressed_s']:.3f} s (uncompressed)")

        if gdaldem:
            result["gdaldem"] = {"version": gdal_version(gdaldem.replace("gdaldem", "gdalinfo"))}
            total = 0.0
            for name, alg in GDALDEM.items():
                dst = tmp / f"gdaldem_{name}.tif"

                def run(alg=alg, dst=dst):
                    subprocess.run([gdaldem, *alg, "-q", str(src), str(dst)], check=True,
                                   timeout=600)

                t, runs = median_time(run, args.repeats)
                result["gdaldem"][f"{name}_s"] = t
                result["gdaldem"][f"{name}_runs"] = runs
                total += t
                print(f"gdaldem {' '.join(alg)}: {t:.3f} s")
            result["gdaldem"]["sum_s"] = total
            result["ratio"] = {
                "arrays_over_gdaldem_sum": ours["arrays_s"] / total,
                "tiled_file_over_gdaldem_sum": ours["tiled_file_s"] / total,
                "tiled_file_uncompressed_over_gdaldem_sum":
                    ours["tiled_file_uncompressed_s"] / total,
            }
            print(f"gdaldem sum: {total:.3f} s")
            for k, v in result["ratio"].items():
                print(f"ratio {k}: {v:.3f}")
        else:
            result["gdaldem"] = None
            print("gdaldem not found (apt-get install -y gdal-bin); only our timings recorded")
    result["machine"]["load_avg_end"] = os.getloadavg()
    out_path = Path(args.output)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    out_path.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
