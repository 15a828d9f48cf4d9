"""FeatureSpace: whitening equals scipy's Mahalanobis, degenerate covariances, reproducibility."""

import warnings

import numpy as np
import pytest
from affine import Affine
from scipy.spatial.distance import mahalanobis

from auvmission.core.errors import FeatureError
from auvmission.terrain.features.raster import FeatureRaster
from auvmission.featurespace.space import DegenerateFeatureWarning, FeatureSpace

NAMES = ["depth_m", "slope_deg", "aspect_north", "aspect_east", "tri_m"]


def correlated(seed, n=2000, d=5):
    rng = np.random.default_rng(seed)
    mix = rng.normal(size=(d, d)) * rng.uniform(0.1, 10.0, size=d)[:, None]
    return rng.normal(size=(n, d)) @ mix + rng.normal(scale=20.0, size=d)


def raster(seed=0, rows=60, cols=50, nan_frac=0.1):
    rng = np.random.default_rng(seed)
    data = correlated(seed, n=rows * cols).T.reshape(5, rows, cols).astype(np.float32)
    holes = rng.random((rows, cols)) < nan_frac
    data[:, holes] = np.nan
    return FeatureRaster(data, NAMES, Affine(5.0, 0, 358000.0, 0, -5.0, 4680000.0), "EPSG:32619")


def small(**kw):
    kw.setdefault("n_pool", 800)
    return FeatureSpace(**kw)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_whitened_distance_is_scipy_mahalanobis(seed):
    x = correlated(seed)
    space = small(random_state=seed).fit(x)
    np.testing.assert_allclose(space.mean_, x.mean(axis=0))
    np.testing.assert_allclose(space.cov_, np.cov(x, rowvar=False), rtol=1e-12)
    vi = np.linalg.inv(np.cov(x, rowvar=False))
    rng = np.random.default_rng(100 + seed)
    a, b = x[rng.integers(0, len(x), 20)], x[rng.integers(0, len(x), 20)]
    direct = np.array([mahalanobis(p, q, vi) for p, q in zip(a, b)])
    whitened = np.linalg.norm(space.transform(a) - space.transform(b), axis=1)
    np.testing.assert_allclose(whitened, direct, rtol=1e-9)
    np.testing.assert_allclose(space.mahalanobis(a, b), direct, rtol=1e-9)
    np.testing.assert_allclose(space.whitener_ @ space.whitener_.T, vi, rtol=1e-8, atol=1e-12)


def test_whitened_pool_has_identity_covariance_and_roundtrips():
    x = correlated(5, n=5000)
    space = FeatureSpace(n_pool=5000, max_fit_samples=5000).fit(x)
    np.testing.assert_allclose(np.cov(space.pool_w_, rowvar=False), np.eye(5), atol=1e-9)
    np.testing.assert_allclose(space.inverse_transform(space.transform(x[:10])), x[:10])
    np.testing.assert_allclose(space.centres_, space.inverse_transform(space.centres_w_))


def test_fit_on_raster_pool_cells_and_xy():
    fr = raster()
    space = small(n_pool=500).fit(fr)
    assert space.n_features_ == 5 and space.feature_names_ == NAMES
    assert space.pool_.shape == (500, 5) and space.pool_w_.shape == (500, 5)
    assert space.pool_xy_.shape == (500, 2)
    # Every pool row is the feature vector of the cell at its xy.
    np.testing.assert_allclose(fr.sample(space.pool_xy_[:, 0], space.pool_xy_[:, 1]), space.pool_)
    assert np.isfinite(space.pool_).all()
    assert space.centres_.shape == (10, 5) and space.centres_w_.shape == (10, 5)
    assert space.pool_labels_.shape == (500,)
    assert space.n_clusters_ == 10


def test_fit_uses_all_valid_cells_or_a_sample():
    fr = raster(nan_frac=0.2)
    full = fr.valid_values()
    space = small(max_fit_samples=10**6).fit(fr)
    assert space.n_fit_samples_ == len(full)
    np.testing.assert_allclose(space.mean_, full.mean(axis=0), rtol=1e-10)
    sampled = small(max_fit_samples=300).fit(fr)
    assert sampled.n_fit_samples_ == 300
    assert not np.allclose(sampled.mean_, space.mean_)


def test_array_input_ignores_nan_rows():
    x = correlated(1, n=500)
    xn = x.copy()
    xn[::7, 2] = np.nan
    a = small().fit(xn)
    b = small().fit(x[np.isfinite(xn).all(axis=1)])
    np.testing.assert_allclose(a.cov_, b.cov_)
    assert a.pool_xy_ is None


