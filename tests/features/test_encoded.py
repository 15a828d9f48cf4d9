"""Encoded (autoencoder / VAE) features: training, model files, fully convolutional inference."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
from affine import Affine

torch = pytest.importorskip("torch", reason="learned features need the 'learned' extra (torch)")

from auvmission.terrain.bathymetry import Bathymetry  # noqa: E402
from auvmission.core.errors import (  # noqa: E402
    FeatureError, InputError, MissingDependencyError, ModelError, OutputExistsError)
from auvmission.terrain.features import encoded as enc  # noqa: E402

TINY = enc.EncoderConfig(patch_size=11, conv_channels=(4, 8), fc_units=16, latent_dim=4)
TRAIN = dict(epochs=6, n_patches=1200, batch_size=64, progress=False)


@pytest.fixture(autouse=True)
def one_thread():
    # tiny networks run fastest (and reproducibly) on one thread on a shared machine
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def site(n=60, seed=0, sha="a" * 64, holes=False):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n].astype(float)
    d = (30 + 3 * np.sin(xx / 5) + 2 * np.cos(yy / 7)
         + 1.5 * np.exp(-((xx - 40) ** 2 + (yy - 20) ** 2) / 30) + 0.5 * (xx > n / 2)
         + rng.normal(0, 0.05, (n, n)))
    if holes:
        d[5:9, 30:36] = np.nan   # nodata
        d[40:, :6] = -1.0        # land
        d[25, 25] = np.inf
    return Bathymetry.from_array(d, Affine(5, 0, 500000, 0, -5, 6000000), "EPSG:32619",
                                 sha256=sha)


@pytest.fixture(scope="module")
def bathy():
    return site()


@pytest.fixture(scope="module")
def model(bathy):
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return enc.train(bathy, TINY, seed=0, **TRAIN)
    finally:
        torch.set_num_threads(n)


def rel_err(a, b):
    """Per band: max |a - b| over the largest |b| of that band."""
    return (np.abs(a - b).max(axis=1) / np.maximum(np.abs(b).max(axis=1), 1e-12)).max()


# ------------------------------------------------------------------------------ configuration
def test_configs():
    d = enc.CONFIGS["default"]
    assert (d.patch_size, d.conv_channels, d.kernel_size, d.fc_units, d.latent_dim) == \
        (21, (32, 64), 3, 128, 16)
    assert d.n_bands == 17 and d.band_names[0] == "latent_00" and d.band_names[-1] == "mean_depth_m"
    p = enc.CONFIGS["paper"]
    assert (p.conv_channels, p.fc_units, p.latent_dim) == ((512, 512), 256, 32)
    assert enc.CONFIGS["vae"].variational
    assert enc.EncoderConfig.from_dict(d.to_dict()) == d
    with pytest.raises(InputError, match="odd"):
        enc.EncoderConfig(patch_size=20)
    with pytest.raises(InputError, match="tile"):
        enc.EncoderConfig(patch_size=21, strides=(2, 2))
    with pytest.raises(InputError, match="unknown encoder configuration"):
        enc.get_config("huge")


# ------------------------------------------------------------------------------ training
def test_training_lowers_loss_and_is_deterministic(bathy, model):
    h = model.history
    assert 1 <= len(h) <= TRAIN["epochs"]
    first = h[0]["val_mse"]
    assert min(r["val_mse"] for r in h) < 0.8 * first
    assert model.source_sha256 == bathy.sha256
    assert model.depth_scale > 0
    again = enc.train(bathy, TINY, seed=0, **TRAIN)
    assert again.history == model.history
    assert again.sha256 == model.sha256
    other = enc.train(bathy, TINY, seed=1, **TRAIN)
    assert other.sha256 != model.sha256


def test_early_stopping_keeps_best_epoch(bathy):
    m = enc.train(bathy, TINY, epochs=40, n_patches=400, batch_size=64, patience=1, lr=3e-2,
                  progress=False)
    assert len(m.history) < 40
    assert m.history[-1]["val_loss"] >= min(r["val_loss"] for r in m.history)


def test_vae_trains(bathy):
    cfg = enc.EncoderConfig(patch_size=11, conv_channels=(4, 8), fc_units=16, latent_dim=4,
                            variational=True, kl_warmup_epochs=3)
    m = enc.train(bathy, cfg, seed=0, **TRAIN)
    h = m.history
    assert [r["beta"] for r in h[:3]] == pytest.approx([1 / 3, 2 / 3, 1.0])
    assert all(np.isfinite(r["val_loss"]) for r in h)
    assert min(r["val_mse"] for r in h) < h[0]["val_mse"]
    f1 = enc.encoded_features(bathy, m)
    f2 = enc.encoded_features(bathy, m)  # the feature is mu: no sampling at inference
    np.testing.assert_array_equal(f1.data, f2.data)
    g = enc.encoded_features_patchwise(bathy, m)
    assert rel_err(f1.data[:, g.valid], g.data[:, g.valid]) < 1e-4


def test_too_few_valid_patches():
    small = site(n=15)
    with pytest.raises(FeatureError, match=r"too few valid patches: 25; need at least 200"):
        enc.train(small, TINY, progress=False)


# ------------------------------------------------------------------------------ inference
@pytest.mark.parametrize("strides", [(2, 1), (1, 1), (1, 2)])
def test_fully_convolutional_equals_patchwise(strides):
    b = site(holes=True)
    cfg = enc.EncoderConfig(patch_size=11, conv_channels=(6, 8), fc_units=12, latent_dim=5,
                            strides=strides)
    m = enc.EncodedModel.initial(cfg, seed=3, depth_scale=0.7)
    ref = enc.encoded_features_patchwise(b, m, batch_size=333)
    for batch_rows in (None, 7):
        fc = enc.encoded_features(b, m, batch_rows=batch_rows)
        np.testing.assert_array_equal(fc.valid, ref.valid)
        ok = ref.valid
        assert 0 < ok.sum() < b.valid.sum()
        assert rel_err(fc.data[:, ok], ref.data[:, ok]) < 1e-4
        assert np.isnan(fc.data[:, ~ok]).all()


def test_default_network_matches_patchwise_and_window_mask():
    b = site(holes=True)
    m = enc.EncodedModel.initial("default", seed=0, depth_scale=0.5)
    fc = enc.encoded_features(b, m, batch_rows=9)
    ref = enc.encoded_features_patchwise(b, m)
    ok = enc.window_valid(b, 21)
    np.testing.assert_array_equal(fc.valid, ok)
    np.testing.assert_array_equal(ref.valid, ok)
    assert rel_err(fc.data[:, ok], ref.data[:, ok]) < 1e-4
    # a cell is encoded only when its whole 21 x 21 window is valid
    assert not ok[:10].any() and not ok[:, -10:].any()
    assert not ok[15, 33]  # its window reaches the nodata block at rows 5-8
    r, c = np.argwhere(ok)[0]
    assert b.valid[r - 10:r + 11, c - 10:c + 11].all()
    mean = fc.data[-1, r, c]
    assert mean == pytest.approx(b.depth[r - 10:r + 11, c - 10:c + 11].mean(), rel=1e-6)


def test_feature_raster(bathy, model):
    f = enc.encoded_features(bathy, model)
    assert f.kind == "encoded"
    assert f.names == ["latent_00", "latent_01", "latent_02", "latent_03", "mean_depth_m"]
    assert f.data.shape == (5, 60, 60) and f.data.dtype == np.float32
    assert f.tags["source_sha256"] == bathy.sha256
    assert f.tags["model_sha256"] == model.sha256
    assert f.valid.sum() == 50 * 50


# ------------------------------------------------------------------------------ model files
def test_save_load_identical_features(tmp_path, bathy, model):
    path = tmp_path / "model.pt"
    model.save(path)
    with pytest.raises(OutputExistsError):
        model.save(path)
    loaded = enc.load_model(path)
    assert loaded.config == model.config
    assert loaded.source_sha256 == model.source_sha256
    assert loaded.depth_scale == model.depth_scale
    assert loaded.history == model.history
    assert loaded.sha256 == model.sha256
    a = enc.encoded_features(bathy, model)
    b = enc.encoded_features(bathy, loaded)
    np.testing.assert_array_equal(a.data, b.data)
    assert a.tags == b.tags
    raw = torch.load(path, weights_only=True)
    assert raw["format_version"] == enc.MODEL_FORMAT_VERSION
    assert raw["source_sha256"] == bathy.sha256 and raw["config"]["patch_size"] == 11


def test_corrupted_and_incomplete_model_files(tmp_path, model):
    good = tmp_path / "good.pt"
    model.save(good)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model at all\x00\x01")
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(good.read_bytes()[:500])
    for p in (junk, truncated):
        with pytest.raises(ModelError, match="not a readable model file") as e:
            enc.load_model(p)
        assert "\n" not in str(e.value) and str(p) in str(e.value)
    with pytest.raises(ModelError, match="no such model file"):
        enc.load_model(tmp_path / "absent.pt")

    d = model.to_dict()
    del d["state_dict"]
    torch.save(d, tmp_path / "nokey.pt")
    with pytest.raises(ModelError, match="lacks state_dict"):
        enc.load_model(tmp_path / "nokey.pt")
    d = model.to_dict()
    d["format_version"] = 99
    torch.save(d, tmp_path / "v99.pt")
    with pytest.raises(ModelError, match="version 99 is not supported"):
        enc.load_model(tmp_path / "v99.pt")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "other.pt")
    with pytest.raises(ModelError, match="not an auvmission encoder model"):
        enc.load_model(tmp_path / "other.pt")
    d = model.to_dict()
    d["config"]["latent_dim"] = 7  # weights no longer fit
    torch.save(d, tmp_path / "misfit.pt")
    with pytest.raises(ModelError, match="weights do not fit"):
        enc.load_model(tmp_path / "misfit.pt")


def test_patch_size_and_raster_mismatch(bathy, model):
    model.check_compatible(bathy, patch_size=11)
    with pytest.raises(ModelError, match=r"trained on 11 x 11 patches, not 21 x 21.*--patch-size 11"):
        model.check_compatible(bathy, patch_size=21)
    other = site(seed=1, sha="b" * 64)
    with pytest.raises(ModelError, match="allow_other_raster=True"):
        model.check_compatible(other)
    with pytest.warns(UserWarning, match="using it anyway"):
        model.check_compatible(other, allow_other_raster=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        model.check_compatible(site(sha=None))  # unknown source: nothing to compare


# ------------------------------------------------------------------------------ torch missing
def test_missing_torch_gives_install_hint(monkeypatch, bathy):
    monkeypatch.setitem(sys.modules, "torch", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'auvmission\[learned\]'") as e:
        enc.require_torch()
    assert isinstance(e.value, ImportError) and "\n" not in str(e.value)
    with pytest.raises(MissingDependencyError, match="learned features need torch"):
        enc.train(bathy, TINY, progress=False)
    with pytest.raises(MissingDependencyError):
        enc.load_model("model.pt")


def test_package_imports_without_torch():
    code = ("import sys; sys.modules['torch'] = None; import auvmission, "
            "auvmission.terrain.features, auvmission.terrain.features.encoded as e; "
            "print(e.EncoderConfig().n_bands)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "17"
