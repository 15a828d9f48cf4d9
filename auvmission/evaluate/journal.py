"""The record of every finished task of an evaluation, written as the tasks finish.

``tasks.json`` in the results folder: each finished task's record under a key made of the task
(planner, run, seed, limits, parameters) and the digest of its problem (site, budget, features,
vehicle, field), rewritten atomically (a temporary file, then a rename) after every task, so an
interrupted evaluation keeps every task that finished. A resumed evaluation takes the records
whose key it would compute again and runs only the rest; a task that failed is run again.
"""

from __future__ import annotations

import json
from pathlib import Path

from .. import __version__
from ..errors import InputError
from ..io import atomic_write, jsonable
from .records import BASELINE, BaselineRecord, RunRecord

#: File name of the journal in a results folder.
JOURNAL = "tasks.json"
KIND = "auvmission-evaluation-tasks"


def record_from_dict(d: dict):
    """A RunRecord or BaselineRecord from its ``to_dict``."""
    return BaselineRecord.from_dict(d) if d.get("planner") == BASELINE else RunRecord.from_dict(d)


def entry_key(fingerprint: str, task_key: dict) -> str:
    return fingerprint[:16] + ":" + json.dumps(task_key, sort_keys=True, separators=(",", ":"))


class Journal:
    """``path``: the journal file; ``resume``: start from the records already in it (else it is
    started anew)."""

    def __init__(self, path, resume: bool = False):
        self.path = Path(path)
        self.entries: dict = {}
        if resume and self.path.exists():
            try:
                d = json.loads(self.path.read_text())
                if d.get("kind") != KIND:
                    raise ValueError(f"kind {d.get('kind')!r}")
                self.entries = dict(d["tasks"])
            except (OSError, ValueError, KeyError, TypeError) as exc:
                text = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
                raise InputError(f"{self.path}: not a task record of an evaluation ({text}); "
                                 "run without --resume (with --overwrite) to start again") from None
        self.resumed = 0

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
