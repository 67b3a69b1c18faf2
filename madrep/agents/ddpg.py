"""Deep Deterministic Policy Gradient (Lillicrap et al. 2015) with Gaussian or OU exploration.

OGBench-style interface: ``DDPGAgent.create(...)``, ``agent.update(batch) -> info``,
``agent.act(obs, step) -> actions``; fed by :mod:`madrep.agents.loop`.
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import torch
from torch import nn

from madrep.agents.common import mlp, seeded, soft_update

Shaping = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class DDPGConfig:
    """DDPG. Losses over a uniform batch B, actions scaled to the env's box [low, high]:

        y_i      = r_i + F(s_i, s'_i) + γ (1 − d_i) Q_φ⁻(s'_i, μ_θ⁻(s'_i))
        L(φ)     = 1/|B| Σ_i (Q_φ(s_i, a_i) − y_i)²                 (critic)
        L(θ)     = −1/|B| Σ_i Q_φ(s_i, μ_θ(s_i))                    (actor)
        φ⁻ ← τφ + (1 − τ)φ⁻,  θ⁻ ← τθ + (1 − τ)θ⁻                  (after every update)

    Exploration: a = clip(μ_θ(s) + σ·(high − low)/2 · n), n Gaussian or Ornstein–Uhlenbeck
    (n ← n − θ_OU n dt + √dt N(0, 1), reset every episode); uniform random actions for the first ``learning_starts``
    steps. F is the optional reward-shaping hook, d the termination flag.
    """

    actor_hidden: tuple[int, ...] = (128, 128)
    critic_hidden: tuple[int, ...] = (128, 128)
    actor_lr: float = 1e-3
    critic_lr: float = 1e-3
    gamma: float = 0.99  # discount γ
    tau: float = 0.005  # Polyak rate of both target networks
    batch_size: int = 128
    buffer_size: int = 100_000
    learning_starts: int = 1_000  # uniform-random env steps before the first update
    train_freq: int = 1  # env steps between update rounds
    gradient_steps: int = 1  # updates per round
    noise: str = "gaussian"  # "gaussian" or "ou"
    noise_sigma: float = 0.1  # noise scale, as a fraction of the action half-range
    ou_theta: float = 0.15  # OU mean reversion
    ou_dt: float = 1e-2  # OU time step

    def to_dict(self) -> dict:
        return asdict(self)


class Actor(nn.Module):
    """μ_θ(s): tanh-squashed MLP rescaled to the action box."""

    def __init__(self, obs_dim: int, act_dim: int, hidden, low: np.ndarray, high: np.ndarray) -> None:
        super().__init__()
        self.net = mlp(obs_dim, hidden, act_dim)
        self.register_buffer("center", torch.as_tensor((high + low) / 2.0, dtype=torch.float32))
        self.register_buffer("scale", torch.as_tensor((high - low) / 2.0, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.center + self.scale * torch.tanh(self.net(obs))


class Critic(nn.Module):
    """Q_φ(s, a)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden) -> None:
        super().__init__()
        self.net = mlp(obs_dim + act_dim, hidden, 1)

    def forward(self, obs: torch.Tensor, act: torch.Tensor) -> torch.Tensor:
        return self.net(torch.cat([obs, act], dim=1)).squeeze(1)


def ddpg_target(rewards: torch.Tensor, terminated: torch.Tensor, q_next: torch.Tensor, gamma: float) -> torch.Tensor:
    """Critic target y = r + γ(1 − d) Q_φ⁻(s', μ_θ⁻(s'))."""
    return rewards + gamma * (1.0 - terminated) * q_next


class DDPGAgent:
    """Actor, critic, their target copies, optimisers and exploration noise."""

    def __init__(self, actor: Actor, critic: Critic, config: DDPGConfig, low: np.ndarray, high: np.ndarray,
                 rng: np.random.Generator, shaping: Shaping | None = None) -> None:
        self.actor, self.critic = actor, critic
        self.actor_target = copy.deepcopy(actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(actor.parameters(), lr=config.actor_lr)
        self.critic_opt = torch.optim.Adam(critic.parameters(), lr=config.critic_lr)
        self.config, self.low, self.high, self.rng, self.shaping = config, low, high, rng, shaping
        self.ou_state: np.ndarray | None = None
        self.n_updates = 0

    @classmethod
    def create(cls, seed: int, obs_dim: int, low: np.ndarray, high: np.ndarray, config: DDPGConfig | None = None,
               shaping: Shaping | None = None) -> "DDPGAgent":
        """A fresh agent for actions in the box [low, high]; everything depends only on ``seed``."""
        cfg = config or DDPGConfig()
        if cfg.noise not in ("gaussian", "ou"):
            raise ValueError(f"noise must be 'gaussian' or 'ou', not {cfg.noise!r}")
        low = np.asarray(low, dtype=np.float32).ravel()
        high = np.asarray(high, dtype=np.float32).ravel()
        with seeded(seed):
            actor = Actor(obs_dim, len(low), cfg.actor_hidden, low, high)
            critic = Critic(obs_dim, len(low), cfg.critic_hidden)
        return cls(actor, critic, cfg, low, high, np.random.default_rng(seed), shaping)

    def reset(self) -> None:
        """Start of an episode: restart the OU process."""
        self.ou_state = None

    def _noise(self, shape: tuple[int, ...]) -> np.ndarray:
        cfg = self.config
        if cfg.noise == "gaussian":
            return self.rng.standard_normal(shape)
        if self.ou_state is None or self.ou_state.shape != shape:
            self.ou_state = np.zeros(shape)
        self.ou_state = self.ou_state - cfg.ou_theta * self.ou_state * cfg.ou_dt + np.sqrt(cfg.ou_dt) * self.rng.standard_normal(shape)
        return self.ou_state

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int | None = None, explore: bool = True) -> np.ndarray:
        """Noisy actions (B, act_dim) for observations (B, obs_dim); μ_θ(s) when not exploring."""
        obs = np.asarray(obs, dtype=np.float32)
        if explore and step is not None and step < self.config.learning_starts:
            return self.rng.uniform(self.low, self.high, size=(len(obs), len(self.low))).astype(np.float32)
        a = self.actor(torch.as_tensor(obs)).numpy()
        if explore:
            half = (self.high - self.low) / 2.0
            a = a + self.config.noise_sigma * half * self._noise(a.shape)
        return np.clip(a, self.low, self.high).astype(np.float32)

    def update(self, batch: dict[str, np.ndarray]) -> dict:
        """One critic and one actor step, then Polyak updates of both targets."""
        cfg = self.config
        obs = torch.as_tensor(batch["obs"], dtype=torch.float32)
        next_obs = torch.as_tensor(batch["next_obs"], dtype=torch.float32)
        actions = torch.as_tensor(batch["actions"], dtype=torch.float32).reshape(len(obs), -1)
        rewards = np.asarray(batch["rewards"], dtype=np.float32)
        if self.shaping is not None:
            rewards = rewards + np.asarray(self.shaping(batch["obs"], batch["next_obs"]), dtype=np.float32)
        terminated = torch.as_tensor(batch["terminated"], dtype=torch.float32)
        weights = torch.as_tensor(batch.get("weights", np.ones(len(rewards), np.float32)), dtype=torch.float32)
        with torch.no_grad():
            y = ddpg_target(torch.as_tensor(rewards), terminated,
                            self.critic_target(next_obs, self.actor_target(next_obs)), cfg.gamma)
        q = self.critic(obs, actions)
        td = y - q
        critic_loss = (weights * td.pow(2)).mean()
        self.critic_opt.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_opt.step()
        actor_loss = -self.critic(obs, self.actor(obs)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        soft_update(self.critic_target, self.critic, cfg.tau)
        soft_update(self.actor_target, self.actor, cfg.tau)
        self.n_updates += 1
        return {"critic_loss": float(critic_loss.detach()), "actor_loss": float(actor_loss.detach()), "td_errors": td.detach().numpy()}
