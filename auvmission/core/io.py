"""Atomic output: nothing a user already had is lost or half-written."""

from __future__ import annotations

import contextlib
import hashlib
import math
import os
import tempfile
from pathlib import Path

from .errors import InputError, OutputExistsError


def check_output(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Refuse an existing output unless ``overwrite``; refuse a missing parent folder."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise OutputExistsError(f"{p}: already exists; choose another path or pass --overwrite")
    if p.exists() and p.is_dir():
        raise InputError(f"{p}: is a folder; give a file path for the output")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"{p}: folder {parent} does not exist; create it first")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, overwrite: bool = False):
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success."""
    p = check_output(path, overwrite)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".part" + p.suffix, dir=p.parent or ".")
    os.close(fd)
    os.unlink(tmp)  # libraries such as rasterio want to create the file themselves
    try:
        yield Path(tmp)
        if not Path(tmp).exists():
            raise OSError(f"{p}: nothing was written")
        # Re-check right before the rename: the file may have appeared meanwhile.
        if p.exists() and not overwrite:
            raise OutputExistsError(f"{p}: already exists; choose another path or pass --overwrite")
        os.replace(tmp, p)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


@contextlib.contextmanager
def atomic_write(path: str | os.PathLike, overwrite: bool = False, mode: str = "w"):
    """Yield an open file beside ``path``; rename it onto ``path`` only on success."""
    with atomic_path(path, overwrite) as tmp:
        kwargs = {} if "b" in mode else {"encoding": "utf-8", "newline": ""}
        with open(tmp, mode, **kwargs) as fh:
            yield fh


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def jsonable(v):
    """JSON-safe copy: numpy scalars and arrays to Python, non-finite floats to None."""
    import numpy as np

    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return jsonable(v.tolist())
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (int, np.integer)):
        return int(v)
    if isinstance(v, (float, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    if v is None or isinstance(v, str):
        return v
    return str(v)
