"""One Double DQN + PER learner with Table 6.1's networks and epsilon-greedy schedule: the learner of an HRL
worker (:mod:`madrep.agents.hrl.workers`, one per option) and of the flat DDQN-PER baseline
(:class:`madrep.agents.baselines.DDQNPer`). Vector observations use an MLP, images the CNN of Table 6.1:
CONV(32, 7×7, stride 1) - FC(32) - FC(32).
"""
from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from madrep.agents.common import EVAL_EPS, input_map, mlp, seeded
from madrep.agents.ddqn import DDQNAgent, DDQNConfig
from madrep.agents.numpy_q import NumpyDDQN, NumpyMLP
from madrep.agents.replay import PrioritizedReplayBuffer


class TableCNN(nn.Module):
    """Table 6.1's worker network over (C, H, W) uint8 images: CONV1(32, (7, 7), (1, 1)) - FC1(32) - FC2(32) - Q."""

    def __init__(self, obs_shape: tuple[int, ...], n_actions: int) -> None:
        super().__init__()
        c, h, w = obs_shape
        self.conv = nn.Conv2d(c, 32, 7, stride=1, padding=3)
        self.head = nn.Sequential(nn.ReLU(), nn.Flatten(), nn.Linear(32 * h * w, 32), nn.ReLU(), nn.Linear(32, 32), nn.ReLU(), nn.Linear(32, n_actions))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.conv(x.float() / 255.0))


def make_q_agent(seed: int, obs_space: Any, n_actions: int, cfg: DDQNConfig) -> DDQNAgent | NumpyDDQN:
    """A DDQN agent with an MLP (vector observations, scaled to [-1, 1], with ``cfg.bins`` radial-basis
    features per coordinate when > 1; in numpy, ``NumpyDDQN``, the same update ~10x faster) or Table 6.1's
    CNN (images; torch)."""
    shape = tuple(obs_space.shape)
    with seeded(seed):
        if len(shape) == 3:
            q: nn.Module = TableCNN(shape, n_actions)
        else:
            first, n_in = input_map(obs_space, cfg.bins)
            q = nn.Sequential(first, *mlp(n_in, cfg.hidden, n_actions))
            return NumpyDDQN(NumpyMLP.from_torch(q), cfg, n_actions, np.random.default_rng(seed))
    q_target = copy.deepcopy(q).requires_grad_(False)
    opt = torch.optim.Adam(q.parameters(), lr=cfg.lr, foreach=True)
    return DDQNAgent(q, q_target, opt, cfg, n_actions, np.random.default_rng(seed))


def ddqn_config(cfg: Any) -> DDQNConfig:
    """The DDQN config of a worker (and of the flat DDQN-PER baseline) from an AgentConfig."""
    return DDQNConfig(hidden=tuple(cfg.hidden), lr=cfg.lr, gamma=cfg.gamma, batch_size=cfg.batch_size, buffer_size=cfg.buffer_size,
                      learning_starts=cfg.learning_starts, tau=cfg.tau, per=True, per_alpha=cfg.per_alpha, per_beta0=cfg.per_beta,
                      per_beta_steps=max(1, cfg.steps), max_grad_norm=0.0, bins=cfg.input_bins)


class EpsilonGreedy:
    """ε ← max(ε_min, ε · decay) after every action (Table 6.1's ε-greedy decay)."""

    def __init__(self, decay: float, minimum: float, start: float = 1.0) -> None:
        self.eps, self.decay, self.minimum = float(start), float(decay), float(minimum)

    def step(self) -> float:
        eps = self.eps
        self.eps = max(self.minimum, self.eps * self.decay)
        return eps


class Worker:
    """The DDQN-PER learner of one option o_{z,z'}; ε comes from a schedule shared by all workers."""

    def __init__(self, agent: DDQNAgent, buffer: PrioritizedReplayBuffer, target: int, explore: EpsilonGreedy) -> None:
        self.agent, self.buffer, self.target = agent, buffer, int(target)
        self.explore = explore
        self.rng = agent.rng

    def act(self, obs: np.ndarray, greedy: bool = False, mapped: np.ndarray | None = None) -> int:
        """ε-greedy action; ``mapped``: the observation's mapped input row (an :class:`ObsTable` row), if known."""
        eps = EVAL_EPS if greedy else self.explore.eps
        if self.rng.random() < eps:
            return int(self.rng.integers(self.agent.n_actions))
        if mapped is not None:
            return int(self.agent.net.forward_mapped(mapped[None])[0][0].argmax())
        return int(greedy_action(self.agent, obs))


def greedy_action(agent: DDQNAgent | NumpyDDQN, obs: np.ndarray) -> int:
    """argmax_a Q(obs, a) of a numpy or torch DDQN learner."""
    if isinstance(agent, NumpyDDQN):
        return int(agent.q_values(np.asarray(obs)[None])[0].argmax())
    with torch.no_grad():
        return int(agent.q(torch.as_tensor(np.asarray(obs)[None])).argmax(1)[0])
