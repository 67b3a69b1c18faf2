"""Batched random-policy rollouts on a GridWorld: all episodes step together in numpy.

Matches ``GridWorld.step`` exactly in distribution (random-action and stay noise, items, cliffs,
termination at the goal, truncation at ``max_steps``, observation jitter), but costs one
vectorised ``move`` per time step for the whole batch instead of one Python call per transition.
"""
from __future__ import annotations

import numpy as np

from madrep.data.dataset import Dataset

from .grid import GridWorld


def grid_random_walks(env: GridWorld, n_episodes: int, seed: int, max_steps: int | None = None) -> Dataset:
    """Uniform-random-action episodes from the env's start distribution, as a flat Dataset."""
    rng = np.random.default_rng(seed)
    horizon = int(max_steps or env.max_steps)
    starts = env.start_states()
    state = starts[rng.integers(len(starts), size=n_episodes)]
    states = np.empty((horizon + 1, n_episodes, 3), dtype=np.int64)
    actions = rng.integers(4, size=(horizon, n_episodes))
    rewards = np.zeros((horizon, n_episodes))
    done_at = np.full(n_episodes, horizon, dtype=np.int64)  # number of steps of each episode
    terminated = np.zeros(n_episodes, dtype=bool)
    states[0] = state
    p_rand, p_stay = env.grid_spec.random_action_prob, env.grid_spec.stay_prob
    for t in range(horizon):
        direction = np.where(rng.random(n_episodes) < p_rand, rng.integers(4, size=n_episodes), actions[t])
        nxt, r = env.move(state, direction)
        stay = rng.random(n_episodes) < p_stay
        nxt = np.where(stay[:, None], state, nxt)
        r = np.where(stay, env.grid_spec.step_reward, r)
        alive = done_at == horizon
        state = np.where(alive[:, None], nxt, state)
        rewards[t] = np.where(alive, r, 0.0)
        states[t + 1] = state
        end = alive & env.is_terminal(state)
        done_at[end] = t + 1
        terminated |= end
    lengths = done_at
    step_mask = np.arange(horizon)[:, None] < lengths[None, :]  # (H, E)
    obs_mask = np.arange(horizon + 1)[:, None] <= lengths[None, :]
    # episode-major flattening
    obs_states = states.transpose(1, 0, 2)[obs_mask.T]
    flat_actions = actions.T[step_mask.T]
    flat_rewards = rewards.T[step_mask.T]
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    term = np.zeros(offsets[-1], dtype=bool)
    trunc = np.zeros(offsets[-1], dtype=bool)
    last = offsets[1:] - 1
    term[last[terminated]] = True
    trunc[last[~terminated]] = True
    observations = env.observe(obs_states, rng)
    if hasattr(env, "image_of") and getattr(env, "obs_mode", "vector") == "image":
        observations = env.image_of(obs_states)
    return Dataset(
        observations=observations,
        actions=flat_actions.astype(np.int64),
        rewards=flat_rewards.astype(np.float64),
        terminations=term,
        truncations=trunc,
        step_offsets=offsets,
        metadata={"policy": "random"},
    )
