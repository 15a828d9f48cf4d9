"""Random straight transects: the paper's baseline L_B.

A transect is a straight line of the budget's length from a random state-valid start (the
problem's start when one is given) in a uniformly random direction. It is split into equal legs of
at most the expansion distance (and the vehicle's maximum leg), so every leg is a motion the other
planners could also have proposed. Lines are rejection-sampled in vectorised batches: first every
sample along the whole line (every half cell) must be state-valid, then the legs must pass
``Constraints.path_valid`` (rise, descent). No shorter line is ever substituted: when no line of
the budget's length fits, the planner reports failure with the rejection counts.

:func:`random_transects` draws the ``n`` (default 100) lines whose mean metrics are L_B.
"""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import InputError, PlanningError
from ..motion.legs import n_pieces, n_steps
from ..core.bounds import SAMPLES_PER_BATCH
from .base import (Checks, Param, Planner, PlanResult, Status, blocked_site, fmt_counts,
                   register)
from .start import step_length_m

#: Lines drawn and checked together (fewer when their samples would exceed
#: :data:`auvmission.core.bounds.SAMPLES_PER_BATCH`).
BATCH = 128
#: Default number of lines tried before giving up.
MAX_TRIES = 4000


def _line_waypoints(p0, bearing, length_m, leg_m):
    n_legs = int(n_pieces(length_m, leg_m))
    t = np.linspace(0.0, 1.0, n_legs + 1)
    d = np.array([math.sin(bearing), math.cos(bearing)]) * length_m
    wp = p0[None, :] + t[:, None] * d[None, :]
    wp[0] = p0
    return wp


