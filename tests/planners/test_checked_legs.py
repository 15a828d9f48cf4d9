"""Every leg of every planner's returned path was checked by the problem's Constraints, with the
heading the vehicle arrives on (the turn included), and passed: no planner goes around them."""

from __future__ import annotations

import numpy as np
import pytest

from auvmission.motion.legs import angle_diff, incoming_headings
from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner, planner_names
from auvmission.planners.rrt import InfoRRT
from auvmission.terrain.synthetic import make_site


def unchecked_legs(passed, path):
    """Indices of the legs of ``path`` that no passing check in ``passed`` covers (same ends,
    and the same incoming heading unless the leg is the first)."""
    seen = {}
    for p0s, p1s, hs in passed:
        for a, b, h in zip(np.round(p0s, 6), np.round(p1s, 6), hs):
            seen.setdefault((tuple(a), tuple(b)), []).append(h)
    heads = incoming_headings(path)
    out = []
    for i, (a, b) in enumerate(zip(np.round(path[:-1], 6), np.round(path[1:], 6))):
        hs = np.asarray(seen.get((tuple(a), tuple(b)), []), dtype=float)
        if not len(hs):
            out.append(i)
        elif not np.isnan(heads[i]):
            # a check without a heading does not cover the turn
            if not (np.isfinite(hs) & (angle_diff(hs, heads[i]) < 1e-6)).any():
                out.append(i)
    return out


@pytest.fixture(scope="module")
def problems(crop_path):
    site = make_site(rows=120, cols=120, seed=0)
    return {"synthetic": build_problem(site.bathymetry, "sparus2", 500.0),
            "crop": build_problem(crop_path, "sparus2", 800.0)}


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("site", ["synthetic", "crop"])
@pytest.mark.parametrize("name", planner_names())
def test_every_returned_leg_was_checked(problems, name, site, seed):
    problem = problems[site]
    planner = get_planner(name)
    with problem.constraints.recording() as passed:
        res = planner.plan(problem, Termination(max_iterations=planner.checks.iterations),
                           seed=seed)
    assert len(res.path) >= 2
    assert unchecked_legs(passed, res.path) == []


class _Sloppy(InfoRRT):
    """A planner that appends a leg it never checked (the check below must catch it)."""

    name = "sloppy"

    def _plan(self, problem, stop, rng):
        res = super()._plan(problem, stop, rng)
        # 1 m straight on: a leg every check passes (the finished path's check with the turn
        # arcs keeps it), which the search never checked
        u = (res.path[-1] - res.path[-2]) / np.hypot(*(res.path[-1] - res.path[-2]))
        res.path = np.vstack([res.path, res.path[-1] + u])
        return res


def test_an_unchecked_leg_is_caught(problems):
    problem = problems["synthetic"]
    with problem.constraints.recording() as passed:
        res = _Sloppy().plan(problem, Termination(max_iterations=100), seed=0)
    assert unchecked_legs(passed, res.path) == [len(res.path) - 2]
    # a leg checked without its incoming heading does not count either
    path = res.path[:-1]
    stripped = [(a, b, np.full(len(h), np.nan)) for a, b, h in passed]
    missing = unchecked_legs(stripped, path)
    assert missing and 0 not in missing
