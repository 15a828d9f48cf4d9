"""Informative starting position (the paper's "Find Starting Position"), constraint-aware.

The paper samples candidate starts, scores each by M_K of the points in its vicinity (the sum over
the K centres of the feature space of the minimum Mahalanobis distance to the features of any
point within a search radius; lower = the region already explains the feature space well) and
starts in the best region. It notes from its field trial that the chosen start may be one the
vehicle cannot usefully leave under its constraints. Here only candidates from which the vehicle
can actually leave are kept: at least :data:`MIN_EXITS` of :data:`N_HEADINGS` evenly spaced
headings of one expansion must pass ``motion_valid``.

The vicinity points are the feature space's seeded pool (``space.pool_xy_`` / ``pool_w_``), so the
score costs one k-d tree query and one ``minimum.reduceat``; each candidate's own feature is part
of its vicinity, so a radius smaller than the pool spacing still gives a finite score.

Default radius: ``min(budget / 4, 5 x expansion)`` — the region the vehicle covers in its first
few legs (500 m for the paper's 2500 m budget and 100 m legs).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from ..core.errors import InputError
from .base import NoFeasibleStart, blocked_site, fmt_counts
from .toolkit import objective_terms, pairwise_distances, unit

#: Headings tried from a candidate start, evenly spaced over the circle.
N_HEADINGS = 16
#: Of those, how many one-expansion legs must be feasible for the start to be kept.
MIN_EXITS = 3
#: Pool points used for the vicinity when the feature space has no pool locations.
FALLBACK_POOL = 5000


def default_radius_m(problem) -> float:
    """Search radius of the start's vicinity: ``min(budget / 4, 5 x expansion)`` (metres)."""
    return float(min(problem.budget_m / 4.0, 5.0 * problem.expansion_m))


def step_length_m(problem) -> float:
    """The expansion distance, never longer than the vehicle's maximum leg."""
    e = float(problem.expansion_m)
    max_leg = getattr(problem.vehicle, "max_leg_length_m", None)
    return float(min(e, max_leg)) if max_leg else e


def vicinity_scores(problem, xy, radius_m, rng=None) -> np.ndarray:
    """M_K of the pool points within ``radius_m`` of each location (and the location itself).

    Lower is more informative. ``inf`` where neither the location nor any pool point near it has
    features.
    """
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    space = problem.space
    centres, floor, weights = objective_terms(problem)
    pool_xy = getattr(space, "pool_xy_", None)
    pool_w = getattr(space, "pool_w_", None)
    if pool_xy is None or pool_w is None or len(pool_xy) == 0:
        pool_xy = problem.bathymetry.random_valid_xy(FALLBACK_POOL, np.random.default_rng(rng))
        pool_w = problem.features_w(pool_xy)
        ok = np.isfinite(pool_w).all(axis=1)
        pool_xy, pool_w = pool_xy[ok], pool_w[ok]
    pool_xy = np.asarray(pool_xy, dtype=float)
    pool_w = np.asarray(pool_w, dtype=float)

    def dist_to_centres(z):
        d = pairwise_distances(z, centres)
        return np.where(np.isfinite(d), d, np.inf)

    best = dist_to_centres(problem.features_w(xy))  # (n, K): the location's own feature
    if len(pool_xy):
        d_pool = dist_to_centres(pool_w)  # (N, K)
        lists = cKDTree(pool_xy).query_ball_point(xy, r=float(radius_m))
        lens = np.fromiter((len(v) for v in lists), dtype=np.int64, count=len(lists))
        has = np.flatnonzero(lens)
        if has.size:
            flat = np.concatenate([np.asarray(lists[i], dtype=np.int64) for i in has])
            offsets = np.concatenate([[0], np.cumsum(lens[has])[:-1]])
            mins = np.minimum.reduceat(d_pool[flat], offsets, axis=0)
            best[has] = np.minimum(best[has], mins)
    seen = np.isfinite(best).all(axis=1)
    best = np.minimum(best, floor[None, :])  # the features collected before lower every term
    return np.where(seen, np.where(seen[:, None], best, 0.0) @ weights, np.inf)


def leaving_headings(problem, xy, n_headings: int = N_HEADINGS, rng=None) -> int:
    """How many of ``n_headings`` one-expansion legs from ``xy`` pass the motion checks."""
    step = step_length_m(problem)
    off = 0.0 if rng is None else float(rng.uniform(0, 2 * math.pi / n_headings))
    b = off + np.arange(n_headings) * (2 * math.pi / n_headings)
    ends = np.asarray(xy, dtype=float)[None, :] + step * unit(b)
    ok = problem.constraints.motion_valid_many(np.asarray(xy, dtype=float), ends, heading_in=None,
                                               along_m=0.0)
    return int(np.count_nonzero(ok))


def choose_start(problem, rng, n_candidates: int = 200, radius_m: float | None = None,
                 min_exits: int = MIN_EXITS) -> np.ndarray:
    """The start of a plan: ``problem.start`` when given (validated when the problem was built),
    else the most informative candidate the vehicle can leave (see the module docstring).

    Raises :class:`~.base.NoFeasibleStart` naming the rejection counts when no candidate is
    feasible.
    """
    if problem.start is not None:
        return np.asarray(problem.start, dtype=float).reshape(2).copy()
    if n_candidates < 1:
        raise InputError("the number of start candidates must be at least 1")
    rng = np.random.default_rng(rng)
    radius = default_radius_m(problem) if radius_m is None else float(radius_m)
    if not (radius > 0 and math.isfinite(radius)):
        raise InputError(f"start search radius {radius_m!r}: must be a positive distance in metres")
    with problem.constraints.tally() as counts:
        cand = problem.random_valid_xy(n_candidates, rng)
        scores = vicinity_scores(problem, cand, radius, rng)
        order = np.argsort(scores, kind="stable")
        for i in order:
            if leaving_headings(problem, cand[i], rng=rng) >= min_exits:
                return cand[i].copy()
    blocked = blocked_site(problem)
    if blocked is not None:
        raise NoFeasibleStart(f"no feasible start: {blocked}")
    raise NoFeasibleStart(
        f"no feasible start: from none of {len(cand)} candidate starts can the vehicle fly at "
        f"least {min_exits} of {N_HEADINGS} headings of one {step_length_m(problem):g} m leg "
        f"(rejections: {fmt_counts(counts)}); use a vehicle with looser limits, a shorter "
        "--expansion or a larger area"
    )
