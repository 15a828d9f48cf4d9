"""The record of every finished task of an evaluation, written as the tasks finish.

``tasks.json`` in the results folder: each finished task's record under a key made of the task
(planner, run, seed, limits, parameters) and the digest of its problem (site, budget, features,
vehicle, field), rewritten atomically (a temporary file, then a rename) after every task, so an
interrupted evaluation keeps every task that finished. A resumed evaluation takes the records
whose key it would compute again and runs only the rest; a task that failed is run again.
"""

from __future__ import annotations

import json
import math
from dataclasses import MISSING, fields
from pathlib import Path

from .. import __version__
from ..core.errors import InputError
from ..core.io import atomic_write, jsonable
from .records import BASELINE, BaselineRecord, RunRecord, TransectRecord

#: File name of the journal in a results folder.
JOURNAL = "tasks.json"
KIND = "auvmission-evaluation-tasks"


def record_from_dict(d: dict):
    """A RunRecord or BaselineRecord from its ``to_dict``."""
    return BaselineRecord.from_dict(d) if d.get("planner") == BASELINE else RunRecord.from_dict(d)


def entry_key(fingerprint: str, task_key: dict) -> str:
    return fingerprint[:16] + ":" + json.dumps(task_key, sort_keys=True, separators=(",", ":"))


#: The JSON types of the annotations records use (bool is no int, as in JSON).
_TYPES = {"str": (str,), "int": (int,), "float": (int, float), "bool": (bool,), "dict": (dict,),
          "list": (list,), "None": (type(None),)}
_NAMES = {"str": "a string", "int": "an integer", "float": "a number", "bool": "true or false",
          "dict": "an object", "list": "a list", "None": "null"}
_FIX = ("delete that record from the file (its task is then run again) or run without --resume "
        "(with --overwrite) to start again")


def _kind(v) -> str:
    """A JSON value's kind, as messages name it."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "a boolean"
    return {str: "a string", int: "a number", float: "a number", list: "a list",
            dict: "an object"}.get(type(v), type(v).__name__)


def _numbers_or_null(v) -> bool:
    """Whether ``v`` holds only numbers (or null, a non-finite value), in lists and objects."""
    if v is None:
        return True
    if isinstance(v, bool):
        return False
    if isinstance(v, (int, float)):
        return True
    if isinstance(v, list):
        return all(_numbers_or_null(x) for x in v)
    if isinstance(v, dict):
        return all(_numbers_or_null(x) for x in v.values())
    return False


def _is_path(v) -> bool:
    """A path's waypoints: [[x, y], ...], finite numbers."""
    return isinstance(v, list) and all(
        isinstance(p, list) and len(p) == 2 and all(
            isinstance(c, (int, float)) and not isinstance(c, bool) and math.isfinite(c)
            for c in p) for p in v)


def _check_fields(cls, d: dict, at: str) -> None:
    """Every field of ``cls`` that ``d`` must hold is there, and each has its declared type."""
    for f in fields(cls):
        if f.name not in d:
            if f.default is MISSING and f.default_factory is MISSING:
                raise ValueError(f"{at}has no {f.name!r}")
            continue
        names = [t.strip() for t in str(f.type).split("|")]
        allowed = [_TYPES.get(t) for t in names]
        if None in allowed:  # a type the records do not use: not checked
            continue
        v = d[f.name]
        types = tuple(t for ts in allowed for t in ts)
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise ValueError(f"{at}{f.name!r} is {_kind(v)}, not "
                             f"{' or '.join(_NAMES[t] for t in names)}")


def check_record(d) -> None:
    """ValueError saying what is wrong with a journal record (a dict from ``to_dict``) that
    :func:`record_from_dict` could not read, or that the results could not use."""
    if not isinstance(d, dict):
        raise ValueError(f"it is {_kind(d)}, not an object")
    if "ok" in d and not isinstance(d["ok"], bool):
        raise ValueError(f"'ok' is {_kind(d['ok'])}, not true or false")
    if not d.get("ok"):
        return  # a failed task is run again: its record is not read
    baseline = d.get("planner") == BASELINE
    _check_fields(BaselineRecord if baseline else RunRecord, d, "")
    if baseline:
        for k, t in enumerate(d.get("transects") or []):
            at = f"transects[{k}] "
            if not isinstance(t, dict):
                raise ValueError(f"{at}is {_kind(t)}, not an object")
            _check_fields(TransectRecord, t, at)
            _check_values(t, at)
    else:
        # the results read a finished run's metrics (results.py): null there cannot be used
        if not isinstance(d.get("metrics"), dict):
            raise ValueError(f"'metrics' is {_kind(d.get('metrics'))}; a finished run has its "
                             "metrics")
        _check_values(d, "")


def _check_values(d: dict, at: str) -> None:
    for key in ("metrics", "held_out", "restart_m_k"):
        if not _numbers_or_null(d.get(key)):
            raise ValueError(f"{at}{key!r} holds something else than numbers")
    if d.get("waypoints") is not None and not _is_path(d["waypoints"]):
        raise ValueError(f"{at}'waypoints' is not a list of [x, y] numbers")


class Journal:
    """``path``: the journal file; ``resume``: start from the records already in it (else it is
    started anew). A journal that cannot be resumed is refused whole, with an InputError naming
    the file (and the record): resuming from part of it would silently run again, or keep,
    tasks other than those the user expects."""

    def __init__(self, path, resume: bool = False):
        self.path = Path(path)
        self.entries: dict = {}
        if resume and self.path.exists():
            self.entries = self._read()
        self.resumed = 0

    def _read(self) -> dict:
        def refuse(text):
            return InputError(f"{self.path}: not a task record of an evaluation ({text}); run "
                              "without --resume (with --overwrite) to start again")

        try:
            d = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, ValueError, RecursionError) as exc:  # UnicodeDecodeError included
            text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise refuse(text) from None
        if not isinstance(d, dict):
            raise refuse(f"it holds {_kind(d)}, not an object")
        if d.get("kind") != KIND:
            raise refuse(f"kind {d.get('kind')!r}")
        tasks = d.get("tasks")
        if not isinstance(tasks, dict):
            raise refuse(f"'tasks' is {_kind(tasks) if 'tasks' in d else 'missing'}, not an "
                         "object")
        for n, (key, rec) in enumerate(tasks.items()):
            try:
                check_record(rec)
            except ValueError as exc:
                short = key if len(key) <= 80 else key[:77] + "..."
                raise InputError(f"{self.path}: task record {n + 1} of {len(tasks)} ({short}) "
                                 f"cannot be resumed: {exc}; {_FIX}") from None
        return dict(tasks)

    def finished(self, key: str):
        """The record of a task that finished without error, or None."""
        e = self.entries.get(key)
        if not e or not e.get("ok"):
            return None
        self.resumed += 1
        return record_from_dict(e)

    def add(self, key: str, record) -> None:
        self.entries[key] = record.to_dict()
        self.write()

    def write(self) -> None:
        with atomic_write(self.path, overwrite=True) as fh:
            json.dump(jsonable({"kind": KIND, "auvmission_version": __version__,
                                "tasks": self.entries}), fh, allow_nan=False)
            fh.write("\n")
