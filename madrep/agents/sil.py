"""Self-Imitation Learning (Oh et al. 2018; thesis eq. 2.38, Tables 5.1 / 6.2): A2C plus the SIL loss over prioritized replay.

OGBench-style: ``SILAgent.create(env, config, seed)``, ``agent.act(obs)``, ``agent.update(rollout)``
(one A2C step), ``agent.sil_update()`` (one SIL step), ``agent.learn(env, steps, on_episode)``.

A2C on n-step rollouts (n = ``sil_n_steps``), bootstrapped returns R_t = Σ_k γ^k r_{t+k} + γ^n V(s_{t+n}):

    L_a2c = E[−log π(a|s) (R − V(s))] + ½ E[(R − V(s))²] − α E[H(π(·|s))]

SIL replays (s, a, R) with R the discounted return-to-go of a finished episode, sampled with
priority ((R − V(s))_+ + ε)^ϑ (prioritized replay, importance weights with β):

    L_sil = E[−log π(a|s) (R − V(s))_+] + β^sil · ½ E[((R − V(s))_+)²]       (eq. 2.38)

The network is the workers' (Table 6.2: "same as worker"): the MLP torso (CNN for images) with a
policy and a value head; its input map is the workers' (``--input-bins`` radial-basis features, the
encoders' InputFeatures). Vector observations train it in numpy (``madrep.agents.numpy_ac``: the same
losses with their gradients by hand, ~4x faster than torch at these sizes; ``--sil-backend torch`` for autograd).

SIL-EXP (thesis §5.3.1) is the same agent learning from r + β/√N(s') (``bonus=β``: count-based
exploration, Strehl and Littman 2008; N counts visits of each observation); the curves keep the
env reward. ``new_task()`` clears the replay (and the counts) between tasks (Fig. 5.6).
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from madrep.agents.common import EVAL_EPS, Boundary, input_map, mlp, run_episode, seeded
from madrep.agents.q_worker import TableCNN
from madrep.agents.replay import PrioritizedReplayBuffer


def sil_loss(logp_a: torch.Tensor, value: torch.Tensor, ret: torch.Tensor, weights: torch.Tensor, value_weight: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Eq. 2.38: −log π(a|s)(R − V(s))_+ + β^sil ½ ((R − V(s))_+)², importance-weighted; returns (loss, (R − V)_+)."""
    adv = (ret - value).clamp_min(0.0)
    loss = (weights * (-logp_a * adv.detach() + value_weight * 0.5 * adv.square())).mean()
    return loss, adv.detach()


def count_bonus(counts: np.ndarray | int, beta: float) -> np.ndarray:
    """§5.3.1 (Strehl and Littman 2008): the count-based exploration bonus r_exp(s) = β / √N(s)."""
    return beta / np.sqrt(np.maximum(np.asarray(counts, dtype=np.float64), 1.0))


class VisitCounts:
    """N(s) per observation (exact bytes), incremented on every arrival; ``visit(obs)`` returns β/√N(s)."""

    def __init__(self, beta: float) -> None:
        self.beta, self.n = float(beta), {}

    def visit(self, obs: np.ndarray) -> float:
        k = obs.tobytes()
        c = self.n[k] = self.n.get(k, 0) + 1
        return float(count_bonus(c, self.beta))


def discounted_returns(rewards: np.ndarray, gamma: float, bootstrap: float = 0.0) -> np.ndarray:
    """R_t = Σ_{k ≥ t} γ^{k−t} r_k + γ^{T−t} · bootstrap for a trajectory of T rewards (vectorised)."""
    r = np.asarray(rewards, dtype=np.float64)
    t = len(r)
    if t == 0:
        return np.zeros(0, np.float32)
    g = gamma ** np.arange(t, dtype=np.float64)
    tail = np.cumsum((r * g)[::-1])[::-1] / g
    return (tail + bootstrap * gamma ** (t - np.arange(t))).astype(np.float32)


def n_step_returns(rewards: np.ndarray, values_next: np.ndarray, gamma: float, n: int, bootstrap: float) -> np.ndarray:
    """A2C's n-step returns R_t = Σ_{k<n} γ^k r_{t+k} + γ^n V(s_{t+n}) over one trajectory (vectorised);
    ``values_next[t]`` = V(s_{t+1}); the last n steps bootstrap from ``bootstrap`` (0 at a terminal)."""
    r = np.asarray(rewards, dtype=np.float64)
    t = len(r)
    full = discounted_returns(r, gamma, bootstrap).astype(np.float64)
    idx = np.arange(t)
    cut = idx + n < t
    out = full.copy()
    j = idx[cut] + n  # R_t = G_t − γ^n G_{t+n} + γ^n V(s_{t+n})
    out[cut] = full[cut] - gamma ** n * full[j] + gamma ** n * np.asarray(values_next, np.float64)[j - 1]
    return out.astype(np.float32)


