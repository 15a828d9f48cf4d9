"""The planners' toolkit: what every planner needs, written once.

* **Leg validity** goes through the problem's :class:`~auvmission.motion.constraints.Constraints`
  (``motion_valid`` for one leg, ``legs_valid`` for many independent legs, ``leg_codes`` to probe
  without counting); :func:`pieces_valid` checks long legs flown in pieces.
* **Sampling** along legs: :func:`auvmission.motion.legs.sample_legs` (re-exported) and
  :func:`leg_features`, the whitened features along many legs in one lookup.
* **Rewards**: :class:`AimPool`, the seeded pool of state-valid locations whose farthest-first
  reward against everything collected so far is kept current (one
  :class:`~auvmission.featurespace.reward.NearestTracker`), and :func:`centre_distances`, the distance of
  each k-means centre to the nearest of some features (the terms of M_K).
* **Collected before** (earlier dives of a campaign): :meth:`AimPool.draw` seeds every pool
  with the problem's ``collected`` features, and :func:`objective_terms` gives the centres, the
  floor their distances start from and their weights, so that every planner's M_K (and the
  objective it ranks by) counts what was collected before.
* **Angles**: :func:`auvmission.motion.legs.wrap`, :func:`~auvmission.motion.legs.clamp_turn` and
  :func:`planned_max_turn`, the sharpest turn a planner asks for on a leg: the constraints'
  limit less a relative :data:`TURN_MARGIN`, so rounding never fails a planned turn.
"""

from __future__ import annotations

import math

import numpy as np

from ..motion.legs import angle_diff, clamp_turn, sample_legs, unit, wrap
from ..featurespace import kernels as reward_kernels
from ..featurespace.reward import NearestTracker
from ..motion.turns import TURN_MARGIN, pieces_valid

__all__ = ["AimPool", "LazyAims", "TURN_MARGIN", "angle_diff", "centre_distances", "clamp_turn",
           "leg_features", "objective_terms", "pieces_valid", "planned_max_turn", "sample_legs",
           "unit", "wrap"]

#: Collected features added to a tracker per update (bounds the distance block).
COLLECT_BLOCK = 256


def objective_terms(problem):
    """``(centres (K, d), floor (K,), weights (K,))``: the problem's k-means centres, each one's
    distance to the features collected before (inf when none; a path's centre distances start
    from it) and its weight in the objective (ones unless the problem has centre weights)."""
    centres = np.asarray(problem.space.centres_w_, dtype=float)
    prior = getattr(problem, "prior_centre_distances", None)
    floor = prior(centres) if prior is not None else np.full(len(centres), np.inf)
    weights = (problem.centre_weight_vector() if hasattr(problem, "centre_weight_vector")
               else np.ones(len(centres)))
    return centres, floor, weights



def planned_max_turn(constraints, length_m):
    """The sharpest heading change (radians) a planner plans at the start of a leg of
    ``length_m``: the constraints' limit less :data:`TURN_MARGIN` of it."""
    m = constraints.max_turn_rad(length_m) * (1.0 - TURN_MARGIN)
    return float(m) if np.ndim(m) == 0 else m


def leg_features(problem, p0s, p1s, spacing_m, include_start: bool = False):
    """Whitened features along many legs, sampled every ``spacing_m``: ``(z (m, d), counts
    (n,))`` with the samples that have no features dropped (``counts`` counts the kept ones)."""
    pts, counts = sample_legs(p0s, p1s, spacing_m, include_start)
    z = problem.features_w(pts)
    good = np.isfinite(z).all(axis=1)
    leg = np.repeat(np.arange(len(counts)), counts)
    return z[good], np.bincount(leg[good], minlength=len(counts))


def centre_distances(z, centres) -> np.ndarray:
    """(K,) distance of each of the K ``centres`` to the nearest of the features ``z`` (m, d)
    (inf for every centre when ``z`` is empty): the terms of M_K."""
    z = np.asarray(z, dtype=float)
    if len(z) == 0:
        return np.full(len(centres), np.inf)
    return np.sqrt(((z[:, None, :] - centres[None, :, :]) ** 2).sum(-1).min(axis=0))