def test_reproducible_for_a_fixed_seed():
    fr = raster(seed=3)
    a = small(random_state=7).fit(fr)
    b = small(random_state=7).fit(fr)
    np.testing.assert_array_equal(a.pool_, b.pool_)
    np.testing.assert_array_equal(a.pool_xy_, b.pool_xy_)
    np.testing.assert_array_equal(a.centres_w_, b.centres_w_)
    np.testing.assert_array_equal(a.pool_labels_, b.pool_labels_)
    np.testing.assert_array_equal(a.cluster_raster(fr), b.cluster_raster(fr))
    c = small(random_state=8).fit(fr)
    assert not np.array_equal(a.pool_xy_, c.pool_xy_)


def test_labels_and_cluster_raster():
    fr = raster(seed=4)
    space = small(n_clusters=4).fit(fr)
    lab = space.cluster_raster(fr)
    assert lab.dtype == np.int16 and lab.shape == fr.shape
    assert (lab[~fr.valid] == -1).all()
    assert lab[fr.valid].min() >= 0 and lab[fr.valid].max() < 4
    np.testing.assert_array_equal(space.labels(space.pool_), space.pool_labels_)
    z = fr.sample(*space.pool_xy_[:5].T)
    z[1] = np.nan
    got = space.labels(z)
    assert got[1] == -1 and (got[[0, 2, 3, 4]] == space.pool_labels_[[0, 2, 3, 4]]).all()
    # Small chunks give the same raster as one chunk.
    import auvmission.featurespace.space as mod

    old = mod.LABEL_CHUNK
    try:
        mod.LABEL_CHUNK = 37
        np.testing.assert_array_equal(space.cluster_raster(fr), lab)
    finally:
        mod.LABEL_CHUNK = old


def _fit_warns(x, match):
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        space = small(n_pool=400).fit(x)
    msgs = [str(w.message) for w in rec if issubclass(w.category, DegenerateFeatureWarning)]
    assert any(match in m for m in msgs), msgs
    for attr in ("whitener_", "cov_", "pool_w_", "centres_w_"):
        assert np.isfinite(getattr(space, attr)).all(), attr
    rows = x.valid_values() if isinstance(x, FeatureRaster) else x
    assert np.isfinite(space.transform(rows[:50])).all()
    return space, msgs


def test_constant_band_warns_and_stays_finite():
    fr = raster(seed=1)
    fr.data[1][fr.valid] = 0.0  # a flat site: slope 0 everywhere
    space, msgs = _fit_warns(fr, "slope_deg")
    assert space.degenerate_bands_ == ["slope_deg"]
    # The other bands keep their Mahalanobis geometry.
    x = fr.valid_values()
    keep = [0, 2, 3, 4]
    vi = np.linalg.inv(np.cov(x[:, keep], rowvar=False))
    d = mahalanobis(x[0, keep], x[1, keep], vi)
    assert space.mahalanobis(x[0], x[1]) == pytest.approx(d, rel=1e-9)


def test_collinear_bands_warn_and_name_them():
    x = correlated(2, n=1000)
    x[:, 4] = 3.0 * x[:, 0] - 2.0  # exactly collinear
    space, msgs = _fit_warns(x, "collinear")
    assert "feature_0" in msgs[0] and "feature_4" in msgs[0]
    assert set(space.degenerate_bands_) >= {"feature_0", "feature_4"}
    assert "feature_2" not in space.degenerate_bands_


def test_all_constant_site_warns_and_still_works():
    x = np.tile([12.0, 0.0, 0.0, 0.0, 0.0], (300, 1))
    space, msgs = _fit_warns(x, "constant")
    assert any("distinct" in m for m in msgs)
    assert space.centres_w_.shape[0] == 1 and space.n_clusters_ == 1
    assert (space.labels(x[:3]) == 0).all()
    np.testing.assert_allclose(space.transform(x[0]), 0.0)


def test_non_degenerate_fit_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", DegenerateFeatureWarning)
        small().fit(correlated(9))


def test_errors():
    with pytest.raises(FeatureError, match="at least 2"):
        small().fit(np.full((10, 3), np.nan))
    space = small().fit(correlated(0))
    with pytest.raises(FeatureError, match="5"):
        space.transform(np.zeros((2, 3)))
    with pytest.raises(FeatureError, match="not fitted"):
        FeatureSpace().transform(np.zeros((1, 5)))
    with pytest.raises(FeatureError, match="n_pool"):
        FeatureSpace(n_pool=0).fit(correlated(0))


def test_constructor_only_stores_parameters():
    s = FeatureSpace(n_pool=5, n_centres=3, n_clusters=2, max_fit_samples=9, random_state=4)
    assert vars(s) == {"n_pool": 5, "n_centres": 3, "n_clusters": 2, "max_fit_samples": 9,
                       "random_state": 4, "min_cluster_fraction": 0.005}
    assert s.fit(correlated(0, n=50)) is s


