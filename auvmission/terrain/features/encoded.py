"""Encoded features: a convolutional autoencoder (or VAE) over bathymetry patches.

Following the paper's "Learnt Features": square patches of bathymetry (default 21 x 21 cells) with
the patch mean subtracted go through two convolutional layers, one fully connected layer and a
latent vector; a mirrored decoder reconstructs the patch. The feature of a cell is the latent
vector of the patch centred on it (``mu`` for the VAE) with the patch's mean depth appended, so
the default network gives ``latent_dim + 1 = 17`` bands ``latent_00 .. latent_15, mean_depth_m``.

torch is an optional dependency (the ``learned`` extra); it is imported inside the functions of
this module only, so everything else in :mod:`auvmission` works without it.

Network (``EncoderConfig``; ``k`` = ``kernel_size``, ``s1, s2`` = ``strides``)::

    patch (1, P, P), de-meaned, divided by depth_scale
      conv1  1 -> C1, k x k, stride s1, no padding, kernels constrained to sum to zero, ReLU
      conv2 C1 -> C2, k x k, stride s2, no padding, ReLU
      fc    C2*o*o -> fc_units, ReLU             (o = spatial size after conv2)
      latent fc_units -> latent_dim              (VAE: mu and logvar heads)
    decoder: latent -> fc_units -> C2*o*o -> transposed conv2 -> transposed conv1 -> (1, P, P)

The default strides are ``(2, 1)``: with ``P = 21`` and ``k = 3`` the first layer halves the
patch to 10 x 10 and the second gives 8 x 8, every input cell is used, and the decoder's
transposed convolutions give back exactly 21 x 21. Strides must tile the patch exactly
(``(P - k) % s1 == 0`` and ``(n1 - k) % s2 == 0``), which the configuration checks.

Fully convolutional inference. conv1's kernels sum to zero (each is used as ``w - mean(w)``), so
``conv1(x - m) = conv1(x) - m * sum(w) = conv1(x)`` for any patch mean ``m``: the per-patch mean
subtraction folds into the first layer exactly, and the activations of overlapping patches are
shared (without the constraint the ReLU after conv1 would depend on each patch's own mean and no
work could be shared). The fully connected layer becomes a convolution whose kernel is the
spatial extent of conv2's output, the latent layer a 1 x 1 convolution; the strided layers are
evaluated at every offset by a polyphase split of the raster (one pass per offset in
``s1*s2 x s1*s2``), in row strips to bound memory. The patch's mean depth is a box filter.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from ...core.errors import FeatureError, InputError, MissingDependencyError, ModelError
from ...core.io import atomic_path
from .raster import FeatureRaster

INSTALL_HINT = ("learned features need torch: pip install 'auvmission[learned]' "
                "(CPU build: pip install torch --index-url https://download.pytorch.org/whl/cpu)")
MODEL_FORMAT = "auvmission-encoder"
MODEL_FORMAT_VERSION = 1
MIN_PATCHES = 200
_MODEL_KEYS = ("format", "format_version", "config", "state_dict", "source_sha256", "depth_scale",
               "history")


def require_torch():
    """The torch module, or MissingDependencyError saying how to install it."""
    try:
        import torch
    except ImportError:
        raise MissingDependencyError(INSTALL_HINT) from None
    return torch


# ---------------------------------------------------------------------------------- configuration
@dataclass(frozen=True)
class EncoderConfig:
    """Shape of the autoencoder.

    ``patch_size``: odd patch width in cells (the feature of a cell comes from the patch centred
    on it). ``conv_channels``: filters of the two convolutional layers. ``kernel_size``: their
    square kernel width in cells (3: the smallest kernel that sees a cell's neighbours).
    ``strides``: their strides (see the module docstring). ``fc_units``: width of the fully
    connected layer. ``latent_dim``: size of the latent vector. ``variational``: a VAE (mu/logvar
    heads, ELBO loss) instead of a plain autoencoder; ``beta`` weighs the KL term (per input cell)
    and ``kl_warmup_epochs`` ramps it up linearly over the first epochs.
    """

    patch_size: int = 21
    conv_channels: tuple = (32, 64)
    kernel_size: int = 3
    strides: tuple = (2, 1)
    fc_units: int = 128
    latent_dim: int = 16
    variational: bool = False
    beta: float = 1.0
    kl_warmup_epochs: int = 5

    def __post_init__(self):
        object.__setattr__(self, "conv_channels", tuple(int(c) for c in self.conv_channels))
        object.__setattr__(self, "strides", tuple(int(s) for s in self.strides))
        p, k = int(self.patch_size), int(self.kernel_size)
        if p < 3 or p % 2 == 0:
            raise InputError(f"patch_size must be an odd number of cells >= 3, not {p}")
        if len(self.conv_channels) != 2 or min(self.conv_channels) < 1:
            raise InputError(f"conv_channels must be two positive widths, not {self.conv_channels}")
        if len(self.strides) != 2 or min(self.strides) < 1:
            raise InputError(f"strides must be two positive integers, not {self.strides}")
        if k < 1 or k > p:
            raise InputError(f"kernel_size must be between 1 and the patch size {p}, not {k}")
        if min(self.fc_units, self.latent_dim) < 1:
            raise InputError("fc_units and latent_dim must be positive")
        s1, s2 = self.strides
        n1 = (p - k) // s1 + 1
        if (p - k) % s1 or n1 < k or (n1 - k) % s2:
            raise InputError(
                f"strides {self.strides} with kernel {k} do not tile a {p} x {p} patch exactly; "
                "use strides (1, 1) or (2, 1), or another patch size")

    @property
    def conv1_size(self) -> int:
        return (self.patch_size - self.kernel_size) // self.strides[0] + 1

    @property
    def conv2_size(self) -> int:
        return (self.conv1_size - self.kernel_size) // self.strides[1] + 1

    @property
    def n_bands(self) -> int:
        return self.latent_dim + 1

    @property
    def band_names(self) -> list:
        width = max(2, len(str(self.latent_dim - 1)))
        return [f"latent_{i:0{width}d}" for i in range(self.latent_dim)] + ["mean_depth_m"]

    def to_dict(self) -> dict:
        d = asdict(self)
        d["conv_channels"] = list(self.conv_channels)
        d["strides"] = list(self.strides)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "EncoderConfig":
        known = {f for f in cls.__dataclass_fields__}
        return cls(**{k: v for k, v in d.items() if k in known})


CONFIGS = {
    "default": EncoderConfig(),
    # The paper's network: two convolutional layers of 512 filters, fc 256, latent 32.
    "paper": EncoderConfig(conv_channels=(512, 512), fc_units=256, latent_dim=32),
    "vae": EncoderConfig(variational=True),
}


def get_config(config=None) -> EncoderConfig:
    """``None`` (default), a name in :data:`CONFIGS`, a dict, or an :class:`EncoderConfig`."""
    if config is None:
        return CONFIGS["default"]
    if isinstance(config, EncoderConfig):
        return config
    if isinstance(config, str):
        if config not in CONFIGS:
            raise InputError(f"unknown encoder configuration {config!r}; "
                             f"choose one of {', '.join(CONFIGS)}")
        return CONFIGS[config]
    if isinstance(config, dict):
        return EncoderConfig.from_dict(config)
    raise InputError(f"encoder configuration must be a name or EncoderConfig, not {type(config)}")


# ---------------------------------------------------------------------------------- network
def _build_network(config: EncoderConfig):
    torch = require_torch()
    nn = torch.nn
    F = torch.nn.functional

    class ZeroSumConv2d(nn.Conv2d):
        """A convolution whose kernels (per output channel) sum to zero: blind to a constant."""

        def effective_weight(self):
            return self.weight - self.weight.mean(dim=(1, 2, 3), keepdim=True)

        def forward(self, x):
            return F.conv2d(x, self.effective_weight(), self.bias, self.stride)

    class Autoencoder(nn.Module):
        def __init__(self, cfg: EncoderConfig):
            super().__init__()
            self.cfg = cfg
            c1, c2 = cfg.conv_channels
            k, (s1, s2), o = cfg.kernel_size, cfg.strides, cfg.conv2_size
            self.conv1 = ZeroSumConv2d(1, c1, k, stride=s1)
            self.conv2 = nn.Conv2d(c1, c2, k, stride=s2)
            self.fc = nn.Linear(c2 * o * o, cfg.fc_units)
            self.mu = nn.Linear(cfg.fc_units, cfg.latent_dim)
            self.logvar = nn.Linear(cfg.fc_units, cfg.latent_dim) if cfg.variational else None
            self.dec_fc = nn.Linear(cfg.latent_dim, cfg.fc_units)
            self.dec_fc2 = nn.Linear(cfg.fc_units, c2 * o * o)
            self.deconv2 = nn.ConvTranspose2d(c2, c1, k, stride=s2)
            self.deconv1 = nn.ConvTranspose2d(c1, 1, k, stride=s1)

        def encode(self, x):
            h = F.relu(self.conv1(x))
            h = F.relu(self.conv2(h))
            h = F.relu(self.fc(h.flatten(1)))
            mu = self.mu(h)
            return mu, (self.logvar(h) if self.logvar is not None else None)

        def decode(self, z):
            c2, o = self.cfg.conv_channels[1], self.cfg.conv2_size
            h = F.relu(self.dec_fc(z))
            h = F.relu(self.dec_fc2(h)).view(-1, c2, o, o)
            h = F.relu(self.deconv2(h))
            return self.deconv1(h)

        def forward(self, x):
            mu, logvar = self.encode(x)
            if logvar is not None and self.training:
                z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)
            else:
                z = mu
            return self.decode(z), mu, logvar

    return Autoencoder(config)


def _device(device=None):
    torch = require_torch()
    if device is not None:
        return torch.device(device)
    return torch.device("cuda" if torch.cuda.is_available() else "cpu")


# ---------------------------------------------------------------------------------- model
@dataclass
class EncodedModel:
    """A trained (or freshly initialised) encoder with what it needs to be applied again."""

    config: EncoderConfig
    state_dict: dict
    source_sha256: str | None = None
    depth_scale: float = 1.0  # patches are de-meaned, then divided by this (metres)
    history: list = field(default_factory=list)  # per epoch: epoch, train_loss, val_loss, ...
    path: str | None = None

    @classmethod
    def initial(cls, config=None, seed: int = 0, depth_scale: float = 1.0,
                source_sha256: str | None = None) -> "EncodedModel":
        """An untrained model with seeded random weights (for benchmarks and tests)."""
        torch = require_torch()
        cfg = get_config(config)
        with _seeded(torch, seed):
            net = _build_network(cfg)
        return cls(cfg, _cpu_state(net), source_sha256, float(depth_scale))

    def network(self, device=None):
        """The torch module in eval mode, weights loaded, on ``device`` (default: GPU if any)."""
        net = _build_network(self.config)
        try:
            net.load_state_dict(self.state_dict)
        except (RuntimeError, KeyError) as exc:
            where = self.path or "model"
            raise ModelError(f"{where}: weights do not fit the configuration "
                             f"({str(exc).splitlines()[0][:120]}); retrain the model") from None
        return net.to(_device(device)).eval()

    @property
    def sha256(self) -> str:
        """Content hash of configuration, scale and weights (stable across save/load)."""
        h = hashlib.sha256()
        h.update(json.dumps(self.config.to_dict(), sort_keys=True).encode())
        h.update(repr(float(self.depth_scale)).encode())
        for name in sorted(self.state_dict):
            t = self.state_dict[name]
            h.update(name.encode())
            h.update(str(tuple(t.shape)).encode())
            h.update(t.detach().cpu().contiguous().numpy().tobytes())
        return h.hexdigest()

    def check_compatible(self, bathy, patch_size: int | None = None,
                         allow_other_raster: bool = False) -> None:
        """Refuse a model for another patch size, or (unless allowed) for another raster."""
        where = self.path or "model"
        if patch_size is not None and int(patch_size) != self.config.patch_size:
            p = self.config.patch_size
            raise ModelError(
                f"{where}: model was trained on {p} x {p} patches, not {patch_size} x "
                f"{patch_size}; use --patch-size {p} or train a new model (--train)")
        if (self.source_sha256 and getattr(bathy, "sha256", None)
                and bathy.sha256 != self.source_sha256):
            msg = (f"{where}: model learned from raster sha256 {self.source_sha256[:12]}..., "
                   f"not this bathymetry ({bathy.sha256[:12]}...)")
            if not allow_other_raster:
                raise ModelError(msg + "; train a new model (--train) or pass "
                                 "allow_other_raster=True (--allow-other-raster) to use it anyway")
            warnings.warn(msg + "; using it anyway", stacklevel=2)

    def to_dict(self) -> dict:
        return {
            "format": MODEL_FORMAT,
            "format_version": MODEL_FORMAT_VERSION,
            "config": self.config.to_dict(),
            "state_dict": {k: v.detach().cpu() for k, v in self.state_dict.items()},
            "source_sha256": self.source_sha256 or "",
            "depth_scale": float(self.depth_scale),
            "history": [{k: float(v) for k, v in row.items()} for row in self.history],
        }

    def save(self, path, overwrite: bool = False) -> Path:
        """Write a torch file holding a plain dict (weights, config, raster SHA-256, version)."""
        torch = require_torch()
        with atomic_path(path, overwrite) as tmp:
            torch.save(self.to_dict(), tmp)
        self.path = str(path)
        return Path(path)


def load_model(path) -> EncodedModel:
    """Read a model written by :meth:`EncodedModel.save`; ModelError for anything unusable."""
    torch = require_torch()
    p = Path(path)
    if not p.is_file():
        raise ModelError(f"{p}: no such model file; train one with --train")
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except Exception as exc:  # noqa: BLE001 - torch raises many kinds for a damaged file
        detail = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:100]
        raise ModelError(f"{p}: not a readable model file ({detail}); retrain it with --train") \
            from None
    if not isinstance(obj, dict) or obj.get("format") != MODEL_FORMAT:
        raise ModelError(f"{p}: not an auvmission encoder model file; retrain it with --train")
    missing = [k for k in _MODEL_KEYS if k not in obj]
    if missing:
        raise ModelError(f"{p}: model file lacks {', '.join(missing)}; retrain it with --train")
    if obj["format_version"] != MODEL_FORMAT_VERSION:
        raise ModelError(f"{p}: model format version {obj['format_version']} is not supported "
                         f"(this version reads {MODEL_FORMAT_VERSION}); retrain it with --train")
    try:
        cfg = EncoderConfig.from_dict(dict(obj["config"]))
        scale = float(obj["depth_scale"])
        state = dict(obj["state_dict"])
        history = [dict(r) for r in obj["history"]]
    except (TypeError, ValueError) as exc:
        raise ModelError(f"{p}: bad model configuration ({str(exc)[:100]}); retrain it") from None
    if not (math.isfinite(scale) and scale > 0):
        raise ModelError(f"{p}: depth_scale {scale} is not a positive number; retrain it")
    model = EncodedModel(cfg, state, obj["source_sha256"] or None, scale, history, str(p))
    model.network("cpu")  # checks the weights fit the configuration
    return model


# ---------------------------------------------------------------------------------- patches
def _box_sum(a: np.ndarray, p: int) -> np.ndarray:
    """Sums of every p x p window of ``a`` (float64), shape (rows - p + 1, cols - p + 1)."""
    c = np.zeros((a.shape[0] + 1, a.shape[1] + 1))
    np.cumsum(np.cumsum(a, axis=0, dtype=np.float64), axis=1, out=c[1:, 1:])
    return c[p:, p:] - c[:-p, p:] - c[p:, :-p] + c[:-p, :-p]


def window_valid(bathy, patch_size: int) -> np.ndarray:
    """Bool (rows, cols): cells whose whole patch_size x patch_size window is valid."""
    p, h = int(patch_size), int(patch_size) // 2
    out = np.zeros(bathy.shape, dtype=bool)
    if bathy.rows < p or bathy.cols < p:
        return out
    bad = _box_sum((~bathy.valid).astype(np.float64), p)
    out[h:bathy.rows - h, h:bathy.cols - h] = bad < 0.5
    return out


def _patches(depth: np.ndarray, rows: np.ndarray, cols: np.ndarray, p: int):
    """(n, p, p) float64 windows centred on (rows, cols) and their means."""
    h = p // 2
    win = np.lib.stride_tricks.sliding_window_view(depth, (p, p))
    x = win[rows - h, cols - h].astype(np.float64)
    return x, x.mean(axis=(1, 2))


# ---------------------------------------------------------------------------------- training
class _seeded:
    """Seed torch and switch on deterministic algorithms for a block; restore afterwards."""

    def __init__(self, torch, seed):
        self.torch, self.seed = torch, int(seed)

    def __enter__(self):
        t = self.torch
        self._det = t.are_deterministic_algorithms_enabled()
        self._warn = t.is_deterministic_algorithms_warn_only_enabled()
        self._rng = t.random.get_rng_state()
        t.manual_seed(self.seed)
        t.use_deterministic_algorithms(True, warn_only=True)
        return self

    def __exit__(self, *exc):
        t = self.torch
        t.use_deterministic_algorithms(self._det, warn_only=self._warn)
        t.random.set_rng_state(self._rng)
        return False


def _cpu_state(net) -> dict:
    return {k: v.detach().cpu().clone() for k, v in net.state_dict().items()}


def train(bathy, config=None, epochs: int = 30, batch_size: int = 256, n_patches: int = 20000,
          val_fraction: float = 0.1, patience: int = 5, lr: float = 1e-3, seed: int = 0,
          progress: bool = True, device=None) -> EncodedModel:
    """Train the autoencoder on patches of ``bathy`` and return the best (validation) model.

    Patches are centred on ``n_patches`` seeded random cells whose whole window is valid; a
    ``val_fraction`` of them is held out, and training stops after ``patience`` epochs without a
    better validation loss (the weights of the best epoch are kept). Deterministic on CPU for a
    given ``seed`` and torch thread count (float sums are ordered per thread count); uses the GPU
    when one is present (``device`` overrides).
    """
    torch = require_torch()
    from tqdm.auto import tqdm

    cfg = get_config(config)
    p = cfg.patch_size
    if epochs < 1 or batch_size < 1 or n_patches < 1:
        raise InputError("epochs, batch_size and n_patches must be positive")
    if not 0 < val_fraction < 1:
        raise InputError(f"val_fraction must be between 0 and 1, not {val_fraction}")
    ok = window_valid(bathy, p)
    n_ok = int(ok.sum())
    if n_ok < MIN_PATCHES:
        raise FeatureError(
            f"too few valid patches: {n_ok}; need at least {MIN_PATCHES} — use a larger area "
            "or a smaller --patch-size")
    rng = np.random.default_rng(seed)
    idx = np.flatnonzero(ok.ravel())
    idx = np.sort(rng.choice(idx, size=min(n_patches, idx.size), replace=False))
    rng.shuffle(idx)
    r, c = np.divmod(idx, bathy.cols)
    x, _ = _patches(bathy.depth, r, c, p)
    x -= x.mean(axis=(1, 2), keepdims=True)
    scale = float(x.std())
    if not (math.isfinite(scale) and scale > 1e-9):
        scale = 1.0  # flat terrain: nothing to scale
    x = (x / scale).astype(np.float32)[:, None]
    n_val = max(1, int(round(val_fraction * len(x))))
    dev = _device(device)
    x_val = torch.from_numpy(x[:n_val]).to(dev)
    x_tr = torch.from_numpy(x[n_val:]).to(dev)
    n_pix = p * p

    def loss_fn(net, xb, beta):
        rec, mu, logvar = net(xb)
        mse = torch.mean((rec - xb) ** 2)
        if logvar is None:
            return mse, mse, None
        kl = (-0.5 * torch.sum(1 + logvar - mu ** 2 - logvar.exp(), dim=1)).mean() / n_pix
        return mse + beta * kl, mse, kl

    history = []
    with _seeded(torch, seed):
        net = _build_network(cfg).to(dev)
        opt = torch.optim.Adam(net.parameters(), lr=lr)
        gen = torch.Generator().manual_seed(int(seed))
        best, best_state, stale = math.inf, _cpu_state(net), 0
        bar = tqdm(range(epochs), desc="training encoder", unit="epoch", disable=not progress,
                   leave=False)
        for epoch in bar:
            warm = min(1.0, (epoch + 1) / max(1, cfg.kl_warmup_epochs))
            beta = cfg.beta * warm
            net.train()
            order = torch.randperm(len(x_tr), generator=gen).to(dev)
            tot = tot_mse = 0.0
            for i in range(0, len(x_tr), batch_size):
                xb = x_tr[order[i:i + batch_size]]
                loss, mse, _ = loss_fn(net, xb, beta)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                tot += loss.item() * len(xb)
                tot_mse += mse.item() * len(xb)
            net.eval()
            with torch.no_grad():
                vl = vm = 0.0
                for i in range(0, len(x_val), 4096):
                    xb = x_val[i:i + 4096]
                    loss, mse, _ = loss_fn(net, xb, cfg.beta)  # full beta: a fixed target
                    vl += float(loss) * len(xb)
                    vm += float(mse) * len(xb)
            row = {"epoch": epoch + 1, "train_loss": tot / max(1, len(x_tr)),
                   "train_mse": tot_mse / max(1, len(x_tr)), "val_loss": vl / len(x_val),
                   "val_mse": vm / len(x_val)}
            if cfg.variational:
                row["beta"] = beta
            history.append(row)
            bar.set_postfix(loss=f"{row['train_loss']:.4f}", val=f"{row['val_loss']:.4f}")
            if row["val_loss"] < best - 1e-7:
                best, best_state, stale = row["val_loss"], _cpu_state(net), 0
            elif not (cfg.variational and warm < 1.0):  # patience counts after the KL warm-up
                stale += 1
                if stale >= patience:
                    break
        bar.close()
    return EncodedModel(cfg, best_state, getattr(bathy, "sha256", None), scale, history)


# ---------------------------------------------------------------------------------- inference
def _feature_raster(bathy, model: EncodedModel, data: np.ndarray) -> FeatureRaster:
    tags = {"source_sha256": getattr(bathy, "sha256", None) or "", "model_sha256": model.sha256,
            "patch_size": model.config.patch_size}
    return FeatureRaster(data, model.config.band_names, bathy.transform, bathy.crs,
                         kind="encoded", tags=tags)


def encoded_features(bathy, model: EncodedModel, batch_rows: int | None = None,
                     device=None) -> FeatureRaster:
    """Encode every cell whose whole patch is valid, as one fully convolutional pass.

    ``batch_rows`` output rows are computed per strip (default: a strip of about 256 MB of
    activations). Cells whose window is not entirely valid are NaN. Callers that take a model
    from a file should call ``model.check_compatible(bathy, ...)`` first.
    """
    torch = require_torch()
    F = torch.nn.functional
    cfg = model.config
    p, h = cfg.patch_size, cfg.patch_size // 2
    rows, cols = bathy.shape
    out = np.full((cfg.n_bands, rows, cols), np.nan, dtype=np.float32)
    ok = window_valid(bathy, p)
    if not ok.any():
        return _feature_raster(bathy, model, out)
    dev = _device(device)
    net = model.network(dev)
    c1, c2 = cfg.conv_channels
    s = cfg.strides[0] * cfg.strides[1]
    o = cfg.conv2_size
    ref = float(np.nanmedian(bathy.depth[bathy.valid]))
    # de-meaning by any constant is free: conv1's kernels sum to zero
    x_all = np.where(bathy.valid, (bathy.depth - ref) / model.depth_scale, 0.0)
    out_rows, out_cols = rows - p + 1, cols - p + 1
    if batch_rows is None:
        per_row = 4 * (cols // s + 1) * (c1 + c2 + cfg.fc_units + cfg.latent_dim) * s
        batch_rows = max(s, (256 << 20) // max(1, per_row) // s * s)
    batch_rows = max(1, int(batch_rows))
    with torch.no_grad():
        w1 = net.conv1.effective_weight().double()
        b1 = net.conv1.bias.double()
        wfc = net.fc.weight.view(cfg.fc_units, c2, o, o)
        for r0 in range(0, out_rows, batch_rows):
            r1 = min(out_rows, r0 + batch_rows)
            xs = torch.from_numpy(np.ascontiguousarray(x_all[r0:r1 + p - 1])).to(dev)[None, None]
            lat = torch.empty((r1 - r0, out_cols, cfg.latent_dim), device=dev)
            for a in range(min(s, r1 - r0)):
                for b in range(min(s, out_cols)):
                    y = F.conv2d(xs[..., a:, b:], w1, b1, stride=cfg.strides[0])
                    y = F.relu(y.float())
                    y = F.relu(net.conv2(y))
                    y = F.relu(F.conv2d(y, wfc, net.fc.bias))
                    z = net.mu(y[0].permute(1, 2, 0))  # (n_r, n_c, latent)
                    nr = len(range(a, r1 - r0, s))
                    nc = len(range(b, out_cols, s))
                    lat[a::s, b::s] = z[:nr, :nc]
            lat_np = lat.cpu().numpy().transpose(2, 0, 1)
            out[:cfg.latent_dim, r0 + h:r1 + h, h:h + out_cols] = lat_np
    mean = np.full((rows, cols), np.nan)
    mean[h:h + out_rows, h:h + out_cols] = _box_sum(np.where(bathy.valid, bathy.depth, 0.0), p) / (p * p)
    out[cfg.latent_dim] = mean
    out[:, ~ok] = np.nan
    return _feature_raster(bathy, model, out)


def encoded_features_patchwise(bathy, model: EncodedModel, batch_size: int = 4096,
                               device=None) -> FeatureRaster:
    """Reference implementation: extract, de-mean and encode each patch, in batches."""
    torch = require_torch()
    cfg = model.config
    p = cfg.patch_size
    out = np.full((cfg.n_bands, *bathy.shape), np.nan, dtype=np.float32)
    ok = window_valid(bathy, p)
    r_all, c_all = np.nonzero(ok)
    if r_all.size == 0:
        return _feature_raster(bathy, model, out)
    dev = _device(device)
    net = model.network(dev)
    with torch.no_grad():
        for i in range(0, r_all.size, batch_size):
            r, c = r_all[i:i + batch_size], c_all[i:i + batch_size]
            x, m = _patches(bathy.depth, r, c, p)
            x = ((x - m[:, None, None]) / model.depth_scale).astype(np.float32)[:, None]
            mu, _ = net.encode(torch.from_numpy(x).to(dev))
            out[:cfg.latent_dim, r, c] = mu.cpu().numpy().T
            out[cfg.latent_dim, r, c] = m
    return _feature_raster(bathy, model, out)


__all__ = ["CONFIGS", "EncodedModel", "EncoderConfig", "INSTALL_HINT", "MIN_PATCHES",
           "encoded_features", "encoded_features_patchwise", "get_config", "load_model",
           "require_torch", "train", "window_valid"]