def pairwise_distances(a, b) -> np.ndarray:
    """(len(a), len(b)) exact Euclidean distances between whitened features."""
    return np.sqrt(((np.asarray(a)[:, None, :] - np.asarray(b)[None, :, :]) ** 2).sum(-1))


class AimPool:
    """A seeded pool of state-valid locations with features, and the farthest-first reward of
    each against the features collected so far (squared, kept current by one fast
    :class:`~auvmission.featurespace.reward.NearestTracker`), from which the planners draw their aims."""

    def __init__(self, xy, z):
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.z = np.asarray(z, dtype=float)
        self.tracker = NearestTracker(self.z, exact=False)
        self.prior_sq = self.tracker.sq.copy()

    @classmethod
    def draw(cls, problem, n: int, rng) -> "AimPool":
        """``n`` random state-valid locations of ``problem`` (rng draws), those with features."""
        xy = problem.random_valid_xy(int(n), rng)
        z = problem.features_w(xy)
        ok = np.isfinite(z).all(axis=1)
        return cls(xy[ok], z[ok]).seeded(problem)

    def seeded(self, problem) -> "AimPool":
        """This pool with the problem's features collected before (earlier dives) collected;
        :attr:`prior_sq` keeps the squared rewards they leave (inf when none)."""
        prior = getattr(problem, "collected_w", None)
        if prior is not None and len(prior):
            for s in range(0, len(prior), COLLECT_BLOCK):
                self.collect(prior[s:s + COLLECT_BLOCK])
        self.prior_sq = self.tracker.sq.copy()
        return self

    def __len__(self):
        return len(self.xy)

    @property
    def d2(self) -> np.ndarray:
        """Squared farthest-first reward of every location (inf before anything is collected)."""
        return self.tracker.sq

    def collect(self, z) -> None:
        """Features collected: every location's reward drops to its distance to them."""
        if len(z):
            self.tracker.add(z)

    def peek(self, z) -> np.ndarray:
        """The squared rewards once ``z`` is collected (nothing changes)."""
        return self.tracker.peek_sq(z) if len(z) else self.tracker.sq

    def most_novel(self, idx) -> int:
        """Of the location indices ``idx``, the one with the highest reward (first on ties)."""
        return int(idx[int(np.argmax(self.tracker.sq[idx]))])

    def headings_from(self, p) -> np.ndarray:
        """Compass bearing from ``p`` to every location."""
        d = self.xy - np.asarray(p, dtype=float)
        return np.arctan2(d[:, 0], d[:, 1])


#: Samples per bounding ball of :class:`LazyAims` (a leg's samples in runs of at most this many):
#: a smaller ball rules out more locations, a larger one costs fewer distances. Measured on the
#: Duxbury sample (RRT, 10 000 iterations, launch, recovery and zones): 2 -> 1.9-2.5 s per start,
#: 4 -> 1.7-2.2 s, 8 -> 2.3-3.0 s, a whole leg (20) -> 2.4-3.8 s; the same plans.
AIM_GROUP = 4