# ---------------------------------------------------------------------- clusters too small
def blobs_with_outlier(seed, n=3000):
    """Six Gaussian terrain types and one extreme cell (a lone rock peak) 60 sigma away."""
    rng = np.random.default_rng(seed)
    means = rng.normal(scale=4.0, size=(6, 5))
    lab = rng.integers(0, 6, n)
    x = means[lab] + rng.normal(size=(n, 5)) * rng.uniform(0.5, 1.5, size=(6, 5))[lab]
    x[17] = x.mean(axis=0) + 60.0 * x.std(axis=0)
    return x


@pytest.mark.parametrize("seed", [0, 1])
def test_single_cell_outlier_gets_no_cluster_of_its_own(seed):
    x = blobs_with_outlier(seed)
    raw = FeatureSpace(n_pool=3000, min_cluster_fraction=0.0).fit(x)
    counts = np.bincount(raw.pool_labels_, minlength=raw.n_clusters_)
    assert counts.min() == 1  # the mixture as first fitted spends a component on the peak
    assert raw.dropped_clusters_ == [] and raw.clusters_note_ == "" and raw.n_outliers_ == 0

    space = FeatureSpace(n_pool=3000).fit(x)
    assert space.n_clusters_ == 10  # the clusters asked for are kept; the peak is an outlier
    counts = np.bincount(space.pool_labels_, minlength=space.n_clusters_)
    assert counts.min() >= 0.005 * 3000
    assert space.n_outliers_ == 1
    assert space.dropped_clusters_[0]["n_cells"] == [1]
    assert "1 outlying pool cell" in space.clusters_note_
    # the peak belongs to a kept cluster, and labelling agrees with the pool's labels
    peak = space.labels(x[17])
    assert 0 <= peak < 10 and peak == space.pool_labels_[np.flatnonzero((space.pool_ == x[17])
                                                                       .all(axis=1))[0]]
    lab = space.labels(x)
    assert np.bincount(lab, minlength=10).min() >= 0.005 * 3000


def test_large_minimum_share_keeps_fewer_clusters():
    x = blobs_with_outlier(0)
    space = FeatureSpace(n_pool=3000, min_cluster_fraction=0.2).fit(x)
    assert 1 <= space.n_clusters_ < 10
    shares = np.bincount(space.pool_labels_, minlength=space.n_clusters_) / 3000
    assert shares.min() >= 0.2
    assert any("one component fewer" in d["action"] for d in space.dropped_clusters_)
    assert f"kept {space.n_clusters_} of 10" in space.clusters_note_


def test_cluster_pruning_is_reproducible():
    x = blobs_with_outlier(1)
    a = FeatureSpace(n_pool=2000, random_state=3).fit(x)
    b = FeatureSpace(n_pool=2000, random_state=3).fit(x)
    np.testing.assert_array_equal(a.pool_labels_, b.pool_labels_)
    np.testing.assert_array_equal(a.labels(x), b.labels(x))
    assert a.dropped_clusters_ == b.dropped_clusters_ and a.clusters_note_ == b.clusters_note_
    assert a.n_clusters_ == b.n_clusters_


@pytest.mark.parametrize("bad", [-0.1, 1.0, "0.1", None])
def test_bad_min_cluster_fraction(bad):
    with pytest.raises(FeatureError, match="min_cluster_fraction"):
        FeatureSpace(min_cluster_fraction=bad).fit(correlated(0, n=100))


def test_labels_are_the_mixtures_and_need_no_scikit_learn_once_fitted():
    """The space labels with the mixture's arrays as scikit-learn's predict does (the same
    labels, on the pool and far from it), and a pickled space carries no scikit-learn object."""
    import pickle

    rng = np.random.default_rng(4)
    x = np.vstack([rng.normal(size=(600, 3)), rng.normal(3.0, 0.5, size=(300, 3))])
    space = FeatureSpace(n_pool=800, n_centres=4, n_clusters=4, random_state=2).fit(x)
    z_w = np.vstack([space.pool_w_, 4.0 * rng.normal(size=(2000, 3))])
    np.testing.assert_array_equal(space.labels_w(z_w), space.gmm_.predict(z_w))
    back = pickle.loads(pickle.dumps(space))
    assert "gmm_" not in vars(back) and "kmeans_" not in vars(back)
    assert b"sklearn" not in pickle.dumps(space)
    np.testing.assert_array_equal(back.labels(x), space.labels(x))
    assert back.n_clusters_ == space.n_clusters_
