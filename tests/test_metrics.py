"""Path metrics against direct implementations with scipy's Mahalanobis distance."""

import numpy as np
import pytest
from affine import Affine
from scipy.spatial.distance import mahalanobis

from auvmission.featurespace import metrics
from auvmission.core.errors import FeatureError, InputError
from auvmission.terrain.features.raster import FeatureRaster
from auvmission.featurespace.metrics import evaluate_path, m_c, m_h, m_k, m_pd, m_sd, path_points
from auvmission.featurespace.space import FeatureSpace

X0, Y0, CELL = 358000.0, 4680000.0, 5.0


def data(seed, n=1500, d=5):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, d)) @ rng.normal(size=(d, d)) + rng.normal(scale=5, size=d)


def fitted(seed, **kw):
    x = data(seed)
    kw.setdefault("n_pool", 300)
    space = FeatureSpace(random_state=seed, **kw).fit(x)
    return x, space, np.linalg.inv(np.cov(x, rowvar=False))


def direct_min(a, zs, vi):
    return min(mahalanobis(a, z, vi) for z in zs)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_m_pd_is_mean_over_all_pairs(seed):
    x, space, vi = fitted(seed)
    path = x[np.random.default_rng(seed).integers(0, len(x), 25)]
    direct = sum(mahalanobis(a, b, vi) for a in path for b in path) / len(path) ** 2
    assert m_pd(space.transform(path)) == pytest.approx(direct, rel=1e-9)


def test_m_pd_blocked_equals_unblocked(monkeypatch):
    x, space, _ = fitted(3)
    z = space.transform(x[:400])
    full = m_pd(z)
    monkeypatch.setattr(metrics, "PD_BLOCK", 1000)  # 2 rows per block
    assert m_pd(z) == pytest.approx(full, rel=1e-12)
    assert m_pd(np.empty((0, 5))) == 0.0
    assert m_pd(z[:1]) == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_m_sd_and_m_k_sum_min_distances(seed):
    x, space, vi = fitted(seed, n_centres=6)
    path = x[np.random.default_rng(10 + seed).integers(0, len(x), 15)]
    zw = space.transform(path)
    pool = space.pool_[:60]
    direct_sd = sum(direct_min(p, path, vi) for p in pool)
    assert m_sd(zw, space.pool_w_[:60]) == pytest.approx(direct_sd, rel=1e-9)
    direct_k = sum(direct_min(c, path, vi) for c in space.centres_)
    assert m_k(zw, space.centres_w_) == pytest.approx(direct_k, rel=1e-9)
    # Visiting more can only lower M_K; visiting the centres themselves gives zero.
    more = np.vstack([zw, space.transform(x[:50])])
    assert m_k(more, space.centres_w_) <= m_k(zw, space.centres_w_) + 1e-12
    assert m_k(space.centres_w_, space.centres_w_) == pytest.approx(0.0, abs=1e-9)
    assert m_k(np.empty((0, 5)), space.centres_w_) == np.inf


def test_m_c_and_m_h_fractions():
    assert m_c([0, 0, 3, -1, 7], 10) == pytest.approx(0.3)
    assert m_c([], 4) == 0.0
    assert m_h(np.array([[0, 1], [1, -1]]), 5) == pytest.approx(0.4)
    assert m_h([0, 1, 2, 3, 4, 4], 5) == 1.0
    with pytest.raises(InputError):
        m_c([0], 0)


