"""Random-start MountainCar-v0 datasets: uniform starts over (position, velocity), uniform random actions.

All episodes step together with the vectorised dynamics of ``madrep.envs.mountaincar_truth``
(gymnasium's MountainCar-v0 equations); an episode terminates when the position reaches 0.5.
"""
from __future__ import annotations

import numpy as np

from madrep.envs.mountaincar_truth import GOAL_POSITION, HIGH, LOW, mountaincar_step


def mountaincar_random_starts(episodes: int, steps: int = 200, seed: int = 0):
    """``episodes`` random-action episodes of at most ``steps`` steps from uniform (position < 0.5, velocity) starts."""
    from madrep.data import Dataset

    rng = np.random.default_rng(seed)
    p = rng.uniform(LOW[0], GOAL_POSITION, episodes)
    v = rng.uniform(LOW[1], HIGH[1], episodes)
    obs = np.empty((steps + 1, episodes, 2))
    obs[0] = np.stack([p, v], 1)
    acts = rng.integers(3, size=(steps, episodes))
    length = np.full(episodes, steps)
    alive = np.ones(episodes, bool)
    for t in range(steps):
        np_, nv = mountaincar_step(p, v, acts[t])
        p, v = np.where(alive, np_, p), np.where(alive, nv, v)
        obs[t + 1] = np.stack([p, v], 1)
        done = alive & (p >= GOAL_POSITION)
        length[done] = t + 1
        alive &= ~done
    step_mask = np.arange(steps)[None, :] < length[:, None]
    obs_mask = np.arange(steps + 1)[None, :] <= length[:, None]
    offsets = np.concatenate([[0], np.cumsum(length)]).astype(np.int64)
    term = np.zeros(offsets[-1], bool)
    trunc = np.zeros(offsets[-1], bool)
    reached = length < steps
    term[offsets[1:][reached] - 1] = True
    trunc[offsets[1:][~reached] - 1] = True
    return Dataset(observations=obs.transpose(1, 0, 2)[obs_mask].astype(np.float32), actions=acts.T[step_mask].astype(np.int64),
                   rewards=-np.ones(offsets[-1]), terminations=term, truncations=trunc, step_offsets=offsets,
                   metadata={"policy": "random-start", "env_id": "MountainCar-v0"})
