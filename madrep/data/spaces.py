"""Gymnasium spaces for datasets: infer them from arrays, (de)serialise them as Minari does."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np


def infer_observation_space(observations: np.ndarray) -> gym.spaces.Box:
    """A Box that holds the observations: [0, 255] for uint8 (images), dtype limits for ints, R for floats."""
    shape, dtype = observations.shape[1:], observations.dtype
    if dtype == np.uint8:
        return gym.spaces.Box(0, 255, shape, np.uint8)
    if np.issubdtype(dtype, np.integer):
        info = np.iinfo(dtype)
        return gym.spaces.Box(int(info.min), int(info.max), shape, dtype)
    return gym.spaces.Box(-np.inf, np.inf, shape, dtype)


def infer_action_space(actions: np.ndarray) -> gym.Space:
    """Discrete(n, start) for 1-d integer actions, MultiDiscrete for integer vectors, else an unbounded Box."""
    if np.issubdtype(actions.dtype, np.integer):
        lo = int(actions.min()) if actions.size else 0
        hi = int(actions.max()) if actions.size else 0
        if actions.ndim == 1:
            return gym.spaces.Discrete(hi - lo + 1, start=lo)
        if lo >= 0:
            nvec = actions.reshape(len(actions), -1).max(axis=0).reshape(actions.shape[1:]) + 1
            return gym.spaces.MultiDiscrete(nvec.astype(np.int64), dtype=actions.dtype)
        info = np.iinfo(actions.dtype)
        return gym.spaces.Box(int(info.min), int(info.max), actions.shape[1:], actions.dtype)
    return gym.spaces.Box(-np.inf, np.inf, actions.shape[1:], actions.dtype)


def fits_space(space: gym.Space, arr: np.ndarray) -> bool:
    """Whether every row of ``arr`` lies in ``space`` (shape, dtype and bounds; vectorised)."""
    if arr.size == 0:
        return False
    if isinstance(space, gym.spaces.Discrete):
        return (
            arr.ndim == 1
            and np.issubdtype(arr.dtype, np.integer)
            and int(arr.min()) >= int(space.start)
            and int(arr.max()) < int(space.start + space.n)
        )
    if isinstance(space, gym.spaces.MultiDiscrete):
        return (
            tuple(arr.shape[1:]) == tuple(space.shape)
            and np.issubdtype(arr.dtype, np.integer)
            and bool((arr.min(axis=0) >= space.start).all() and (arr.max(axis=0) < space.start + space.nvec).all())
        )
    if isinstance(space, gym.spaces.Box):
        if tuple(arr.shape[1:]) != tuple(space.shape) or np.dtype(space.dtype) != arr.dtype:
            return False
        return bool((arr.min(axis=0) >= space.low).all() and (arr.max(axis=0) <= space.high).all())
    return False


def serialize(space: gym.Space | str | None) -> str | None:
    """Minari's JSON text of a space (strings pass through)."""
    if space is None or isinstance(space, str):
        return space
    from minari.serialization import serialize_space

    return serialize_space(space)


def deserialize(text: Any) -> gym.Space | None:
    """Inverse of :func:`serialize`; spaces pass through, None stays None."""
    if text is None or isinstance(text, gym.Space):
        return text
    from minari.serialization import deserialize_space

    return deserialize_space(text)


def describe(space: gym.Space | str | None) -> str:
    """Short human description: ``Discrete(4)``, ``Box(float32, (2,))``."""
    space = deserialize(space)
    if space is None:
        return "-"
    if isinstance(space, gym.spaces.Discrete):
        return f"Discrete({space.n})" if space.start == 0 else f"Discrete({space.n}, start={space.start})"
    if isinstance(space, gym.spaces.Box):
        lo, hi = np.unique(space.low), np.unique(space.high)
        bounds = f", [{lo[0]:g}, {hi[0]:g}]" if len(lo) == 1 and len(hi) == 1 and np.isfinite([lo[0], hi[0]]).all() else ""
        return f"Box({space.dtype}, {tuple(space.shape)}{bounds})"
    return str(space)
