"""Double DQN with prioritized experience replay (Van Hasselt et al. 2016; Schaul et al. 2015).

OGBench-style interface: ``DDQNAgent.create(...)``, ``agent.update(batch) -> info``,
``agent.act(obs, step) -> actions``. The online loop that feeds it lives in
:mod:`madrep.agents.loop`.
"""
from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from madrep.agents.common import ObsScale, mlp, seeded, soft_update

Shaping = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass
class DDQNConfig:
    """Double DQN + PER. Loss over a prioritized batch B (eqs. 2.23–2.27):

        y_i  = r_i + F(s_i, s'_i) + γ (1 − d_i) Q_θ⁻(s'_i, argmax_a Q_θ(s'_i, a))   (eq. 2.25)
        δ_i  = y_i − Q_θ(s_i, a_i)                                                  (eq. 2.24)
        L(θ) = 1/|B| Σ_i w_i · Huber_κ(δ_i),   w_i = (N·P(i))^-β / max_j w_j
        p_i  = (|δ_i| + ε)^α,   P(i) = p_i / Σ_k p_k                              (eqs. 2.26, 2.27)

    F is the optional reward-shaping hook (0 without one), d_i the termination flag (truncation is
    not termination). θ⁻ follows θ by a hard copy every ``target_update_interval`` updates when
    ``tau == 1``, else by Polyak averaging θ⁻ ← τθ + (1 − τ)θ⁻ after every update.
    """

    hidden: tuple[int, ...] = (128, 128)  # Q-network hidden layers
    lr: float = 1e-3  # Adam learning rate
    gamma: float = 0.99  # discount γ
    batch_size: int = 64
    buffer_size: int = 50_000  # replay capacity (transitions)
    learning_starts: int = 500  # env steps before the first update
    train_freq: int = 1  # env steps between update rounds
    gradient_steps: int = 1  # updates per round
    tau: float = 1.0  # 1 = hard target copies, < 1 = Polyak rate per update
    target_update_interval: int = 250  # updates between hard copies (tau == 1)
    eps_start: float = 1.0  # ε-greedy: linear decay from eps_start ...
    eps_end: float = 0.05  # ... to eps_end ...
    eps_decay_steps: int = 5_000  # ... over this many env steps
    huber_delta: float = 1.0  # κ of the Huber loss
    max_grad_norm: float = 10.0  # gradient clipping (0 = off)
    per: bool = True  # prioritized replay (False = uniform)
    per_alpha: float = 0.6  # α: how much prioritisation (0 = uniform)
    per_beta0: float = 0.4  # β at the start, annealed linearly to 1 ...
    per_beta_steps: int = 20_000  # ... over this many sampled batches
    per_eps: float = 1e-6  # ε: keeps every priority positive
    bins: int = 0  # radial-basis input features per coordinate of vector observations (0: raw; the numpy MLP of agents.hrl.workers)

    def to_dict(self) -> dict:
        return asdict(self)


def epsilon_at(step: int, cfg: DDQNConfig) -> float:
    """Linearly decayed exploration rate ε of the ε-greedy policy at env step ``step``."""
    frac = min(1.0, step / max(1, cfg.eps_decay_steps))
    return cfg.eps_start + frac * (cfg.eps_end - cfg.eps_start)


def ddqn_target(q_next_online: torch.Tensor, q_next_target: torch.Tensor, rewards: torch.Tensor,
                terminated: torch.Tensor, gamma: float) -> torch.Tensor:
    """Double DQN target y = r + γ(1 − d) Q_θ⁻(s', argmax_a Q_θ(s', a)) (eq. 2.25)."""
    a_star = q_next_online.argmax(dim=1, keepdim=True)
    return rewards + gamma * (1.0 - terminated) * q_next_target.gather(1, a_star).squeeze(1)