def test_path_points_spacing_ends_and_joints():
    wp = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 0.0], [10.0, 7.0]])
    pts = path_points(wp, 2.5)
    expect = np.array([[0, 0], [2.5, 0], [5, 0], [7.5, 0], [10, 0],
                       [10, 7 / 3], [10, 14 / 3], [10, 7]])
    np.testing.assert_allclose(pts, expect)
    # No duplicate at joints, every waypoint present, steps never longer than the spacing.
    rng = np.random.default_rng(0)
    wp = np.cumsum(rng.uniform(-100, 100, size=(12, 2)), axis=0)
    pts = path_points(wp, 5.0)
    steps = np.hypot(*np.diff(pts, axis=0).T)
    assert (steps > 0).all() and (steps <= 5.0 + 1e-9).all()
    for w in wp:
        assert np.hypot(*(pts - w).T).min() == 0.0
    np.testing.assert_allclose(pts[[0, -1]], wp[[0, -1]])
    assert path_points(wp[:1], 5.0).shape == (1, 2)
    with pytest.raises(InputError):
        path_points(wp, 0.0)
    with pytest.raises(InputError):
        path_points(np.zeros((3, 3)), 1.0)


def grid_features(seed=0, rows=40, cols=30):
    rng = np.random.default_rng(seed)
    d = data(seed, n=rows * cols).T.reshape(5, rows, cols).astype(np.float32)
    d[:, :, 0] = np.nan  # western column has no features
    t = Affine(CELL, 0, X0, 0, -CELL, Y0)
    hab = (np.arange(cols)[None, :] // 10 + 0 * np.arange(rows)[:, None]).astype(np.int16)
    hab[:5, :] = -1
    return FeatureRaster(d, [f"b{i}" for i in range(5)], t, "EPSG:32619"), hab


def test_evaluate_path_matches_direct_computation():
    fr, hab = grid_features()
    space = FeatureSpace(n_pool=400, n_centres=5, n_clusters=4).fit(fr)
    # Centre of row 20, from column 0 (no features) east to column 12, then south 6 rows.
    yc = Y0 - 20.5 * CELL
    wp = np.array([[X0 + 0.5 * CELL, yc], [X0 + 12.5 * CELL, yc], [X0 + 12.5 * CELL, yc - 6 * CELL]])
    res = evaluate_path(wp, fr, space, habitat=hab)
    # Direct: the cells visited, with features, in order.
    cells = [(20, c) for c in range(1, 13)] + [(20 + k, 12) for k in range(1, 7)]
    z = np.array([fr.data[:, r, c] for r, c in cells], dtype=np.float64)
    vi = np.linalg.inv(space.cov_)
    assert res["n_samples"] == len(cells)
    assert res["length_m"] == pytest.approx(18 * CELL)
    pd = sum(mahalanobis(a, b, vi) for a in z for b in z) / len(z) ** 2
    assert res["m_pd"] == pytest.approx(pd, rel=1e-6)
    mk = sum(min(mahalanobis(c, p, vi) for p in z) for c in space.centres_)
    assert res["m_k"] == pytest.approx(mk, rel=1e-6)
    sd = sum(min(mahalanobis(q, p, vi) for p in z) for q in space.pool_)
    assert res["m_sd"] == pytest.approx(sd, rel=1e-6)
    assert res["m_c"] == pytest.approx(len(set(space.labels(z).tolist())) / 4)
    assert res["m_h"] == pytest.approx(2 / 3)  # habitat columns 0-9 and 10-19 of classes 0, 1, 2
    assert evaluate_path(wp, fr, space)["m_h"] is None
    assert set(res) == {"m_pd", "m_sd", "m_k", "m_c", "m_h", "length_m", "n_samples"}


def test_evaluate_path_default_spacing_is_cell_size_and_errors():
    fr, hab = grid_features(1)
    space = FeatureSpace(n_pool=300, n_centres=4, n_clusters=3).fit(fr)
    wp = np.array([[X0 + 50.0, Y0 - 50.0], [X0 + 120.0, Y0 - 130.0]])
    a = evaluate_path(wp, fr, space)
    b = evaluate_path(wp, fr, space, spacing=CELL)
    assert a == b
    assert evaluate_path(wp, fr, space, spacing=1.0)["n_samples"] > a["n_samples"]
    outside = wp + 1e5
    with pytest.raises(FeatureError, match="no sample"):
        evaluate_path(outside, fr, space)
    with pytest.raises(FeatureError, match="grid"):
        evaluate_path(wp, fr, space, habitat=hab[:10])
