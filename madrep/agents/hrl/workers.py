"""Workers: one Double DQN + PER per option o_{z,z'} (thesis §6.2.2, Table 6.1), with hindsight relabelling.

Option MDP M_{z,z'} (§6.1.2): defined on S_z, reward r_{z,z'}(s, a, s') = r(s, a, s') + 1[g(s') = z'],
terminating as soon as g(s') != z (or the episode ends). Every transition made in region z is a
transition of every option of z, so it is stored, relabelled with each option's reward, in every
one of their replay memories; a new option starts from the region's history. Vector observations
use an MLP, images the CNN of Table 6.1: CONV(32, 7×7, stride 1) - FC(32) - FC(32).

Speed (same numbers): the workers of a region take their DDQN-PER steps as one stacked numpy update
(``worker_stack``, :func:`madrep.agents.numpy_q.stacked_update`), and their memories hold ids of an
:class:`ObsTable` of mapped inputs (``worker_obs_table``). Exploration: one ε-greedy schedule shared by all
workers, ε ← max(ε_min, 0.9998 ε) once per worker gradient step (``--worker-eps-per update``) or per env step.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from torch import nn

from madrep.agents.common import input_map
from madrep.agents.numpy_q import NumpyDDQN, NumpyMLP, stacked_update
from madrep.agents.q_worker import EpsilonGreedy, Worker, ddqn_config, make_q_agent
from madrep.agents.replay import PrioritizedReplayBuffer, ReplayBuffer


def option_reward(env_reward: np.ndarray, next_region: np.ndarray, target: int) -> np.ndarray:
    """§6.1.2: r_{z,z'}(s, a, s') = r(s, a, s') + 1 if g(s') = z' (the bonus for reaching the target region)."""
    return np.asarray(env_reward, dtype=np.float32) + (np.asarray(next_region) == target).astype(np.float32)


class ObsTable:
    """Distinct observations -> rows of their mapped network inputs (the workers' shared input map: scaled
    coordinates and radial-basis features, ``NumpyMLP.input_map``), computed once per distinct observation.

    With it (``worker_obs_table``) the replay memories hold row ids, and a batch's inputs are one gather
    ``rows[ids]`` instead of the feature map of 2 x batch observations per gradient step; the rows are the same
    floats (the map is element-wise). One row per distinct observation: a few hundred in a grid world.
    """

    def __init__(self, obs_space: Any, bins: int) -> None:
        first, n_in = input_map(obs_space, bins)
        self.mapper = NumpyMLP.from_torch(nn.Sequential(first))
        self.index: dict[bytes, int] = {}
        self.rows = np.zeros((256, n_in), dtype=np.float32)

    def id(self, obs: np.ndarray) -> int:
        key = np.asarray(obs).tobytes()
        i = self.index.get(key)
        if i is None:
            i = self.index[key] = len(self.index)
            if i >= len(self.rows):
                self.rows = np.concatenate([self.rows, np.zeros_like(self.rows)])
            self.rows[i] = self.mapper.input_map(np.asarray(obs)[None])[0]
        return i