@dataclass
class DDQNAgent:
    """Q-network, its target copy, optimiser and exploration state."""

    q: torch.nn.Module
    q_target: torch.nn.Module
    optimizer: torch.optim.Optimizer
    config: DDQNConfig
    n_actions: int
    rng: np.random.Generator
    shaping: Shaping | None = None
    n_updates: int = 0
    info: dict = field(default_factory=dict)

    @classmethod
    def create(cls, seed: int, obs_dim: int, n_actions: int, config: DDQNConfig | None = None,
               shaping: Shaping | None = None, obs_low=None, obs_high=None) -> "DDQNAgent":
        """A fresh agent whose weights and exploration depend only on ``seed``.

        ``obs_low`` / ``obs_high`` (the observation space's bounds) put a fixed :class:`ObsScale`
        in front of the Q-network.
        """
        cfg = config or DDQNConfig()
        with seeded(seed):
            q = mlp(obs_dim, cfg.hidden, n_actions)
        if obs_low is not None and obs_high is not None:
            q = torch.nn.Sequential(ObsScale(obs_low, obs_high), *q)
        q_target = copy.deepcopy(q).requires_grad_(False)
        opt = torch.optim.Adam(q.parameters(), lr=cfg.lr)
        return cls(q, q_target, opt, cfg, int(n_actions), np.random.default_rng(seed), shaping)

    def reset(self) -> None:
        """Start of an episode (nothing to reset for ε-greedy)."""

    @torch.no_grad()
    def act(self, obs: np.ndarray, step: int | None = None, explore: bool = True) -> np.ndarray:
        """ε-greedy actions (B,) for a batch of observations (B, obs_dim); greedy when not exploring."""
        obs_t = torch.as_tensor(np.asarray(obs, dtype=np.float32))
        greedy = self.q(obs_t).argmax(dim=1).numpy()
        if not explore:
            return greedy
        eps = epsilon_at(int(step or 0), self.config)
        rand = self.rng.random(len(greedy)) < eps
        return np.where(rand, self.rng.integers(self.n_actions, size=len(greedy)), greedy)

    def update(self, batch: dict[str, np.ndarray]) -> dict:
        """One gradient step on the IS-weighted Huber TD loss; returns ``td_errors`` for PER."""
        cfg = self.config
        obs = torch.as_tensor(batch["obs"], dtype=torch.float32)
        next_obs = torch.as_tensor(batch["next_obs"], dtype=torch.float32)
        actions = torch.as_tensor(batch["actions"], dtype=torch.int64).reshape(-1, 1)
        rewards = np.asarray(batch["rewards"], dtype=np.float32)
        if self.shaping is not None:
            rewards = rewards + np.asarray(self.shaping(batch["obs"], batch["next_obs"]), dtype=np.float32)
        rewards_t = torch.as_tensor(rewards)
        terminated = torch.as_tensor(batch["terminated"], dtype=torch.float32)
        weights = torch.as_tensor(batch.get("weights", np.ones(len(rewards), np.float32)), dtype=torch.float32)
        q_all = self.q(torch.cat([obs, next_obs]))  # one forward pass for s and s'
        with torch.no_grad():
            y = ddqn_target(q_all[len(obs):], self.q_target(next_obs), rewards_t, terminated, cfg.gamma)
        q_sa = q_all[: len(obs)].gather(1, actions).squeeze(1)
        td = y - q_sa
        loss = (weights * F.huber_loss(q_sa, y, reduction="none", delta=cfg.huber_delta)).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(self.q.parameters(), cfg.max_grad_norm)
        self.optimizer.step()
        self.n_updates += 1
        if cfg.tau < 1.0:
            soft_update(self.q_target, self.q, cfg.tau)
        elif self.n_updates % cfg.target_update_interval == 0:
            soft_update(self.q_target, self.q, 1.0)
        return {"loss": float(loss.detach()), "td_errors": td.detach().numpy(), "q_mean": float(q_sa.detach().mean())}
