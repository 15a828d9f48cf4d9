"""Shared by the benchmarks: where the Duxbury sample is, and git for the baseline checkouts."""

from __future__ import annotations

import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = (ROOT / "samples" / "duxbury_hull_5m.tif",
           ROOT.parent / "shared" / "data" / "duxbury_hull_5m.tif")


def sample_path(path=None) -> Path:
    """``path`` if given, else the bundled Duxbury sample."""
    if path:
        return Path(path)
    for p in SAMPLES:
        if p.exists():
            return p
    raise SystemExit("Duxbury sample not found; give --sample PATH")


def git(*args, cwd=ROOT) -> str:
    """``git ARGS`` in ``cwd`` (the checkout by default): its output, stripped."""
    return subprocess.run(["git", *args], cwd=cwd, check=True, capture_output=True,
                          text=True).stdout.strip()
