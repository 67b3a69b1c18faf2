"""Flat baselines: tabular Q-learning (FLAT of thesis §7.4) and DDQN-PER (Fig. 6.5 / 6.6, Table 6.2).

Both follow the OGBench-style ``create`` / ``learn`` / ``greedy_episode`` of the hierarchical agents.
Tabular states are the grid world's integer state ids (``GridWorld.encode``), read from
``info["state"]``.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np

from madrep.agents.common import Boundary, greedy_random_ties, run_episode
from madrep.agents.q_worker import EpsilonGreedy, Worker, ddqn_config, make_q_agent
from madrep.agents.replay import PrioritizedReplayBuffer

OnEpisode = Callable[[int, float, int], None]


def q_learning_update(q: np.ndarray, s: int, a: int, r: float, s2: int, terminated: bool, lr: float, gamma: float) -> float:
    """Watkins' Q-learning, Q(s, a) ← Q(s, a) + α [r + γ (1 − d) max_a' Q(s', a') − Q(s, a)]; returns the TD error."""
    td = r + (0.0 if terminated else gamma * float(q[s2].max())) - q[s, a]
    q[s, a] += lr * td
    return float(td)


class TabularQ:
    """FLAT: ε-greedy tabular Q-learning, ε ← max(ε_min, ε · decay) after every step (§7.4)."""

    def __init__(self, n_states: int, n_actions: int, cfg: Any, seed: int, encode: Callable[[np.ndarray], int]) -> None:
        self.q = np.zeros((n_states, n_actions))
        self.cfg, self.encode = cfg, encode
        self.rng = np.random.default_rng([seed, 5])
        self.eps = 1.0

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "TabularQ":
        return cls(env.n_codes, env.action_space.n, cfg, seed, lambda st: int(env.encode(st)))

    def act(self, s: int, greedy: bool = False) -> int:
        if not greedy and self.rng.random() < self.eps:
            return int(self.rng.integers(self.q.shape[1]))
        return greedy_random_ties(self.q[s], self.rng)

    def learn(self, env: Any, steps: int, on_episode: OnEpisode | None = None, *, seed: int = 0, start: int = 0,
              boundary: Boundary | None = None) -> None:
        cfg = self.cfg
        _, info = env.reset(seed=seed if start == 0 else None)
        s, ep_ret, ep_len = self.encode(info["state"]), 0.0, 0
        for step in range(start + 1, steps + 1):
            a = self.act(s)
            _, r, term, trunc, info = env.step(a)
            s2 = self.encode(info["state"])
            q_learning_update(self.q, s, a, r, s2, term, cfg.q_lr, cfg.q_gamma)
            self.eps = max(cfg.eps_min, self.eps * cfg.eps_decay)
            s, ep_ret, ep_len = s2, ep_ret + r, ep_len + 1
            if term or trunc:
                if on_episode is not None:
                    on_episode(step, ep_ret, ep_len)
                if boundary is not None:
                    boundary(step)
                _, info = env.reset()
                s, ep_ret, ep_len = self.encode(info["state"]), 0.0, 0

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        return run_episode(env, lambda obs, info: self.act(self.encode(info["state"]), greedy=True), seed)

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [], "options": [], "edges": []}


class DDQNPer:
    """Flat Double DQN + PER with the workers' network and hyper-parameters (Table 6.2)."""

    def __init__(self, env: Any, cfg: Any, seed: int) -> None:
        dcfg = ddqn_config(cfg)
        agent = make_q_agent(seed, env.observation_space, env.action_space.n, dcfg)
        buf = PrioritizedReplayBuffer(cfg.buffer_size, tuple(env.observation_space.shape), obs_dtype=env.observation_space.dtype,
                                      alpha=cfg.per_alpha, beta0=cfg.per_beta, beta_steps=max(1, cfg.steps))
        self.worker = Worker(agent, buf, -1, EpsilonGreedy(cfg.worker_eps_decay, cfg.eps_min))
        self.cfg, self.rng = cfg, np.random.default_rng([seed, 9])

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "DDQNPer":
        return cls(env, cfg, seed)

    def learn(self, env: Any, steps: int, on_episode: OnEpisode | None = None, *, seed: int = 0, start: int = 0,
              boundary: Boundary | None = None) -> None:
        w, cfg = self.worker, self.cfg
        obs, _ = env.reset(seed=seed if start == 0 else None)
        ep_ret, ep_len = 0.0, 0
        for step in range(start + 1, steps + 1):
            a = w.act(obs)
            w.explore.step()
            obs2, r, term, trunc, _ = env.step(a)
            w.buffer.add(obs[None], np.int64(a), np.float32(r), obs2[None], np.float32(term))
            if len(w.buffer) >= cfg.learning_starts:
                batch = w.buffer.sample(cfg.batch_size, self.rng)
                info = w.agent.update(batch)
                w.buffer.update_priorities(batch["indices"], info["td_errors"])
            obs, ep_ret, ep_len = obs2, ep_ret + r, ep_len + 1
            if term or trunc:
                if on_episode is not None:
                    on_episode(step, ep_ret, ep_len)
                if boundary is not None:
                    boundary(step)
                obs, _ = env.reset()
                ep_ret, ep_len = 0.0, 0

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        return run_episode(env, lambda obs, info: self.worker.act(obs, greedy=True), seed)

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [], "options": [], "edges": []}