class ActorCritic(nn.Module):
    """Torso (MLP over the scaled observation, or over its radial-basis features with ``bins`` > 1, the
    encoders' InputFeatures as the DDQN workers use; CNN for images) with a policy and a value head."""

    def __init__(self, obs_space: Any, n_actions: int, hidden: tuple[int, ...], bins: int = 0) -> None:
        super().__init__()
        shape = tuple(obs_space.shape)
        if len(shape) == 3:
            self.torso: nn.Module = TableCNN(shape, 32).requires_grad_(True)
            width = 32
        else:
            width = int(hidden[-1])
            first, n_in = input_map(obs_space, bins)
            self.torso = nn.Sequential(first, *mlp(n_in, hidden[:-1], width), nn.ReLU())
        self.pi, self.v = nn.Linear(width, n_actions), nn.Linear(width, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.torso(x)
        return self.pi(h), self.v(h).squeeze(-1)


class TorchAC:
    """The torch path of :class:`SILAgent` (images, and ``--sil-backend torch``): the losses of the module docstring by autograd."""

    def __init__(self, net: ActorCritic, cfg: Any) -> None:
        self.net, self.cfg, self.n_actions = net, cfg, int(net.pi.out_features)
        self.opt = torch.optim.Adam(net.parameters(), lr=cfg.sil_lr, foreach=True)

    @torch.no_grad()
    def policy_value(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        logits, v = self.net(torch.as_tensor(obs))
        return logits.numpy(), v.numpy()

    @torch.no_grad()
    def act_probs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(logits, π as float64) of one observation (a batch of 1)."""
        logits, _ = self.net(torch.as_tensor(obs))
        return logits[0].numpy(), torch.softmax(logits, 1)[0].numpy().astype(np.float64)

    def a2c_step(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> float:
        logits, v = self.net(torch.as_tensor(obs))
        logp = torch.log_softmax(logits, 1)
        a = torch.as_tensor(actions)[:, None]
        ret = torch.as_tensor(returns, dtype=torch.float32)
        adv = ret - v
        entropy = -(logp.exp() * logp).sum(1).mean()
        loss = (-logp.gather(1, a).squeeze(1) * adv.detach()).mean() + 0.5 * adv.square().mean() - self.cfg.sil_entropy * entropy
        self._step(loss)
        return float(loss.detach())

    def sil_step(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray, weights: np.ndarray) -> np.ndarray:
        logits, v = self.net(torch.as_tensor(obs))
        logp_a = torch.log_softmax(logits, 1).gather(1, torch.as_tensor(actions)[:, None]).squeeze(1)
        loss, adv = sil_loss(logp_a, v, torch.as_tensor(returns), torch.as_tensor(weights), self.cfg.sil_value_weight)
        self._step(loss)
        return adv.numpy()

    def _step(self, loss: torch.Tensor) -> None:
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.net.parameters(), 0.5)
        self.opt.step()


def make_actor_critic(obs_space: Any, n_actions: int, cfg: Any, seed: int) -> Any:
    """The network of a SIL agent, initialised under ``seed``: ``NumpyActorCritic`` (vector observations with
    ``cfg.sil_backend`` 'numpy': the same losses, ~4x faster) or ``TorchAC``; ``cfg.input_bins`` radial-basis bins."""
    shape = tuple(obs_space.shape)
    with seeded(seed):
        net = ActorCritic(obs_space, n_actions, tuple(cfg.hidden), bins=int(cfg.input_bins) if len(shape) == 1 else 0)
    if len(shape) != 3 and cfg.sil_backend == "numpy":
        from madrep.agents.numpy_ac import NumpyActorCritic

        return NumpyActorCritic.from_torch(net, cfg)
    return TorchAC(net, cfg)


class SILAgent:
    """A2C + SIL with prioritized replay of past good returns; ``ac`` does the network's steps (numpy or torch)."""

    def __init__(self, ac: Any, cfg: Any, obs_space: Any, seed: int, bonus: float = 0.0) -> None:
        self.ac, self.cfg, self.obs_space = ac, cfg, obs_space
        self.buffer = self._new_buffer()
        self.rng = np.random.default_rng([seed, 17])
        self.n_actions = int(ac.n_actions)
        self.bonus = float(bonus)
        self.counts = VisitCounts(self.bonus)

    def _new_buffer(self) -> PrioritizedReplayBuffer:
        cfg, space = self.cfg, self.obs_space
        return PrioritizedReplayBuffer(cfg.sil_buffer, tuple(space.shape), obs_dtype=space.dtype, alpha=cfg.per_alpha,
                                       beta0=cfg.per_beta, beta_steps=max(1, cfg.steps))

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int, bonus: float = 0.0) -> "SILAgent":
        """SIL (``bonus`` 0) or SIL-EXP (``bonus`` = β of the count-based reward β/√N(s'))."""
        return cls(make_actor_critic(env.observation_space, int(env.action_space.n), cfg, seed), cfg, env.observation_space, seed, bonus)

    def new_task(self) -> None:
        """Transfer (Fig. 5.6): clear the replay and the visit counts, keep the network."""
        self.buffer = self._new_buffer()
        self.counts = VisitCounts(self.bonus)

    def values(self, obs: np.ndarray) -> np.ndarray:
        """V(s) of a batch of observations."""
        return self.ac.policy_value(np.asarray(obs))[1]

    def act(self, obs: np.ndarray, greedy: bool = False) -> int:
        logits, p = self.ac.act_probs(np.asarray(obs)[None])
        if greedy:
            return int(logits.argmax())
        cdf = np.cumsum(p / p.sum())  # rng.choice(n, p=...)'s own draw (same generator call, same action), ~2.5x faster
        cdf /= cdf[-1]
        return int(cdf.searchsorted(self.rng.random(), side="right"))

    def update(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> float:
        """One A2C step on a rollout with its bootstrapped n-step returns."""
        return self.ac.a2c_step(obs, actions, returns)

    def sil_update(self) -> None:
        """One SIL step (eq. 2.38) on a prioritized batch; priorities become (R − V(s))_+."""
        if len(self.buffer) < 2:
            return
        b = self.buffer.sample(min(self.cfg.sil_batch, len(self.buffer)), self.rng)
        adv = self.ac.sil_step(b["obs"], b["actions"], b["rewards"], b["weights"])
        self.buffer.update_priorities(b["indices"], adv)

    def _store_episode(self, obs: list, actions: list, rewards: list) -> None:
        out = discounted_returns(np.asarray(rewards), self.cfg.gamma)
        if len(out) and out.max() > 0:  # (R − V)_+ can only be positive where some return was (values start near 0)
            self.buffer.add(np.stack(obs), np.asarray(actions, np.int64), out, np.stack(obs), np.zeros(len(out), np.float32))

    def learn(self, env: Any, steps: int, on_episode: Callable[[int, float, int], None] | None = None, *, seed: int = 0,
              start: int = 0, boundary: Boundary | None = None) -> None:
        cfg = self.cfg
        obs, _ = env.reset(seed=seed if start == 0 else None)
        ep_obs, ep_act, ep_rew, ep_env = [], [], [], []
        roll_o, roll_a, roll_r = [], [], []
        for step in range(start + 1, steps + 1):
            a = self.act(obs)
            obs2, r_env, term, trunc, _ = env.step(a)
            r = r_env + self.counts.visit(obs2) if self.bonus else r_env  # SIL-EXP: r + β/√N(s')
            ep_env.append(r_env)
            for lst, v in ((ep_obs, obs), (ep_act, a), (ep_rew, r), (roll_o, obs), (roll_a, a), (roll_r, r)):
                lst.append(v)
            obs = obs2
            done = term or trunc
            if len(roll_r) >= cfg.sil_n_steps or done:
                boot = 0.0 if term else float(self.values(obs[None])[0])
                rets = discounted_returns(np.asarray(roll_r), cfg.gamma, boot)
                self.update(np.stack(roll_o), np.asarray(roll_a, np.int64), rets)
                for _ in range(cfg.sil_updates):
                    self.sil_update()
                roll_o, roll_a, roll_r = [], [], []
            if done:
                self._store_episode(ep_obs, ep_act, ep_rew)
                if on_episode is not None:
                    on_episode(step, float(np.sum(ep_env)), len(ep_env))
                if boundary is not None:
                    boundary(step)
                obs, _ = env.reset()
                ep_obs, ep_act, ep_rew, ep_env = [], [], [], []

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        """One episode of the ε-greedy (EVAL_EPS) policy: (return, length)."""
        return run_episode(env, lambda obs, info: self.act(obs, greedy=self.rng.random() >= EVAL_EPS), seed)

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [], "options": [], "edges": []}
