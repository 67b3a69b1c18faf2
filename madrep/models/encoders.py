"""Encoders phi_theta: observation -> R^dim (thesis §7.1.2). MLP for vectors, CNN for images.

Vector inputs are first standardised with statistics of the training data (stored in the run, so
a loaded embedding reproduces them) and optionally expanded into per-coordinate radial-basis
features ("soft one-hot bins" spanning the data range). The expansion lets a small MLP cut sharply
at walls that separate observations which are close in input space, while staying a smooth
function that answers for observations never seen (jittered or continuous states).
"""
from __future__ import annotations

from typing import Any, Sequence

import torch
from torch import nn


class InputFeatures(nn.Module):
    """x -> [(x - mean) / std, rbf_1(x_1) .. rbf_B(x_1), .., rbf_B(x_n)].

    rbf_b(x_i) = exp(-((x_i - c_ib) / w_i)^2 / 2) (0 below 1e-4) with B centres c_ib evenly spread over the data
    range [low_i, high_i] and width w_i = (high_i - low_i) / (B - 1). Coordinates that take a single
    value in the data get no bins (their width would be 0).
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, bins: int = 0) -> None:
        super().__init__()
        self.register_buffer("mean", mean.float().clone())
        self.register_buffer("std", std.float().clamp_min(1e-6).clone())
        self.bins = int(bins)
        span = (high - low).float()
        live = span > 1e-6
        self.register_buffer("live", live.clone())
        if self.bins > 1:
            t = torch.linspace(0.0, 1.0, self.bins)
            centres = low.float()[:, None] + span[:, None] * t[None, :]
            width = (span / (self.bins - 1)).clamp_min(1e-6)
            self.register_buffer("centres", centres[live])
            self.register_buffer("width", width[live])
        self.out_dim = int(mean.numel()) + (int(live.sum()) * self.bins if self.bins > 1 else 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rbf = (self.centres, self.width) if self.bins > 1 else None
        return input_features(x.float(), self.mean, self.std, self.live, rbf, torch)

    def arrays(self) -> dict:
        """The buffers as numpy arrays, for :func:`input_features` with ``xp=numpy`` (the numpy Q-networks)."""
        return {k: v.numpy().copy() for k, v in self.named_buffers()}


def radial_basis(u, xp):
    """exp(-u²/2) of the scaled distances ``u`` to the centres, its tails below 1e-4 set to 0 (tiny values would be
    denormal floats, which slow matmuls ~3x); torch (``xp=torch``) or numpy."""
    r = xp.exp(-0.5 * (u * u))
    return xp.where(r < 1e-4, xp.zeros_like(r), r)


def input_features(x, mean, std, live, rbf, xp):
    """The map of :class:`InputFeatures` on torch tensors (``xp=torch``) or numpy arrays (``xp=numpy``):
    [(x - mean) / std, rbf_b(x_i) for the live coordinates i], ``rbf = (centres, width)`` or None (no bins)."""
    feats = [(x - mean) / std]
    if rbf is not None:
        centres, width = rbf
        r = radial_basis((x[..., live, None] - centres) / width[:, None], xp)
        feats.append(r.reshape(*r.shape[:-2], -1))
    return xp.concatenate(feats, axis=-1)


def hidden_widths(arch: dict[str, Any]) -> tuple[int, ...]:
    """The hidden-layer widths a run's ``arch`` records: a list, or (runs written before ``--hidden`` took
    widths) one width and a layer count (``"hidden": 128, "layers": 2`` = 128,128)."""
    hidden = arch["hidden"]
    if isinstance(hidden, (list, tuple)):
        return tuple(int(w) for w in hidden)
    return (int(hidden),) * int(arch.get("layers", 2))


def mlp(n_in: int, widths: Sequence[int], n_out: int, act: type[nn.Module] = nn.ReLU, batchnorm_last: bool = False) -> nn.Sequential:
    """(Linear(w) [BatchNorm1d on the last] act) for each hidden width w, then Linear(n_out)."""
    mods: list[nn.Module] = []
    n = n_in
    for i, w in enumerate(widths):
        mods.append(nn.Linear(n, int(w)))
        if batchnorm_last and i == len(widths) - 1:
            mods.append(nn.BatchNorm1d(int(w)))
        mods.append(act())
        n = int(w)
    mods.append(nn.Linear(n, n_out))
    return nn.Sequential(*mods)


class ProjectionFeatures(nn.Module):
    """x -> ((x * scale - mean) @ axes) / std: a fixed projection of frames (or any wide input) on their top
    principal components (computed from a sample of the training data; buffers, saved with the weights).

    The features of frames no gradient reaches: the trainer computes them once for the dataset when the table
    is small (``madrep.train.mad_embedding``), so an MLP on them trains at the speed of a vector observation.
    """

    def __init__(self, mean: torch.Tensor, axes: torch.Tensor, std: torch.Tensor, scale: float = 1.0) -> None:
        super().__init__()
        self.scale = float(scale)
        self.register_buffer("mean", mean.float().clone())
        self.register_buffer("axes", axes.float().clone())
        self.register_buffer("std", std.float().clamp_min(1e-6).clone())
        self.out_dim = int(axes.shape[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x.flatten(1).float() * self.scale - self.mean) @ self.axes) / self.std


class MLPEncoder(nn.Module):
    """phi(x) = MLP(InputFeatures(x)) for flat vector observations."""

    def __init__(self, features: InputFeatures, dim: int = 64, hidden: Sequence[int] = (256, 256)) -> None:
        super().__init__()
        self.features = features
        self.net = mlp(features.out_dim, hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.features(x.flatten(1) if x.dim() > 2 else x))


class CNNEncoder(nn.Module):
    """phi(x) for image observations (H, W, C) or (C, H, W); pixels are multiplied by ``scale``."""

    def __init__(self, obs_shape: tuple[int, ...], dim: int = 64, hidden: int = 256, channels_last: bool | None = None, scale: float = 1.0 / 255.0) -> None:
        super().__init__()
        self.scale = float(scale)
        if len(obs_shape) != 3:
            raise ValueError(f"CNNEncoder needs (H, W, C) or (C, H, W) observations, got shape {obs_shape}")
        self.channels_last = obs_shape[-1] <= 4 if channels_last is None else channels_last
        c, h, w = (obs_shape[2], obs_shape[0], obs_shape[1]) if self.channels_last else obs_shape
        self.conv = nn.Sequential(
            nn.Conv2d(c, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1), nn.ReLU(),
        )
        with torch.no_grad():
            n = self.conv(torch.zeros(1, c, h, w)).numel()
        self.head = nn.Sequential(nn.Flatten(), nn.Linear(n, hidden), nn.ReLU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x.float() * self.scale
        if self.channels_last:
            x = x.permute(0, 3, 1, 2)
        return self.head(self.conv(x))


def default_bins(obs_dim: int) -> int:
    """Radial-basis bins per coordinate: many for low-dimensional states, none for wide inputs."""
    if obs_dim <= 4:
        return 32
    if obs_dim <= 16:
        return 8
    return 0