class LazyAims:
    """A pool's rewards for aiming only (InfoRRT): the features collected are kept in order,
    and a location's reward is brought up to date with them only when it is the highest of the
    locations sampled for an aim (:func:`auvmission.featurespace.kernels.most_novel`; rewards
    only fall, so a stale one is an upper bound). The picks are those of an :class:`AimPool`
    brought up to date with every leg, at a fraction of the work: most of the pool is never
    compared with most legs. The pool itself is left as it was (its rewards against the
    features collected before, :attr:`AimPool.prior_sq`)."""

    def __init__(self, pool: AimPool, group=AIM_GROUP):
        self.group = None if group is None else int(group)
        self.sq = np.array(pool.tracker.sq, dtype=np.float64)
        self.applied = np.zeros(len(pool), dtype=np.int64)
        self.cand = np.ascontiguousarray(pool.z, dtype=np.float64)
        d = self.cand.shape[1]
        self.z_t = np.empty((d, 1024))  # the features, transposed for the kernel
        self.n = 0
        self.starts = np.zeros(257, dtype=np.int64)  # each leg's first feature, and the end
        self.cen_t = np.empty((d, 256))  # each leg's bounding ball
        self.rad = np.empty(256)
        self.n_legs = 0

    def collect(self, z, counts=None) -> None:
        """Features collected, ``counts[i]`` of them from leg ``i`` (None: one leg); they are
        appended, and nothing is computed yet but each leg's bounding ball."""
        d = self.cand.shape[1]
        z = np.asarray(z, dtype=np.float64).reshape(-1, d)
        counts = np.array([len(z)] if counts is None else counts, dtype=np.int64)
        counts = counts[counts > 0]
        if self.group is not None:  # each leg in runs of at most ``group`` samples
            runs = -(-counts // self.group)
            sizes = np.full(int(runs.sum()), self.group, dtype=np.int64)
            last = np.cumsum(runs) - 1
            sizes[last] = counts - (runs - 1) * self.group
            counts = sizes
        if not len(z) or not len(counts):
            return
        need, g_need = self.n + len(z), self.n_legs + len(counts)
        if need > self.z_t.shape[1]:
            self.z_t = _grown(self.z_t, need, self.n)
        if g_need > len(self.rad):
            self.cen_t = _grown(self.cen_t, g_need, self.n_legs)
            self.rad = _grown(self.rad[None, :], g_need, self.n_legs)[0]
            starts = np.zeros(self.cen_t.shape[1] + 1, dtype=np.int64)
            starts[:self.n_legs + 1] = self.starts[:self.n_legs + 1]
            self.starts = starts
        self.z_t[:, self.n:need] = z.T
        first = np.concatenate([[0], np.cumsum(counts)[:-1]])
        cen = np.add.reduceat(z, first, axis=0) / counts[:, None]
        leg = np.repeat(np.arange(len(counts)), counts)
        self.cen_t[:, self.n_legs:g_need] = cen.T
        self.rad[self.n_legs:g_need] = np.sqrt(np.maximum.reduceat(
            ((z - cen[leg]) ** 2).sum(axis=1), first))
        self.starts[self.n_legs + 1:g_need + 1] = self.n + np.cumsum(counts)
        self.n, self.n_legs = need, g_need

    def most_novel(self, rows) -> np.ndarray:
        """For each row of location indices (r, a), the one with the highest reward."""
        return reward_kernels.most_novel(self.sq, self.applied, self.cand, self.z_t,
                                         self.starts, self.cen_t, self.rad, self.n_legs, rows)


def _grown(a, need, used):
    """``a`` (rows, n) with room for ``need`` columns, its first ``used`` kept."""
    out = np.empty((a.shape[0], max(need, 2 * a.shape[1])), dtype=a.dtype)
    out[:, :used] = a[:, :used]
    return out


def turn_towards_bearing(bearing: float, heading: float, max_turn: float) -> float:
    """:func:`~auvmission.motion.legs.clamp_turn` then :func:`~auvmission.motion.legs.wrap`: the heading a
    planner steers when it wants ``bearing`` after arriving on ``heading``."""
    return wrap(clamp_turn(bearing, heading, max_turn))


def bearings_around(want: float, n_headings: int) -> np.ndarray:
    """``want`` and ``n_headings - 1`` others around the circle, nearest ``want`` first
    (alternating sides)."""
    alt = np.arange(1, n_headings) * (2 * math.pi / n_headings)
    half = alt[: len(alt) // 2 + 1]
    return want + np.concatenate([[0.0], np.ravel(np.column_stack([half, -half]))])
