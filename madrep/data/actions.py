"""The action space a model is trained for, read from a dataset (no models here)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from madrep.data.dataset import Dataset
from madrep.errors import BadInput


@dataclass
class ActionSpec:
    """The action space a model was trained for: ``n`` discrete actions, or a box [low, high]."""

    discrete: bool
    n: int = 0
    low: list[float] | None = None
    high: list[float] | None = None

    @property
    def dim(self) -> int:
        """Width of the encoded action (one-hot size, or the box dimension)."""
        return self.n if self.discrete else len(self.low or [])

    def to_dict(self) -> dict[str, Any]:
        return {"discrete": self.discrete, "n": self.n, "low": self.low, "high": self.high}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "ActionSpec":
        return ActionSpec(bool(d["discrete"]), int(d.get("n") or 0), d.get("low"), d.get("high"))

    def check_env(self, space: gym.Space, where: str) -> None:
        """BadInput unless ``space`` is the action space this spec describes."""
        if self.discrete:
            if not isinstance(space, gym.spaces.Discrete) or int(space.n) < self.n:
                raise BadInput(f"{where}: trained for Discrete({self.n}) actions, the env has {space}")
        elif not isinstance(space, gym.spaces.Box) or int(np.prod(space.shape)) != len(self.low or []):
            raise BadInput(f"{where}: trained for {len(self.low or [])}-d box actions, the env has {space}")


def action_spec(dataset: Dataset) -> ActionSpec:
    """The dataset's action space: from its metadata when recorded, else inferred from the actions."""
    from madrep.data.spaces import deserialize

    try:
        space = deserialize(dataset.metadata.get("action_space"))
    except Exception:  # unreadable metadata: fall back on the arrays
        space = None
    if dataset.discrete_actions:
        if dataset.actions.ndim != 1:
            raise BadInput(f"{dataset.source or 'dataset'}: actions: multi-discrete actions are not supported")
        n = int(space.n) if isinstance(space, gym.spaces.Discrete) else int(dataset.actions.max()) + 1
        return ActionSpec(True, n=max(n, int(dataset.actions.max()) + 1))
    a = dataset.actions.reshape(len(dataset.actions), -1).astype(np.float64)
    lo, hi = a.min(axis=0), a.max(axis=0)
    if isinstance(space, gym.spaces.Box) and np.isfinite(space.low).all() and np.isfinite(space.high).all():
        lo, hi = np.asarray(space.low, np.float64).ravel(), np.asarray(space.high, np.float64).ravel()
    hi = np.where(hi > lo, hi, lo + 1.0)
    return ActionSpec(False, low=lo.tolist(), high=hi.tolist())


def action_array(dataset: Dataset) -> np.ndarray:
    """All actions as models take them: int64 (N,) for discrete, float32 (N, d) for boxes."""
    if dataset.discrete_actions:
        return dataset.actions.astype(np.int64)
    return dataset.actions.reshape(len(dataset.actions), -1).astype(np.float32)
