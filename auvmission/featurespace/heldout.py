"""Held-out feature-space metrics: M_K and M_C measured on fits the planner never saw.

A planner's M_K is the sum over the K k-means centres of the feature space of their distance to
the path's nearest feature. RRT's and MCTS's path completion, the templates' scoring and the
restarts' selection all optimise against those very centres, so the M_K of the planner's own
space is an in-sample figure; and one fit of K = 10 centres is a noisy yardstick (on the Duxbury
sample one RRT plan scores 6.8 to 15.9 with centres fitted with seeds 0 to 5).

:class:`HeldOutFits` therefore fits ``n_fits`` (at least 5) independent feature spaces: each
with its own seed, so its own whitening sample, pool, k-means centres and Gaussian mixture, and
none with the planner's seed. On a site with fewer valid cells than twice the
pool size, each fit's pool is its own random half of the valid cells (a pool of every cell would be
the same for every fit). A path is scored on every fit: its M_K (at the main K and at every
K of the sweep) and its M_C (the share of that fit's mixture clusters its features fall in).
Records keep the value per fit, so a table can give the mean and the spread over fits, and the
random transects L_B are scored on the same fits.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..core.errors import FeatureError, InputError
from .metrics import m_c, m_k, path_points
from .space import FeatureSpace

#: Fits at least (one fit is a noisy yardstick; several give its spread).
MIN_FITS = 5
#: Default main K and the K sweep (a planner tuned to one K shows in the sweep).
DEFAULT_K = 10
DEFAULT_K_SWEEP = (5, 10, 20)
#: Tag mixed into the seeds of the held-out fits, so they are never the planner's.
_SEED_TAG = 0x48454C44  # "HELD"


def held_out_seeds(seed: int, n_fits: int, exclude=()) -> list:
    """``n_fits`` feature-space seeds derived from ``seed``, none of them in ``exclude``."""
    ss = np.random.SeedSequence([_SEED_TAG, int(seed)])
    out = []
    for child in ss.spawn(n_fits + len(tuple(exclude)) + 1):
        s = int(child.generate_state(1)[0] >> 1)
        if s not in exclude and s not in out:
            out.append(s)
        if len(out) == n_fits:
            break
    return out


@dataclass
class HeldOutFits:
    """``n_fits`` independent feature spaces over one feature raster (see the module notes).

    Parameters: ``n_fits`` (>= 5), ``n_centres`` (the main K of M_K), ``k_sweep`` (other Ks
    scored too), ``seed`` (of the fits), ``exclude_seeds`` (the planner's space seed: never
    used), and the FeatureSpace settings ``n_pool`` and ``n_clusters``.
    """

    n_fits: int = MIN_FITS
    n_centres: int = DEFAULT_K
    k_sweep: tuple = DEFAULT_K_SWEEP
    seed: int = 0
    exclude_seeds: tuple = ()
    n_pool: int = 10_000
    n_clusters: int = 10
    spaces_: list = field(default_factory=list, repr=False)
    centres_: list = field(default_factory=list, repr=False)  # per fit: {K: centres_w}
    seeds_: list = field(default_factory=list)

    def __post_init__(self):
        if int(self.n_fits) < MIN_FITS:
            raise InputError(f"held-out metrics need at least {MIN_FITS} fits, not {self.n_fits}")
        ks = [int(self.n_centres), *(int(k) for k in self.k_sweep)]
        if any(k < 1 for k in ks):
            raise InputError(f"--eval-centres and the K sweep must be whole numbers >= 1, not {ks}")
        self.k_sweep = tuple(sorted(set(int(k) for k in self.k_sweep)))

    @property
    def ks(self) -> tuple:
        """Every K scored: the main one and the sweep."""
        return tuple(sorted({int(self.n_centres), *self.k_sweep}))

    def fit(self, features) -> "HeldOutFits":

        self.seeds_ = held_out_seeds(self.seed, int(self.n_fits), tuple(self.exclude_seeds))
        self.spaces_, self.centres_ = [], []
        # A site with fewer valid cells than twice the pool would give every fit the same pool
        # (all of them): each fit then draws its own half of the valid cells.
        n_valid = int(np.count_nonzero(features.valid)) if hasattr(features, "valid") \
            else len(features)
        self.n_pool_ = max(min(int(self.n_pool), n_valid // 2), min(n_valid, 2))
        for s in self.seeds_:
            sp = FeatureSpace(n_pool=self.n_pool_, n_centres=int(self.n_centres),
                              n_clusters=self.n_clusters, random_state=s).fit(features)
            self.spaces_.append(sp)
            self.centres_.append({k: sp.centres_for(k, seed=s + k) for k in self.ks})
        return self

    def score(self, waypoints, features, spacing: float) -> dict:
        """The path's held-out metrics, one value per fit: ``{"m_k": [...], "m_c": [...],
        "m_k_by_k": {K: [...]}}`` (M_K at the main K is ``m_k_by_k[n_centres]``)."""
        if not self.spaces_:
            raise FeatureError("HeldOutFits is not fitted yet; call fit(features) first")
        pts = path_points(np.asarray(waypoints, dtype=float), spacing)
        z = features.sample(pts[:, 0], pts[:, 1])
        z = z[np.isfinite(z).all(axis=1)]
        if len(z) == 0:
            raise FeatureError("no sample along the path falls on a cell with features")
        return self.score_features(z)

    def score_features(self, z) -> dict:
        """As :meth:`score`, for raw features ``z`` (m, d) already sampled (a campaign scores
        the union of its dives' samples)."""
        if not self.spaces_:
            raise FeatureError("HeldOutFits is not fitted yet; call fit(features) first")
        z = np.asarray(z, dtype=float)
        if len(z) == 0:
            raise FeatureError("no feature to score")
        by_k = {k: [] for k in self.ks}
        mc = []
        for sp, centres in zip(self.spaces_, self.centres_):
            z_w = sp.transform(z)
            for k in self.ks:
                by_k[k].append(m_k(z_w, centres[k]))
            mc.append(m_c(sp.labels(z), sp.n_clusters_))
        return {"m_k": list(by_k[int(self.n_centres)]), "m_c": mc,
                "m_k_by_k": {str(k): v for k, v in by_k.items()}}

    def settings(self) -> dict:
        return {"n_fits": int(self.n_fits), "n_centres": int(self.n_centres),
                "k_sweep": list(self.k_sweep), "seed": int(self.seed), "seeds": list(self.seeds_),
                "n_pool": int(getattr(self, "n_pool_", self.n_pool)),
                "excluded_seeds": [int(s) for s in self.exclude_seeds]}


def held_out_fits(problem, seed: int = 0, n_fits: int = MIN_FITS, n_centres: int = DEFAULT_K,
                  k_sweep=DEFAULT_K_SWEEP) -> HeldOutFits:
    """Held-out fits for a SurveyProblem's features (never its own feature-space seed)."""
    return HeldOutFits(n_fits=n_fits, n_centres=n_centres, k_sweep=tuple(k_sweep), seed=seed,
                       exclude_seeds=(int(problem.space.random_state),),
                       n_clusters=int(problem.space.n_clusters)).fit(problem.features)


def summarise(scores) -> dict:
    """Mean and standard deviation over the fits of one path's held-out scores."""
    out = {}
    for key in ("m_k", "m_c"):
        v = np.asarray(scores[key], dtype=float)
        out[key] = float(v.mean())
        out[f"{key}_std"] = float(v.std(ddof=1)) if v.size > 1 else 0.0
    return out