def sample_transects(problem, n: int, rng, max_tries: int = MAX_TRIES, start=None, stop=None):
    """Up to ``n`` feasible straight transects of the budget's length.

    Returns ``(paths, tries, rejections)``: a list of (m, 2) waypoint arrays, the number of lines
    tried and a Counter of why lines were rejected (the first failing check of each).
    """
    rng = np.random.default_rng(rng)
    c = problem.constraints
    length = float(problem.budget_m)
    leg = step_length_m(problem)
    spacing = float(c.sample_spacing_m)
    m = int(n_steps(length, spacing)) + 1
    t = np.linspace(0.0, 1.0, m)
    paths: list = []
    tries = 0
    # every line's samples are held at once: a batch of long lines has fewer of them
    batch = int(max(1, min(BATCH, SAMPLES_PER_BATCH // m)))
    with c.tally() as why:
        while len(paths) < n and tries < max_tries and not (stop is not None and stop.timed_out()):
            b = min(batch, max_tries - tries)
            tries += b
            _batch(problem, c, b, rng, start, length, leg, t, m, paths, n)
    return paths, tries, why


def _batch(problem, c, b, rng, start, length, leg, t, m, paths, n):
    """Draw and check ``b`` lines; feasible ones are appended to ``paths`` (up to ``n``), the
    first failing check of each other line is counted by the constraints."""
    if start is None:
        p0 = problem.random_valid_xy(b, rng)
        if len(p0) < b:
            p0 = p0[rng.integers(0, len(p0), b)]
    else:
        p0 = np.repeat(np.asarray(start, dtype=float).reshape(1, 2), b, axis=0)
    bearing = rng.uniform(0.0, 2 * math.pi, b)
    d = np.column_stack([np.sin(bearing), np.cos(bearing)]) * length
    pts = p0[:, None, :] + t[None, :, None] * d[:, None, :]  # (b, m, 2)
    ok = c.state_valid(pts.reshape(-1, 2)).reshape(b, m)
    good = ok.all(axis=1)
    bad = np.flatnonzero(~good)
    if bad.size:
        first = np.argmax(~ok[bad], axis=1)
        c.count(c.state_reasons(pts[bad, first]))
    for i in np.flatnonzero(good):
        wp = _line_waypoints(p0[i], float(bearing[i]), length, leg)
        valid, failures = c.path_valid(wp)
        if valid:
            paths.append(wp)
            if len(paths) >= n:
                return
        else:
            c.count([failures[0][1]])


def random_transects(problem, n: int = 100, seed=0, max_tries: int | None = None) -> list:
    """``n`` random feasible transects of the budget's length over the area (ignoring the problem's
    start), for the L_B benchmark. Raises :class:`PlanningError` when none fits; returns fewer
    than ``n`` only when ``max_tries`` (default ``max(MAX_TRIES, 40 n)``) lines were not enough.
    """
    if n < 1:
        raise InputError("the number of random transects must be at least 1")
    tries = max(MAX_TRIES, 40 * n) if max_tries is None else int(max_tries)
    paths, tried, why = sample_transects(problem, n, seed, max_tries=tries)
    if not paths:
        raise PlanningError(
            f"no straight transect of {problem.budget_m:g} m fits the area under the vehicle's "
            f"limits in {tried} tries (rejections: {fmt_counts(why)}); lower --budget or use a "
            "larger area"
        )
    return paths


#: Line lengths tried per direction when the way back must fit too (fractions of the budget).
RETURN_FRACTIONS = np.linspace(1.0, 0.1, 46)


def _transects_with_return(problem, rng, max_tries, stop):
    """One straight line from the launch (or a random start) in a random direction, as long as
    the estimated way back to recovery still fits the budget after it: ``(paths, tries,
    rejections)`` as :func:`sample_transects` (the way back itself is added by the planner's
    contract)."""
    c = problem.constraints
    routes = problem.transit_router()
    leg = step_length_m(problem)
    budget = float(problem.budget_m)
    lengths = budget * RETURN_FRACTIONS
    tries = 0
    with c.tally() as why:
        while tries < max_tries and not (stop is not None and stop.timed_out()):
            tries += 1
            p0 = problem.start if problem.start is not None else problem.random_valid_xy(1, rng)[0]
            bearing = float(rng.uniform(0.0, 2 * math.pi))
            u = np.array([math.sin(bearing), math.cos(bearing)])
            fits = lengths + routes.to_go(p0[None, :] + lengths[:, None] * u) <= budget
            if not fits.any():
                c.count(["recovery_position"])
                continue
            wp = _line_waypoints(p0, bearing, float(lengths[int(np.argmax(fits))]), leg)
            valid, failures = c.path_valid(wp)
            if valid:
                return [wp], tries, why
            c.count([failures[0][1]])
    return [], tries, why


@register
class RandomTransect(Planner):
    """One random straight transect of the budget's length (the paper's L_B baseline); with a
    recovery point, as long as the way back still fits, the way back after it."""

    name = "transect"
    checks = Checks(iterations=1, beats_transects_on=None)  # it is the transects
    parameters = {
        "max_tries": Param(MAX_TRIES, "random lines tried before reporting failure", int, low=1,
                           high=10_000_000),
    }

    def reach_from_launch_m(self, problem) -> float:
        """From a launch, the line runs the whole budget (less, down to a tenth of it, when the
        way back must fit too, :data:`RETURN_FRACTIONS`): the water connected to the launch
        must reach that far (:func:`~auvmission.planners.feasibility.precheck`)."""
        if getattr(problem, "start", None) is None:
            return 0.0
        share = float(RETURN_FRACTIONS.min()) if problem.recover is not None else 1.0
        return share * float(problem.budget_m) * (1.0 - 1e-6)

    def _plan(self, problem, stop, rng) -> PlanResult:
        max_tries = self.params["max_tries"]
        x0, y0, x1, y1 = problem.bathymetry.bounds
        across = math.hypot(x1 - x0, y1 - y0)
        if problem.recover is None and problem.budget_m > across:
            # a straight line longer than the raster's diagonal leaves it, wherever it starts:
            # said at once instead of after max_tries lines of samples
            raise PlanningError(
                f"transect: a straight line of {problem.budget_m:g} m cannot fit on the raster, "
                f"{math.floor(across)} m across its diagonal; lower --budget to "
                f"{math.floor(across)} or less, or use another planner")
        if problem.recover is not None:
            paths, tries, why = _transects_with_return(problem, rng, max_tries, stop)
        else:
            paths, tries, why = sample_transects(problem, 1, rng, max_tries=max_tries,
                                                 start=problem.start, stop=stop)
        if not paths:
            status = "time limit reached" if stop.timed_out() else "failed"
            blocked = blocked_site(problem)
            if blocked is not None:
                raise PlanningError(f"transect: no straight line fits: {blocked}")
            raise PlanningError(
                f"transect: no straight line of {problem.budget_m:g} m fits the area under the "
                f"vehicle's limits in {tries} tries ({status}; rejections: {fmt_counts(why)}); "
                "lower --budget, give another --start or use a larger area"
            )
        path = paths[0]
        return PlanResult(path=path, status=Status.EXACT_SOLUTION, iterations=tries, reward=0.0,
                          info={"tries": tries})
