"""Encoded features through the pipeline: trained once, cached, reused when raster and model match."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="learned features need the 'learned' extra (torch)")

from auvmission import pipeline  # noqa: E402
from auvmission.terrain.features import encoded  # noqa: E402
from auvmission.terrain.synthetic import make_site  # noqa: E402

TINY = encoded.EncoderConfig(patch_size=9, conv_channels=(4, 8), fc_units=16, latent_dim=3)


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("AUVMISSION_CACHE", str(tmp_path / "cache"))
    calls = []
    real = encoded.train

    def quick_train(bathy, seed=0, progress=True, **kw):
        calls.append(seed)
        return real(bathy, config=TINY, epochs=1, n_patches=400, seed=seed, progress=False)

    monkeypatch.setattr(encoded, "train", quick_train)
    return tmp_path / "cache", calls


def test_encoded_features_are_trained_once_and_reused(cache):
    root, calls = cache
    site = make_site(rows=50, cols=50, seed=1)
    bathy = site.bathymetry
    bathy.sha256 = "0" * 64  # an in-memory raster still needs a stable key
    a = pipeline.encoded_for(bathy, seed=3)
    assert calls == [3] and a.kind == "encoded" and a.n_features == TINY.latent_dim + 1
    b = pipeline.encoded_for(bathy, seed=3)
    assert calls == [3]  # model and features came from the cache
    np.testing.assert_array_equal(np.isnan(a.data), np.isnan(b.data))
    np.testing.assert_allclose(a.data[np.isfinite(a.data)], b.data[np.isfinite(b.data)])
    assert len(list((root / "models").iterdir())) == 1
    assert len(list((root / "features").iterdir())) == 1
    pipeline.encoded_for(bathy, seed=4)
    assert calls == [3, 4]  # another seed is another model


def test_damaged_cache_entry_is_retrained(cache):
    root, calls = cache
    bathy = make_site(rows=50, cols=50, seed=2).bathymetry
    bathy.sha256 = "1" * 64
    pipeline.encoded_for(bathy, seed=0)
    for f in (root / "models").iterdir():
        f.write_bytes(b"not a model")
    pipeline.encoded_for(bathy, seed=0)
    assert calls == [0, 0]


def test_build_problem_with_encoded_features(cache):
    _, calls = cache
    bathy = make_site(rows=50, cols=50, seed=2).bathymetry
    bathy.sha256 = "2" * 64
    prob = pipeline.build_problem(bathy, "bluerov2", 400.0, features="encoded")
    assert prob.features.kind == "encoded" and prob.space.n_features_ == TINY.latent_dim + 1
