"""Pieces shared by the agents: small MLPs, target-network updates, seeded construction, the greedy
evaluation episode, argmax with tie-breaking rules, the episode-boundary hook of ``learn``."""
from __future__ import annotations

import contextlib
from typing import Any, Callable, Hashable, Iterator, Sequence

import numpy as np
import torch
from torch import nn

from madrep.models.encoders import InputFeatures

EVAL_EPS = 0.05  # ε of the "greedy" evaluation of neural policies (walls can trap a purely greedy network)

# Every agent's ``learn(env, steps, on_episode, *, seed, start=0, boundary=None)`` calls ``boundary(step)`` at the end
# of each episode, before the next ``env.reset()``: where ``madrep train-agent`` checkpoints (the agent holds no
# episode in progress there, and a world continues from its generator). ``start`` > 0 continues such a checkpoint:
# the loop resumes at step ``start + 1`` with ``env.reset()`` (no seed: the world's generator was restored).
Boundary = Callable[[int], None]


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


def run_episode(env: Any, act: Callable[[Any, dict], int], seed: int | None = None) -> tuple[float, int]:
    """One episode from ``env.reset(seed=seed)`` with ``act(obs, info) -> action`` (the agents'
    ``greedy_episode``): (return, length)."""
    obs, info = env.reset(seed=seed)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(act(obs, info))
        total, n = total + r, n + 1
        if term or trunc:
            return total, n


def option_policy(act: Callable[[Any, Hashable, Any], tuple[int, Any]], place: Callable[[Any, dict], Hashable],
                  limit: int) -> Callable[[Any, dict], int]:
    """``act(obs, info) -> action`` for :func:`run_episode` of a two-level policy (one per episode):
    ``act(obs, key, option) -> (action, option)`` runs ``option`` (None: choose one) in the abstract
    state ``key = place(obs, info)``; the option ends when the key changes or after ``limit`` steps."""
    run: dict[str, Any] = {}

    def step(obs: Any, info: dict) -> int:
        key = place(obs, info)
        if not run:
            run.update(key=key, option=None, t=0)
        elif key != run["key"] or run["t"] >= limit:
            run.update(option=None, t=0)
        run["key"] = key
        a, run["option"] = act(obs, key, run["option"])
        run["t"] += 1
        return a

    return step


def greedy_random_ties(values: np.ndarray, rng: np.random.Generator) -> int:
    """argmax with ties broken uniformly at random."""
    best = np.flatnonzero(values >= values.max() - 1e-12)
    return int(best[rng.integers(len(best))]) if len(best) > 1 else int(best[0])


def greedy_fewest_ties(values: np.ndarray, counts: Callable[[np.ndarray], np.ndarray], rng: np.random.Generator) -> int:
    """argmax with ties broken toward the fewest ``counts(tied positions)`` (count-based, not in the thesis: the
    ``visits`` choice of --manager-ties / --smdp-ties), then uniformly at random (one draw of ``rng``
    even without a tie, unlike ``greedy_random_ties``: the runs measured with it drew so)."""
    best = np.flatnonzero(values >= values.max() - 1e-12)
    if len(best) > 1:
        n = np.asarray(counts(best))
        best = best[n <= n.min()]
    return int(best[rng.integers(len(best))])


class ObsScale(nn.Module):
    """Fixed affine map of bounded observation coordinates onto [-1, 1]; unbounded ones pass through.

    MountainCar's velocity lives in ±0.07 and its position in [-1.2, 0.6]: without this the
    Q-network barely sees the velocity, and DDQN needs many more episodes to leave the valley.
    """

    def __init__(self, low, high) -> None:
        super().__init__()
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


def input_map(obs_space: Any, bins: int) -> tuple[nn.Module, int]:
    """The input layer of the workers' MLPs (DDQN and SIL; ``--input-bins``) and its width: the observation
    scaled to [-1, 1] (``ObsScale``), plus ``bins`` radial-basis features per coordinate over the observation
    box when ``bins`` > 1 (the encoders' ``InputFeatures``)."""
    scale = ObsScale(obs_space.low, obs_space.high)
    if bins > 1:
        lo, hi = torch.as_tensor(np.ravel(obs_space.low)), torch.as_tensor(np.ravel(obs_space.high))
        first = InputFeatures(lo, hi, scale.center, scale.scale, bins=bins)
        return first, int(first.out_dim)
    return scale, int(np.prod(tuple(obs_space.shape)))
