"""Compression networks f_psi(z|s): observation -> logits over |Z| regions (thesis §6.1.1, Table 6.1).

Two encoders, chosen by ``arch["encoder"]``:

* ``mlp``: vector observations, standardised and expanded into radial-basis features
  (:class:`madrep.models.encoders.InputFeatures`), then an MLP with SELU activations and (with
  ``batchnorm``) BatchNorm1d on the last hidden layer as in Table 6.1.
* ``cnn``: image observations (C, H, W), the Table 6.1 network: CONV1(16, 1x1) BN, CONV2(32, 5x5) BN,
  CONV3(32, 3x3) BN, FC1(64) BN1d, FC(|Z|), SELU activations, pixels scaled by 1/255.

The architecture is rebuilt from a plain dict stored in the run's config.json; the weights (input
statistics included, as buffers) come from safetensors, so loading executes no code.
"""
from __future__ import annotations

from typing import Any, Sequence

import torch
from torch import nn

from .encoders import InputFeatures, hidden_widths, mlp


class MLPCompression(nn.Module):
    """f_psi(.|s) logits for flat vector observations."""

    def __init__(self, features: InputFeatures, n_regions: int, hidden: Sequence[int] = (128, 128), batchnorm: bool = True) -> None:
        super().__init__()
        self.features = features
        # BatchNorm1d on the last hidden layer, as FC1(64) + BatchNorm1D in Table 6.1
        self.net = mlp(features.out_dim, hidden, n_regions, act=nn.SELU, batchnorm_last=batchnorm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.features(x.flatten(1) if x.dim() > 2 else x))


class CNNCompression(nn.Module):
    """f_psi(.|s) logits for image observations (C, H, W), the network of Table 6.1."""

    def __init__(self, obs_shape: tuple[int, ...], n_regions: int, scale: float = 1.0 / 255.0) -> None:
        super().__init__()
        if len(obs_shape) != 3:
            raise ValueError(f"CNNCompression needs (C, H, W) observations, got shape {obs_shape}")
        c, h, w = obs_shape
        self.scale = float(scale)
        self.conv = nn.Sequential(
            nn.Conv2d(c, 16, 1), nn.BatchNorm2d(16), nn.SELU(),
            nn.Conv2d(16, 32, 5, padding=2), nn.BatchNorm2d(32), nn.SELU(),
            nn.Conv2d(32, 32, 3, padding=1), nn.BatchNorm2d(32), nn.SELU(),
        )
        self.head = nn.Sequential(
            nn.Flatten(), nn.Linear(32 * h * w, 64), nn.BatchNorm1d(64), nn.SELU(), nn.Linear(64, n_regions)
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.conv(x.float() * self.scale))


def build_compression_net(arch: dict[str, Any], stats: dict[str, torch.Tensor] | None = None) -> nn.Module:
    """Build f_psi from ``arch`` (obs_shape, encoder, n_regions, hidden, bins, batchnorm, live;
    ``hidden`` read by :func:`madrep.models.encoders.hidden_widths`).

    ``stats`` (low, high, mean, std of the training observations) initialise the input features of
    the MLP; without them placeholders are used that ``load_state_dict`` overwrites.
    """
    obs_shape = tuple(int(k) for k in arch["obs_shape"])
    k = int(arch["n_regions"])
    if arch["encoder"] == "cnn":
        return CNNCompression(obs_shape, k)
    n = 1
    for d in obs_shape:
        n *= d
    if stats is None:
        live = torch.tensor(arch["live"], dtype=torch.bool)
        stats = {"low": torch.zeros(n), "high": live.float(), "mean": torch.zeros(n), "std": torch.ones(n)}
    feats = InputFeatures(stats["low"], stats["high"], stats["mean"], stats["std"], bins=int(arch["bins"]))
    return MLPCompression(feats, k, hidden=hidden_widths(arch), batchnorm=bool(arch.get("batchnorm", False)))