class OptionWorkers:
    """Every option's worker plus the per-region history new options start from."""

    def __init__(self, obs_space: Any, n_actions: int, cfg: Any, seed: int) -> None:
        self.obs_space, self.n_actions, self.cfg, self.seed = obs_space, int(n_actions), cfg, int(seed)
        self.dcfg = ddqn_config(cfg)
        self.obs_shape = tuple(obs_space.shape)
        self.obs_dtype = obs_space.dtype
        self.workers: dict[int, Worker] = {}
        self.region_options: dict[int, list[int]] = {}
        self.history: dict[int, tuple[ReplayBuffer, np.ndarray]] = {}
        self.rng = np.random.default_rng([seed, 7])
        self.n_updates = 0
        # the workers' shared ε: stepped once per env step (--worker-eps-per step) or once per worker gradient step ("update")
        self.explore = EpsilonGreedy(cfg.worker_eps_decay, cfg.eps_min)
        self.eps_per_update = cfg.worker_eps_per == "update"
        self.table = ObsTable(obs_space, cfg.input_bins) if cfg.worker_obs_table and len(self.obs_shape) != 3 else None
        self.mem_shape, self.mem_dtype = ((), np.int64) if self.table is not None else (self.obs_shape, self.obs_dtype)

    def _buffer(self) -> PrioritizedReplayBuffer:
        return PrioritizedReplayBuffer(self.cfg.buffer_size, self.mem_shape, obs_dtype=self.mem_dtype, alpha=self.cfg.per_alpha,
                                       beta0=self.cfg.per_beta, beta_steps=max(1, self.cfg.steps))

    def add_option(self, option: int, region: int, target: int) -> None:
        """A worker for o_{region,target}, its memory filled from the region's history (relabelled)."""
        w = Worker(make_q_agent(self.seed * 100_003 + option, self.obs_space, self.n_actions, self.dcfg), self._buffer(), target, self.explore)
        self.workers[option] = w
        self.region_options.setdefault(region, []).append(option)
        if region in self.history:
            h, nz = self.history[region]
            n = len(h)
            if n:
                idx = np.arange(n)
                w.buffer.add(h.obs[idx], h.actions[idx], option_reward(h.rewards[idx], nz[idx], target), h.next_obs[idx],
                             np.maximum(h.terminated[idx], (nz[idx] != region).astype(np.float32)))

    def store(self, region: int, obs: np.ndarray, action: int, reward: float, next_obs: np.ndarray, next_region: int, terminated: bool) -> None:
        """Store one transition of region ``region`` in the region's history and every option of the region."""
        if region not in self.history:
            self.history[region] = (ReplayBuffer(self.cfg.buffer_size, self.mem_shape, obs_dtype=self.mem_dtype),
                                    np.zeros(self.cfg.buffer_size, dtype=np.int64))
        if self.table is not None:  # the memories hold ObsTable row ids
            obs, next_obs = np.array([self.table.id(obs)]), np.array([self.table.id(next_obs)])
        else:
            obs, next_obs = obs[None], next_obs[None]
        if not self.eps_per_update:
            self.explore.step()
        h, nz = self.history[region]
        slot = h.add(obs, np.int64(action), np.float32(reward), next_obs, np.float32(terminated))
        nz[slot] = next_region
        done = np.float32(terminated or next_region != region)
        for k in self.region_options.get(region, ()):
            w = self.workers[k]
            w.buffer.add(obs, np.int64(action), option_reward(np.float32(reward), next_region, w.target), next_obs, done)

    def train(self, option: int) -> None:
        """One DDQN-PER gradient step of the worker of ``option`` (when its memory is large enough)."""
        w = self.workers.get(option)
        if w is None or len(w.buffer) < max(self.cfg.learning_starts, 1):
            return
        self._train_worker(w)

    def train_many(self, options: list[int]) -> None:
        """:meth:`train` for each of ``options`` in order (the same batches, the same rng draws); with
        ``cfg.worker_stack`` the numpy workers' gradient steps run as one stacked update (the same numbers)."""
        if not self.cfg.worker_stack:
            for k in options:
                self.train(k)
            return
        ready = [self.workers[k] for k in options if k in self.workers and len(self.workers[k].buffer) >= max(self.cfg.learning_starts, 1)]
        if not ready:
            return
        if len(ready) == 1 or not all(isinstance(w.agent, NumpyDDQN) for w in ready):
            for w in ready:
                self._train_worker(w)
            return
        batches = [self._sample(w) for w in ready]
        for w, batch, td in zip(ready, batches, stacked_update([w.agent for w in ready], batches, mapped=self.table is not None)):
            w.buffer.update_priorities(batch["indices"], td)
        self._count_updates(len(ready))

    def _count_updates(self, n: int) -> None:
        self.n_updates += n
        if self.eps_per_update:
            for _ in range(n):
                self.explore.step()

    def _sample(self, w: Worker) -> dict[str, np.ndarray]:
        """A PER batch of ``w``'s memory; with the table its ids replaced by the mapped inputs."""
        batch = w.buffer.sample(self.cfg.batch_size, self.rng)
        if self.table is not None:
            batch["obs"], batch["next_obs"] = self.table.rows[batch["obs"]], self.table.rows[batch["next_obs"]]
        return batch

    def _train_worker(self, w: Worker) -> None:
        batch = self._sample(w)
        info = w.agent.update(batch, mapped=True) if self.table is not None else w.agent.update(batch)
        w.buffer.update_priorities(batch["indices"], info["td_errors"])
        self._count_updates(1)

    def act(self, option: int, obs: np.ndarray, greedy: bool = False) -> int:
        w = self.workers[option]
        if self.table is not None and isinstance(w.agent, NumpyDDQN):
            return w.act(obs, greedy, self.table.rows[self.table.id(obs)])
        return w.act(obs, greedy)

    def options_in(self, region: int) -> list[int]:
        return self.region_options.get(region, [])
