"""Self-Imitation Learning (Oh et al. 2018; thesis eq. 2.38, Tables 5.1 / 6.2): A2C plus the SIL loss over prioritized replay.

OGBench-style: ``SILAgent.create(env, config, seed)``, ``agent.act(obs)``, ``agent.update(rollout)``
(one A2C step), ``agent.sil_update()`` (one SIL step), ``agent.learn(env, steps, on_episode)``.

A2C on n-step rollouts (n = ``sil_n_steps``), bootstrapped returns R_t = Σ_k γ^k r_{t+k} + γ^n V(s_{t+n}):

    L_a2c = E[−log π(a|s) (R − V(s))] + ½ E[(R − V(s))²] − α E[H(π(·|s))]

SIL replays (s, a, R) with R the discounted return-to-go of a finished episode, sampled with
priority ((R − V(s))_+ + ε)^ϑ (prioritized replay, importance weights with β):

    L_sil = E[−log π(a|s) (R − V(s))_+] + β^sil · ½ E[((R − V(s))_+)²]       (eq. 2.38)

The network is the workers' (Table 6.2: "same as worker"): the MLP torso (CNN for images) with a
policy and a value head.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from madrep.agents.common import ObsScale, mlp, seeded
from madrep.agents.replay import PrioritizedReplayBuffer


def sil_loss(logp_a: torch.Tensor, value: torch.Tensor, ret: torch.Tensor, weights: torch.Tensor, value_weight: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 2.38: −log π(a|s)(R − V(s))_+ + β^sil ½ ((R − V(s))_+)², importance-weighted; returns (loss, (R − V)_+)."""
    adv = (ret - value).clamp_min(0.0)
    loss = (weights * (-logp_a * adv.detach() + value_weight * 0.5 * adv.square())).mean()
    return loss, adv.detach()


