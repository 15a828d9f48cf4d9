"""Held-out feature-space metrics: independent fits, never the planner's, scored per fit."""

from __future__ import annotations

import numpy as np
import pytest

from auvmission.core.errors import InputError
from auvmission.featurespace.heldout import HeldOutFits, held_out_fits, held_out_seeds, summarise
from auvmission.featurespace.metrics import m_c, m_k, path_points
from auvmission.pipeline import build_problem
from auvmission.planners import Termination, get_planner
from auvmission.planners.transects import random_transects
from auvmission.featurespace.space import FeatureSpace
from auvmission.terrain.synthetic import make_site


@pytest.fixture(scope="module")
def problem():
    site = make_site(rows=100, cols=100, seed=1)
    return build_problem(site.bathymetry, "bluerov2", 400.0, seed=3)


@pytest.fixture(scope="module")
def fits(problem):
    return held_out_fits(problem, seed=0)


def test_seeds_are_independent_and_never_the_planners(problem, fits):
    assert len(fits.seeds_) == 5 and len(set(fits.seeds_)) == 5
    assert problem.space.random_state not in fits.seeds_
    assert held_out_seeds(0, 5, exclude=(fits.seeds_[0],))[0] != fits.seeds_[0]
    # each fit its own pool and centres
    pools = [frozenset(map(tuple, sp.pool_xy_)) for sp in fits.spaces_]
    assert len(set(pools)) == 5
    own = problem.space.centres_w_
    for sp in fits.spaces_:
        assert not np.allclose(np.sort(sp.centres_w_, axis=0), np.sort(own, axis=0))


def test_score_is_the_metric_on_each_fit(problem, fits):
    path = random_transects(problem, 1, seed=2)[0]
    sc = fits.score(path, problem.features, problem.sample_spacing_m)
    assert len(sc["m_k"]) == len(sc["m_c"]) == 5
    assert sc["m_k"] == sc["m_k_by_k"]["10"]
    assert set(sc["m_k_by_k"]) == {"5", "10", "20"}
    pts = path_points(path, problem.sample_spacing_m)
    z = problem.features.sample(pts[:, 0], pts[:, 1])
    z = z[np.isfinite(z).all(axis=1)]
    for j, s in enumerate(fits.seeds_):
        sp = FeatureSpace(random_state=s, n_pool=fits.n_pool_).fit(problem.features)  # anew
        assert sc["m_k"][j] == pytest.approx(m_k(sp.transform(z), sp.centres_w_))
        assert sc["m_c"][j] == pytest.approx(m_c(sp.labels(z), sp.n_clusters_))
    s = summarise(sc)
    assert s["m_k"] == pytest.approx(np.mean(sc["m_k"]))
    assert s["m_k_std"] == pytest.approx(np.std(sc["m_k"], ddof=1))


def test_fewer_than_five_fits_are_refused():
    with pytest.raises(InputError, match="at least 5"):
        HeldOutFits(n_fits=4)
    with pytest.raises(InputError, match="eval-centres"):
        HeldOutFits(n_centres=0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_informative_plans_beat_transects_on_held_out_fits(problem, fits, seed):
    plan = get_planner("rrt").plan(problem, Termination(max_iterations=400), seed=seed)
    lines = random_transects(problem, 20, seed=seed)
    mk_plan = np.mean(fits.score(plan.path, problem.features, problem.sample_spacing_m)["m_k"])
    mk_lines = np.mean([np.mean(fits.score(p, problem.features, problem.sample_spacing_m)["m_k"])
                        for p in lines])
    assert mk_plan < mk_lines
