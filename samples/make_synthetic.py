"""Regenerate the synthetic sample site: ``synthetic_site.tif`` and ``synthetic_habitat.tif``.

    python samples/make_synthetic.py [--seed 0] [--rows 200] [--cols 200] [--overwrite]

The files are deterministic for a given seed and size (see ``auvmission/terrain/synthetic.py``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from auvmission.core.io import check_output
from auvmission.terrain.synthetic import make_site

HERE = Path(__file__).resolve().parent


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rows", type=int, default=200)
    ap.add_argument("--cols", type=int, default=200)
    ap.add_argument("--cell-size-m", type=float, default=5.0)
    ap.add_argument("--out", type=Path, default=HERE, help="folder (default: samples/)")
    ap.add_argument("--overwrite", action="store_true", help="replace existing files")
    args = ap.parse_args(argv)
    site = make_site(rows=args.rows, cols=args.cols, cell_size_m=args.cell_size_m, seed=args.seed)
    bathy = args.out / "synthetic_site.tif"
    habitat = args.out / "synthetic_habitat.tif"
    check_output(bathy, args.overwrite)
    check_output(habitat, args.overwrite)
    site.bathymetry.save(bathy, overwrite=args.overwrite)
    site.save_habitat(habitat, overwrite=args.overwrite)
    fractions = ", ".join(f"{k} {100 * v:.1f} %" for k, v in site.class_fractions().items())
    lo, hi = site.bathymetry.depth_range()
    print(f"wrote {bathy} and {habitat}: {args.rows} x {args.cols} cells of {args.cell_size_m:g} m, "
          f"seed {args.seed}, depth {lo:.1f}-{hi:.1f} m; classes: {fractions}")


if __name__ == "__main__":
    main()
