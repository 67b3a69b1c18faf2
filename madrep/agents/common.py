"""Pieces shared by the agents: small MLPs, target-network updates, seeded construction."""
from __future__ import annotations

import contextlib
from typing import Iterator, Sequence

import torch
from torch import nn

EVAL_EPS = 0.05  # ε of the "greedy" evaluation of neural policies (walls can trap a purely greedy network)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int, activation: type[nn.Module] = nn.ReLU) -> nn.Sequential:
    """A plain multi-layer perceptron ``in_dim -> hidden... -> out_dim``."""
    layers: list[nn.Module] = []
    last = in_dim
    for h in hidden:
        layers += [nn.Linear(last, int(h)), activation()]
        last = int(h)
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging θ⁻ ← τ θ + (1 − τ) θ⁻ (τ = 1 is a hard copy)."""
    for tp, sp in zip(target.parameters(), source.parameters()):
        tp.lerp_(sp, tau)


@contextlib.contextmanager
def seeded(seed: int) -> Iterator[None]:
    """Run a block (network construction) under ``torch.manual_seed(seed)`` without touching the
    global generator outside it."""
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        yield


class ObsScale(nn.Module):
    """Fixed affine map of bounded observation coordinates onto [-1, 1]; unbounded ones pass through.

    MountainCar's velocity lives in ±0.07 and its position in [-1.2, 0.6]: without this the
    Q-network barely sees the velocity, and DDQN needs many more episodes to leave the valley.
    """

    def __init__(self, low, high) -> None:
        super().__init__()
        import numpy as np

        low = np.asarray(low, dtype=np.float64).ravel()
        high = np.asarray(high, dtype=np.float64).ravel()
        ok = np.isfinite(low) & np.isfinite(high)
        ok[ok] = (high[ok] > low[ok]) & (high[ok] - low[ok] < 1e6)
        center, scale = np.zeros_like(low), np.ones_like(low)
        center[ok], scale[ok] = (high[ok] + low[ok]) / 2, (high[ok] - low[ok]) / 2
        self.register_buffer("center", torch.as_tensor(center, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor(scale, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return (obs - self.center) / self.scale
