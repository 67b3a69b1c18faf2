"""Continuous-position grid worlds: noisy moves of a fraction of a cell on a grid layout.

``ContinuousOneWayMaze-v0`` is madrep's OneWayMaze with a continuous position: the observation is
(x, y) in cell units (cell (x, y) of the layout spans [x - 0.5, x + 0.5) x [y - 0.5, y + 0.5)),
an action (0 up, 1 down, 2 left, 3 right, as the grid worlds) moves the agent by ``step`` cells in
that direction plus Gaussian noise of std ``noise`` x ``step`` on each coordinate, and the move is
refused (the agent stays) when the cell it lands in is a wall or diagonal to the one it leaves, or when the cell it lands in or the
cell it leaves is a one-way cell whose arrow is not the action's direction. The exact cell-level
truth is therefore the grid world's own MAD (``madrep.envs.exact_mad("OneWayMaze-v0")``), in cells,
asymmetric: both gates are one-way. ``continuous_truth`` gives it at cell centres and for
arbitrary observation pairs.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .grid import MOVES, GridSpec, GridWorld
from .layout import ARROWS
from .mad import grid_state_graph


@dataclass
class CellTruth:
    """Exact cell-level MAD of a continuous-position world, queried at any observation.

    ``observations`` are the cell centres and ``distances`` the all-pairs MAD between them (the
    StateGraph interface of ``madrep eval mad``).
    """

    observations: np.ndarray  # (S, 2) float32
    distances: np.ndarray  # (S, S)
    cell_index: np.ndarray  # (H, W) row of each cell, -1 for walls

    @property
    def n_states(self) -> int:
        return len(self.observations)

    def cell_of(self, obs: np.ndarray) -> np.ndarray:
        xy = np.rint(np.asarray(obs, np.float64)[..., :2]).astype(np.int64)
        h, w = self.cell_index.shape
        ok = (0 <= xy[..., 0]) & (xy[..., 0] < w) & (0 <= xy[..., 1]) & (xy[..., 1] < h)
        return np.where(ok, self.cell_index[np.where(ok, xy[..., 1], 0), np.where(ok, xy[..., 0], 0)], -1)

    def mad(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        a, b = self.cell_of(src), self.cell_of(dst)
        ok = (a >= 0) & (b >= 0)
        return np.where(ok, self.distances[np.maximum(a, 0), np.maximum(b, 0)], np.inf)


class ContinuousGridWorld(gym.Env):
    """A grid layout with a continuous position and noisy fractional moves (module docstring)."""

    metadata = {"render_modes": []}
    LAYOUT: tuple[str, ...] = ()
    DESCRIPTION = ""

    def __init__(self, step: float = 0.25, noise: float = 0.2, max_steps: int = 200, random_start: bool = True,
                 layout: tuple[str, ...] | None = None) -> None:
        self.layout = tuple(layout or self.LAYOUT)
        self.grid = GridWorld(GridSpec(layout=self.layout, random_start=True, max_steps=max_steps))
        self.step_size, self.noise, self.max_steps, self.random_start = float(step), float(noise), int(max_steps), bool(random_start)
        h, w = len(self.layout), len(self.layout[0])
        self.wall = np.array([[c == "#" for c in r] for r in self.layout])
        self.arrow = np.array([[ARROWS.get(c, -1) for c in r] for r in self.layout], dtype=np.int64)
        self.free = np.argwhere(~self.wall)[:, ::-1]  # (x, y)
        self.observation_space = spaces.Box(low=np.array([0, 0], np.float32), high=np.array([w - 1, h - 1], np.float32), dtype=np.float32)
        self.action_space = spaces.Discrete(4)
        self._pos = np.zeros(2)
        self._t = 0

    def move(self, pos: np.ndarray, actions: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Vectorised dynamics: next positions (..., 2) of ``pos`` under ``actions`` (...) (module docstring)."""
        pos = np.asarray(pos, np.float64)
        a = np.asarray(actions, np.int64)
        new = pos + MOVES[a] * self.step_size + rng.normal(0.0, self.noise * self.step_size, size=pos.shape)
        h, w = self.wall.shape
        cx, cy = np.rint(new[..., 0]).astype(np.int64), np.rint(new[..., 1]).astype(np.int64)
        out = (cx < 0) | (cx >= w) | (cy < 0) | (cy >= h)
        cx, cy = np.clip(cx, 0, w - 1), np.clip(cy, 0, h - 1)
        ox, oy = np.rint(pos[..., 0]).astype(np.int64), np.rint(pos[..., 1]).astype(np.int64)
        blocked = out | self.wall[cy, cx] | ((cx != ox) & (cy != oy))  # no diagonal cell changes (no corner cutting)
        dst_arrow, src_arrow = self.arrow[cy, cx], self.arrow[oy, ox]
        blocked |= (dst_arrow >= 0) & (dst_arrow != a)
        blocked |= (src_arrow >= 0) & (src_arrow != a)
        return np.where(blocked[..., None], pos, new)

    def start_positions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform over the free (non-one-way) cells, uniform inside the cell."""
        cells = self.free[self.arrow[self.free[:, 1], self.free[:, 0]] < 0]
        c = cells[rng.integers(len(cells), size=n)]
        return c + rng.uniform(-0.5, 0.5, size=(n, 2)) * 0.999

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._pos = self.start_positions(1, self.np_random)[0]
        self._t = 0
        return self._pos.astype(np.float32), {}

    def step(self, action: Any):
        self._pos = self.move(self._pos[None], np.array([int(action)]), self.np_random)[0]
        self._t += 1
        return self._pos.astype(np.float32), 0.0, False, self._t >= self.max_steps, {}

    def batch_random_walks(self, n_episodes: int, seed: int, max_steps: int | None = None):
        """Uniform-random-action episodes, all stepped together in numpy, as a flat Dataset."""
        from madrep.data.dataset import Dataset

        rng = np.random.default_rng(seed)
        horizon = int(max_steps or self.max_steps)
        pos = self.start_positions(n_episodes, rng)
        obs = np.empty((n_episodes, horizon + 1, 2), np.float32)
        acts = rng.integers(4, size=(n_episodes, horizon))
        obs[:, 0] = pos
        for t in range(horizon):
            pos = self.move(pos, acts[:, t], rng)
            obs[:, t + 1] = pos
        n = n_episodes * horizon
        return Dataset(observations=obs.reshape(-1, 2), actions=acts.reshape(-1).astype(np.int64), rewards=np.zeros(n),
                       terminations=np.zeros(n, bool), truncations=np.tile(np.arange(horizon) == horizon - 1, n_episodes),
                       step_offsets=np.arange(n_episodes + 1, dtype=np.int64) * horizon, metadata={"policy": "random"})

    def truth(self) -> CellTruth:
        """Exact cell-level MAD: the grid world of the same layout (a move changes the cell at most once)."""
        g = grid_state_graph(self.grid)
        h, w = self.wall.shape
        index = np.full((h, w), -1, dtype=np.int64)
        index[g.states[:, 1], g.states[:, 0]] = np.arange(g.n_states)
        return CellTruth(observations=g.states[:, :2].astype(np.float32), distances=g.distances, cell_index=index)


class ContinuousOneWayMaze(ContinuousGridWorld):
    from .worlds import ONE_WAY_MAZE as LAYOUT  # noqa: N811

    DESCRIPTION = "OneWayMaze with a continuous (x, y): noisy moves of 1/4 cell, walls and one-way gates on the landing cell"


CONTINUOUS_WORLDS: dict[str, type[ContinuousGridWorld]] = {"ContinuousOneWayMaze-v0": ContinuousOneWayMaze}


def continuous_truth(env_id: str, **kwargs: Any) -> CellTruth:
    """Exact cell-level truth of a continuous world of ``CONTINUOUS_WORLDS``."""
    name = env_id.split("/", 1)[-1]
    return CONTINUOUS_WORLDS[name](**kwargs).truth()