class ActorCritic(nn.Module):
    def __init__(self, obs_space: Any, n_actions: int, hidden: tuple[int, ...]) -> None:
        super().__init__()
        shape = tuple(obs_space.shape)
        if len(shape) == 3:
            from madrep.agents.hrl.workers import TableCNN

            self.torso: nn.Module = TableCNN(shape, 32).requires_grad_(True)
            width = 32
        else:
            width = int(hidden[-1])
            self.torso = nn.Sequential(ObsScale(obs_space.low, obs_space.high), *mlp(int(np.prod(shape)), hidden[:-1], width), nn.ReLU())
        self.pi, self.v = nn.Linear(width, n_actions), nn.Linear(width, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.torso(x)
        return self.pi(h), self.v(h).squeeze(-1)


class SILAgent:
    """A2C + SIL with prioritized replay of past good returns."""

    def __init__(self, net: ActorCritic, cfg: Any, obs_space: Any, seed: int) -> None:
        self.net, self.cfg = net, cfg
        self.opt = torch.optim.Adam(net.parameters(), lr=cfg.sil_lr, foreach=True)
        self.buffer = PrioritizedReplayBuffer(cfg.sil_buffer, tuple(obs_space.shape), obs_dtype=obs_space.dtype, alpha=cfg.per_alpha,
                                              beta0=cfg.per_beta, beta_steps=max(1, cfg.steps))
        self.rng = np.random.default_rng([seed, 17])
        self.n_actions = int(net.pi.out_features)

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "SILAgent":
        with seeded(seed):
            net = ActorCritic(env.observation_space, int(env.action_space.n), tuple(cfg.hidden))
        return cls(net, cfg, env.observation_space, seed)

    @torch.no_grad()
    def act(self, obs: np.ndarray, greedy: bool = False) -> int:
        logits, _ = self.net(torch.as_tensor(np.asarray(obs)[None]))
        if greedy:
            return int(logits.argmax(1)[0])
        p = torch.softmax(logits, 1)[0].numpy().astype(np.float64)
        return int(self.rng.choice(self.n_actions, p=p / p.sum()))

    def update(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> float:
        """One A2C step on a rollout with its bootstrapped n-step returns."""
        logits, v = self.net(torch.as_tensor(obs))
        logp = torch.log_softmax(logits, 1)
        a = torch.as_tensor(actions)[:, None]
        ret = torch.as_tensor(returns, dtype=torch.float32)
        adv = ret - v
        entropy = -(logp.exp() * logp).sum(1).mean()
        loss = (-logp.gather(1, a).squeeze(1) * adv.detach()).mean() + 0.5 * adv.square().mean() - self.cfg.sil_entropy * entropy
        self._step(loss)
        return float(loss.detach())

    def sil_update(self) -> None:
        """One SIL step (eq. 2.38) on a prioritized batch; priorities become (R − V(s))_+."""
        if len(self.buffer) < 2:
            return
        b = self.buffer.sample(min(self.cfg.sil_batch, len(self.buffer)), self.rng)
        logits, v = self.net(torch.as_tensor(b["obs"]))
        logp_a = torch.log_softmax(logits, 1).gather(1, torch.as_tensor(b["actions"])[:, None]).squeeze(1)
        loss, adv = sil_loss(logp_a, v, torch.as_tensor(b["rewards"]), torch.as_tensor(b["weights"]), self.cfg.sil_value_weight)
        self._step(loss)
        self.buffer.update_priorities(b["indices"], adv.numpy())

    def _step(self, loss: torch.Tensor) -> None:
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), 0.5)
        self.opt.step()

    def _store_episode(self, obs: list, actions: list, rewards: list) -> None:
        g, out = 0.0, np.zeros(len(rewards), np.float32)
        for t in range(len(rewards) - 1, -1, -1):
            g = rewards[t] + self.cfg.gamma * g
            out[t] = g
        if out.max() > 0:  # (R − V)_+ can only be positive where some return was (values start near 0)
            self.buffer.add(np.stack(obs), np.asarray(actions, np.int64), out, np.stack(obs), np.zeros(len(out), np.float32))

    def learn(self, env: Any, steps: int, on_episode: Callable[[int, float, int], None] | None = None, *, seed: int = 0) -> None:
        cfg = self.cfg
        obs, _ = env.reset(seed=seed)
        ep_obs, ep_act, ep_rew = [], [], []
        roll_o, roll_a, roll_r, roll_d = [], [], [], []
        for step in range(1, steps + 1):
            a = self.act(obs)
            obs2, r, term, trunc, _ = env.step(a)
            for lst, v in ((ep_obs, obs), (ep_act, a), (ep_rew, r), (roll_o, obs), (roll_a, a), (roll_r, r), (roll_d, term)):
                lst.append(v)
            obs = obs2
            done = term or trunc
            if len(roll_r) >= cfg.sil_n_steps or done:
                with torch.no_grad():
                    boot = 0.0 if term else float(self.net(torch.as_tensor(obs[None]))[1][0])
                rets = np.zeros(len(roll_r), np.float32)
                for t in range(len(roll_r) - 1, -1, -1):
                    boot = roll_r[t] + cfg.gamma * boot
                    rets[t] = boot
                self.update(np.stack(roll_o), np.asarray(roll_a, np.int64), rets)
                for _ in range(cfg.sil_updates):
                    self.sil_update()
                roll_o, roll_a, roll_r, roll_d = [], [], [], []
            if done:
                self._store_episode(ep_obs, ep_act, ep_rew)
                if on_episode is not None:
                    on_episode(step, float(np.sum(ep_rew)), len(ep_rew))
                obs, _ = env.reset()
                ep_obs, ep_act, ep_rew = [], [], []

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        obs, _ = env.reset(seed=seed)
        total, n = 0.0, 0
        while True:
            obs, r, term, trunc, _ = env.step(self.act(obs, greedy=self.rng.random() >= 0.05))
            total, n = total + r, n + 1
            if term or trunc:
                return total, n

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [], "options": [], "edges": []}
