"""The online learning loop: act, step, store, update; every episode is recorded.

Used by ``madrep collect`` (the DDQN / DDPG datasets of thesis Table 8.1 are the trajectories
these agents produce while learning) and by the reward-shaping experiments.
"""
from __future__ import annotations

from typing import Any, Callable

import gymnasium as gym
import numpy as np

from madrep.agents.replay import PrioritizedReplayBuffer, ReplayBuffer

Episode = dict[str, np.ndarray]


def make_buffer(config: Any, observation_space: gym.Space, action_space: gym.Space):
    """The replay memory an agent's config asks for (prioritized when ``config.per``)."""
    obs_shape = tuple(observation_space.shape)
    if isinstance(action_space, gym.spaces.Discrete):
        act_shape, act_dtype = (), np.int64
    else:
        act_shape, act_dtype = tuple(action_space.shape), np.float32
    if getattr(config, "per", False):
        return PrioritizedReplayBuffer(config.buffer_size, obs_shape, act_shape, act_dtype, alpha=config.per_alpha,
                                       beta0=config.per_beta0, beta_steps=config.per_beta_steps, eps=config.per_eps)
    return ReplayBuffer(config.buffer_size, obs_shape, act_shape, act_dtype)


class OnlineLearner:
    """One agent learning on one env, an episode at a time: the replay memory, the batch stream and the env-step
    counter live here, so that a caller can stop between episodes and continue (``madrep collect --resume``
    saves them with :mod:`madrep.collect.partial`).

    ``agent`` has ``config`` (``learning_starts``, ``train_freq``, ``gradient_steps``, ``batch_size``,
    ``buffer_size``, ``per``), ``act(obs_batch, step)``, ``update(batch) -> info`` (with ``td_errors``)
    and ``reset()``.
    """

    def __init__(self, env: gym.Env, agent: Any, seed: int) -> None:
        self.env, self.agent, self.seed = env, agent, int(seed)
        self.buffer = make_buffer(agent.config, env.observation_space, env.action_space)
        self.rng = np.random.default_rng([seed, 1])
        self.discrete = isinstance(env.action_space, gym.spaces.Discrete)
        self.step = 0  # env steps so far
        self.episodes = 0  # episodes played so far

    def episode(self) -> Episode:
        """Play one episode, learning as it goes; the episode in Minari's layout (T + 1 observations per T steps),
        with the environment's own rewards."""
        env, agent, buffer, cfg, discrete = self.env, self.agent, self.buffer, self.agent.config, self.discrete
        obs, _ = env.reset(seed=self.seed if self.episodes == 0 else None)
        agent.reset()
        observations, actions, rewards, terms, truncs = [obs], [], [], [], []
        while True:
            action = agent.act(obs[None], self.step)[0]
            env_action = int(action) if discrete else action
            next_obs, reward, terminated, truncated, _ = env.step(env_action)
            buffer.add(obs[None], np.asarray(action)[None], np.float32(reward), next_obs[None], np.float32(terminated))
            self.step += 1
            if self.step >= cfg.learning_starts and self.step % cfg.train_freq == 0:
                for _ in range(cfg.gradient_steps):
                    batch = buffer.sample(cfg.batch_size, self.rng)
                    info = agent.update(batch)
                    buffer.update_priorities(batch["indices"], info["td_errors"])
            observations.append(next_obs)
            actions.append(action)
            rewards.append(reward)
            terms.append(terminated)
            truncs.append(truncated and not terminated)  # a time limit hit on arrival is a termination
            obs = next_obs
            if terminated or truncated:
                break
        self.episodes += 1
        return {
            "observations": np.stack(observations),
            "actions": np.asarray(actions, dtype=np.int64 if discrete else np.float32),
            "rewards": np.asarray(rewards, dtype=np.float64),
            "terminations": np.asarray(terms, dtype=bool),
            "truncations": np.asarray(truncs, dtype=bool),
        }


def learn_episodes(env: gym.Env, agent: Any, n_episodes: int, *, seed: int,
                   on_episode: Callable[[int, float, int], None] | None = None,
                   max_steps: int | None = None) -> list[Episode]:
    """Run ``agent`` on ``env`` for ``n_episodes`` episodes, learning as it goes (:class:`OnlineLearner`); with
    ``max_steps``, stop after the episode in which the environment-step budget is reached. Returns the episodes
    in Minari's layout (T + 1 observations per T steps), with the environment's own rewards.
    """
    learner = OnlineLearner(env, agent, seed)
    episodes: list[Episode] = []
    for e in range(n_episodes):
        episodes.append(learner.episode())
        if on_episode is not None:
            on_episode(e, float(np.sum(episodes[-1]["rewards"])), len(episodes[-1]["rewards"]))
        if max_steps is not None and learner.step >= max_steps:
            break
    return episodes
