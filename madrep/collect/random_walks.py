"""Uniform-random-action episodes on any gymnasium env, stepped as a vector env.

Envs with a native vectorised implementation (``vector_entry_point``, e.g. CartPole) step all
copies in one numpy call; others run as a ``SyncVectorEnv``. Each of the ``n`` copies runs a
fixed quota of episodes decided up front, so short episodes are not favoured.
"""
from __future__ import annotations

from typing import Callable

import gymnasium as gym
import numpy as np

from madrep.errors import BadInput

Episode = dict[str, np.ndarray]


def sample_actions(space: gym.Space, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` uniform actions of a Discrete or bounded Box space, in one draw."""
    if isinstance(space, gym.spaces.Discrete):
        return (space.start + rng.integers(space.n, size=n)).astype(np.int64)
    if isinstance(space, gym.spaces.Box) and np.all(np.isfinite(space.low)) and np.all(np.isfinite(space.high)):
        return rng.uniform(space.low, space.high, size=(n, *space.shape)).astype(space.dtype)
    raise BadInput(f"--policy random: cannot sample actions of space {space} (needs Discrete or a bounded Box)")


def vector_random_episodes(make_vec: Callable[[int], gym.vector.VectorEnv], n_episodes: int, seed: int,
                           n_envs: int, on_episode: Callable[[int, float, int], None] | None = None) -> list[Episode]:
    """``n_episodes`` random-policy episodes from ``make_vec(n)`` (NEXT_STEP autoreset), in Minari layout."""
    n = max(1, min(int(n_envs), n_episodes))
    quota = np.full(n, n_episodes // n) + (np.arange(n) < n_episodes % n)
    venv = make_vec(n)
    rng = np.random.default_rng(seed)
    try:
        obs, _ = venv.reset(seed=seed)
        O, A, R, TE, TR = [obs], [], [], [], []
        prev_done = np.zeros(n, dtype=bool)
        completed = np.zeros(n, dtype=np.int64)
        returns = np.zeros(n)
        lengths = np.zeros(n, dtype=np.int64)
        n_done = 0
        while (completed < quota).any():
            act = sample_actions(venv.single_action_space, n, rng)
            obs, r, te, tr, _ = venv.step(act)
            O.append(obs), A.append(act), R.append(r), TE.append(te), TR.append(tr)
            real = ~prev_done
            returns += np.where(real, r, 0.0)
            lengths += real
            ended = real & (te | tr)
            for i in np.flatnonzero(ended & (completed < quota)):  # once per finished episode
                if on_episode is not None:
                    on_episode(n_done, float(returns[i]), int(lengths[i]))
                n_done += 1
            completed += ended
            returns[ended] = 0.0
            lengths[ended] = 0
            prev_done = te | tr
    finally:
        venv.close()
    return _split(np.stack(O), np.stack(A), np.stack(R), np.stack(TE), np.stack(TR), quota)


def _split(O, A, R, TE, TR, quota) -> list[Episode]:
    """Cut the (T, n) step arrays of each copy into its first ``quota[i]`` episodes."""
    done = TE | TR
    is_reset = np.zeros_like(done)
    is_reset[1:] = done[:-1]
    episodes = []
    for i in range(len(quota)):
        ends = np.flatnonzero(done[:, i] & ~is_reset[:, i])[: quota[i]]
        starts = np.concatenate([[0], ends[:-1] + 2])
        for s, e in zip(starts, ends):
            episodes.append({
                "observations": O[s : e + 2, i],
                "actions": A[s : e + 1, i],
                "rewards": R[s : e + 1, i].astype(np.float64),
                "terminations": TE[s : e + 1, i].astype(bool),
                "truncations": TR[s : e + 1, i] & ~TE[s : e + 1, i],  # a time limit hit on arrival is a termination
            })
    return episodes
