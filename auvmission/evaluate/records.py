"""Typed records of an evaluation: one per planner run, one per random transect, the baseline.

Each record is what one task produces (see :mod:`.runner`), what ``results.json`` stores (its
``to_dict``) and what a saved file is read back into (``from_dict``), so the JSON, the tables
and the figures all come from one place.

``metrics`` are the paper's metrics in the planner's own feature space (the k-means centres and
mixture it optimised against: *in-sample*); ``held_out`` are the per-fit scores of
:meth:`auvmission.featurespace.heldout.HeldOutFits.score` on independent fits (``None`` when not scored).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields

import numpy as np

from ..core.io import jsonable

#: Name of the baseline column.
BASELINE = "L_B"
#: Metrics every path record carries (in-sample), plus the run's wall time.
METRIC_KEYS = ("m_pd", "m_sd", "m_k", "m_c", "m_h", "length_m", "n_samples")


def _from(cls, d: dict):
    names = {f.name for f in fields(cls)}
    return cls(**{k: v for k, v in d.items() if k in names})


@dataclass
class RunRecord:
    """One run of one planner (itself the best of ``restarts`` starts)."""

    planner: str
    run: int
    seed: int
    params: dict = field(default_factory=dict)
    iterations_limit: int | None = None
    time_limit_s: float | None = None
    restarts: int = 1
    ok: bool = False
    status: str = "failed"
    error: str | None = None
    traceback: str | None = None
    metrics: dict | None = None
    held_out: dict | None = None
    iterations: int | None = None
    wall_s: float = 0.0
    restart_m_k: list | None = None
    waypoints: list | None = None

    def to_dict(self) -> dict:
        return jsonable(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> "RunRecord":
        return _from(cls, d)

    @property
    def path(self) -> np.ndarray | None:
        return None if not self.waypoints else np.asarray(self.waypoints, dtype=float)


@dataclass
class TransectRecord:
    """One random straight transect of the budget's length."""

    metrics: dict
    waypoints: list
    held_out: dict | None = None

    def to_dict(self) -> dict:
        return jsonable(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> "TransectRecord":
        return _from(cls, d)

    @property
    def path(self) -> np.ndarray:
        return np.asarray(self.waypoints, dtype=float)


@dataclass
class BaselineRecord:
    """The random transects whose mean metrics are L_B."""

    seed: int
    n_requested: int
    ok: bool = False
    error: str | None = None
    traceback: str | None = None
    transects: list = field(default_factory=list)  # TransectRecord
    wall_s: float = 0.0
    planner: str = BASELINE

    @property
    def n(self) -> int:
        return len(self.transects)

    def to_dict(self) -> dict:
        d = jsonable({k: v for k, v in asdict(self).items() if k != "transects"})
        d["transects"] = [t.to_dict() for t in self.transects]
        d["n"] = self.n
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "BaselineRecord":
        rec = _from(cls, {k: v for k, v in d.items() if k != "transects"})
        rec.transects = [TransectRecord.from_dict(t) for t in d.get("transects") or []]
        return rec


def path_records(runs, baseline):
    """Every record with a scored path: the successful runs, then the transects."""
    return [r for r in runs if r.ok and r.waypoints] + list(baseline.transects)
