"""Observations that are not the state: fixed views of a point maze's (x, y) position (issue 27).

A view maps the ball's position p = (x, y) to what the agent observes. The world, its dynamics and its
MAD are unchanged, so the cell-level truth of ``madrep.envs.pointmaze`` scores an embedding learned
through any view (``madrep eval mad`` at the view of every free-cell centre):

- ``xy``: p itself;
- ``lift-D`` (D >= 3): a fixed smooth injective map to D coordinates: u = p normalised to [-1, 1]^2
  over the maze, features [u, sin(pi W u + b)] (D - 2 random low frequencies W ~ N(0, 1.5^2), phases b),
  rotated by a fixed random orthogonal D x D matrix, so that no coordinate is x or y;
- ``distract-K``: [p, K coordinates of exogenous noise], i.i.d. N(0, h^2) every step (h: half the maze's
  extent, the spread of p itself), which no action moves;
- ``pixels-N``: an N x N x 3 uint8 top-down image of the maze (walls, floor) with the ball drawn as an
  anti-aliased disc of radius 0.3 cells (sub-pixel positions change the image).

Every view is seeded by its own name (the same ``lift-29`` everywhere) and vectorised over positions.
No torch and no MuJoCo here; :class:`ViewedGoalEnv` shows a goal env through a view.
"""
from __future__ import annotations

import functools
import re
import zlib
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from madrep.errors import BadInput

VIEW_KINDS = ("xy", "lift", "distract", "pixels")
BALL_RADIUS = 0.3  # cells
FLOOR, WALL, BALL = np.array([214, 210, 196]), np.array([46, 52, 80]), np.array([222, 40, 30])


def parse_view(name: str) -> tuple[str, int]:
    """(kind, size) of a view name: ``xy`` -> ("xy", 2), ``lift-29`` -> ("lift", 29), ``pixels-64`` -> ("pixels", 64)."""
    m = re.fullmatch(r"(xy)|(lift|distract|pixels)-(\d+)", str(name))
    if m is None:
        raise BadInput(f"view: unknown {name!r} (use xy, lift-D, distract-K or pixels-N, e.g. lift-29, distract-6, pixels-64)")
    if m.group(1):
        return "xy", 2
    kind, size = m.group(2), int(m.group(3))
    lo = {"lift": 3, "distract": 1, "pixels": 8}[kind]
    if not lo <= size <= 4096:
        raise BadInput(f"view: {name!r}: the size must be between {lo} and 4096")
    return kind, size


@dataclass(frozen=True)
class View:
    """A view of positions in a maze of extent ``lo``..``hi`` (world units, the bounding box of its cells)."""

    name: str
    lo: np.ndarray  # (2,) lower corner (x, y)
    hi: np.ndarray  # (2,) upper corner
    wall: np.ndarray | None = None  # (H, W) bool, row 0 at the top (pixels)
    frame: tuple[float, float, float, float] | None = None  # (x0, sx, y0, sy) of the maze's cells (pixels)

    @property
    def kind(self) -> str:
        return parse_view(self.name)[0]

    @property
    def size(self) -> int:
        return parse_view(self.name)[1]

    @property
    def obs_shape(self) -> tuple[int, ...]:
        kind, n = parse_view(self.name)
        return {"xy": (2,), "lift": (n,), "distract": (2 + n,), "pixels": (n, n, 3)}[kind]

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(np.uint8) if self.kind == "pixels" else np.dtype(np.float32)

    def _rng(self) -> np.random.Generator:
        return np.random.default_rng([zlib.crc32(self.name.encode()), 0x5EE])

    def normalised(self, xy: np.ndarray) -> np.ndarray:
        """p mapped to [-1, 1]^2 over the maze."""
        return 2.0 * (np.asarray(xy, np.float64)[..., :2] - self.lo) / (self.hi - self.lo) - 1.0

    def __call__(self, xy: np.ndarray, rng: np.random.Generator | None = None, chunk: int = 2048,
                 out: np.ndarray | None = None) -> np.ndarray:
        """The observations of positions ``xy`` (N, 2); ``rng`` draws the distractors (default: the view's own).
        Frames are rendered ``chunk`` at a time into ``out`` when given (an (N, n, n, 3) uint8 array, e.g. a
        ``np.memmap``: a million frames never sit in memory)."""
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        kind, n = parse_view(self.name)
        if kind == "xy":
            return xy.astype(np.float32)
        if kind == "lift":
            g = self._rng()
            w, b = g.normal(0.0, 1.5, size=(n - 2, 2)), g.uniform(0.0, 2 * np.pi, size=n - 2)
            q, _ = np.linalg.qr(g.normal(size=(n, n)))
            u = self.normalised(xy)
            return (np.concatenate([u, np.sin(np.pi * u @ w.T + b)], 1) @ q.T).astype(np.float32)
        if kind == "distract":
            g = rng if rng is not None else self._rng()
            h = float(np.mean(self.hi - self.lo)) / 2.0
            return np.concatenate([xy, g.normal(0.0, h, size=(len(xy), n))], 1).astype(np.float32)
        if out is None:
            out = np.empty((len(xy), n, n, 3), np.uint8)
        for lo in range(0, len(xy), chunk):
            out[lo : lo + chunk] = self._render(xy[lo : lo + chunk])
        return out

    def background(self, n: int) -> np.ndarray:
        """(n, n, 3) float image of walls and floor (pixel centres sampled in the maze's cells)."""
        if self.wall is None or self.frame is None:
            raise BadInput(f"view {self.name}: needs the maze's walls")
        x0, sx, y0, sy = self.frame
        px = self.lo[0] + (np.arange(n) + 0.5) / n * (self.hi[0] - self.lo[0])
        py = self.hi[1] - (np.arange(n) + 0.5) / n * (self.hi[1] - self.lo[1])  # image row 0 at the top (largest y)
        col = np.clip(np.floor((px - x0) / sx + 0.5).astype(int), 0, self.wall.shape[1] - 1)
        row = np.clip(np.floor((py - y0) / sy + 0.5).astype(int), 0, self.wall.shape[0] - 1)
        wall = self.wall[row[:, None], col[None, :]]
        return np.where(wall[..., None], WALL, FLOOR).astype(np.float32)

    @functools.cached_property
    def _frame_background(self) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`background` at the view's own size, as floats and as the uint8 frame, made once per view (a
        goal env renders one frame per step)."""
        bg = self.background(self.size)
        return bg, np.clip(np.rint(bg), 0, 255).astype(np.uint8)

    def _render(self, xy: np.ndarray) -> np.ndarray:
        """Frames of positions ``xy`` at the view's size: the background with the ball blended in a small patch
        around each ball (the rest of the frame is a copy of the background)."""
        n = self.size
        bg, bg8 = self._frame_background
        pix = (self.hi - self.lo) / n  # world units per pixel (x, y)
        c = (xy[:, 0] - self.lo[0]) / pix[0] - 0.5  # ball centre in pixel coordinates (column, row)
        r = (self.hi[1] - xy[:, 1]) / pix[1] - 0.5
        cell = abs(self.frame[1]) if self.frame is not None else 1.0
        rad_c, rad_r = BALL_RADIUS * cell / pix[0], BALL_RADIUS * cell / pix[1]
        half = int(np.ceil(max(rad_c, rad_r))) + 1
        size = 2 * half + 1
        c0 = np.clip(np.floor(c).astype(np.int64) - half, 0, max(n - size, 0))  # patch corner, inside the frame
        r0 = np.clip(np.floor(r).astype(np.int64) - half, 0, max(n - size, 0))
        size = min(size, n)
        off = np.arange(size)
        cols, rows = c0[:, None] + off, r0[:, None] + off  # (N, size)
        dc = (cols[:, None, :] - c[:, None, None]) / rad_c
        dr = (rows[:, :, None] - r[:, None, None]) / rad_r
        alpha = np.clip((1.0 - np.sqrt(dc**2 + dr**2)) * min(rad_c, rad_r) + 0.5, 0.0, 1.0)[..., None]  # one pixel of soft edge
        patch = bg[rows[:, :, None], cols[:, None, :]] * (1.0 - alpha) + BALL * alpha
        out = np.broadcast_to(bg8, (len(xy), n, n, 3)).copy()
        out[np.arange(len(xy))[:, None, None], rows[:, :, None], cols[:, None, :]] = np.clip(np.rint(patch), 0, 255).astype(np.uint8)
        return out


def maze_view(name: str, maze: Any) -> View:
    """The view ``name`` of a point maze (a ``madrep.envs.pointmaze.CellMaze``): its extent, walls and cell frame."""
    parse_view(name)
    x0, sx, y0, sy = maze.axes()
    h, w = maze.wall.shape
    xs = np.array([x0 - sx / 2, x0 + (w - 0.5) * sx])
    ys = np.array([y0 - sy / 2, y0 + (h - 0.5) * sy])
    return View(name=str(name), lo=np.array([xs.min(), ys.min()]), hi=np.array([xs.max(), ys.max()]), wall=maze.wall,
                frame=(x0, sx, y0, sy))


@dataclass
class ViewedTruth:
    """The cell-level truth of a maze seen through a view: ``observations`` are the view of every free-cell
    centre (distractors drawn once, seeded), ``distances`` the cell BFS of the maze itself."""

    maze: Any
    view: View
    seed: int = 0

    def __post_init__(self) -> None:
        self.observations = self.view(self.maze.observations, np.random.default_rng([self.seed, 0xCE11]))
        self.distances = self.maze.distances

    @property
    def n_states(self) -> int:
        return self.maze.n_states

    def geodesic(self) -> np.ndarray | None:
        """The maze's free-space geodesic between cell centres (:meth:`madrep.envs.pointmaze.CellMaze.geodesic`): a view
        changes what is observed, not the ball's geometry."""
        return self.maze.geodesic()

    def mad(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Cell MAD between observations, where the view keeps (x, y) in its first two coordinates (xy, distract)."""
        if self.view.kind not in ("xy", "distract"):
            raise BadInput(f"view {self.view.name}: positions cannot be read back from its observations; use --at centres")
        return self.maze.mad(src, dst)


def view_dataset(dataset: Any, name: str, maze: Any, seed: int = 0, alloc: Any = None) -> Any:
    """The same trajectories seen through view ``name``: observations view(x, y) (first two coordinates of the
    dataset's observations), everything else unchanged; metadata records the view. ``alloc(shape, dtype)``
    makes the frames' array (``madrep.data.scratch.scratch_arrays``: memory-mapped when large)."""
    from dataclasses import replace

    obs = np.asarray(dataset.observations)
    if obs.ndim != 2 or obs.shape[1] < 2:
        raise BadInput(f"{dataset.source or 'dataset'}: a view needs (x, y) observations, got shape {obs.shape[1:]}")
    v = maze_view(name, maze)
    frames = alloc((len(obs), *v.obs_shape), v.dtype) if alloc is not None and v.kind == "pixels" else None
    out = v(obs[:, :2], np.random.default_rng([seed, 0xD15]), out=frames)
    meta = {**dataset.metadata, "view": name, "view_seed": int(seed)}
    return replace(dataset, observations=out, metadata=meta)


class ViewedGoalEnv(gym.Wrapper):
    """A goal env of a point maze (observations and ``info['goal']`` are (x, y)) seen through a view.

    The agent gets ``view(obs)`` and ``info['goal'] = view(goal)``; ``info['position']`` and
    ``info['goal_position']`` keep the (x, y) underneath, which the episode recorder stores instead of
    the observation (a 64 x 64 frame per step would not fit the report). Distractors are drawn from a
    generator seeded by ``reset(seed)``. The success rule and the goal distance stay the env's own."""

    def __init__(self, env: gym.Env, view: View) -> None:
        super().__init__(env)
        self.view = view
        low, high = (0, 255) if view.dtype == np.uint8 else (-np.inf, np.inf)
        self.observation_space = gym.spaces.Box(low, high, view.obs_shape, view.dtype)
        self._rng = np.random.default_rng(0)

    def replica(self) -> "ViewedGoalEnv":
        """Another env like this one, seen through the same view (envs in lockstep: ``madrep.eval.ogbench_tasks``)."""
        return ViewedGoalEnv(self.env.replica(), self.view)

    def _see(self, xy: Any) -> np.ndarray:
        return self.view(np.asarray(xy, np.float64).ravel()[None, :2], self._rng)[0]

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        self._rng = np.random.default_rng([0 if seed is None else int(seed), 0x60A1])
        obs, info = self.env.reset(seed=seed, options=options)
        info = dict(info)
        if "goal" in info:
            info["goal_position"] = np.asarray(info["goal"], np.float32)
            info["goal"] = self._see(info["goal"])
        info["position"] = np.asarray(obs, np.float32)
        return self._see(obs), info

    def step(self, action: Any):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return self._see(obs), reward, terminated, truncated, {**info, "position": np.asarray(obs, np.float32)}


def viewed(env: Any, name: str, maze: Any) -> Any:
    """``env`` seen through view ``name`` of ``maze`` (:class:`ViewedGoalEnv`); ``env`` itself for ``xy``."""
    return env if parse_view(name)[0] == "xy" else ViewedGoalEnv(env, maze_view(name, maze))


def apply_view(dataset: Any, name: str, maze: Any, seed: int = 0, alloc: Any = None) -> Any:
    """:func:`view_dataset` unless the view is ``xy`` (the dataset as collected)."""
    return dataset if parse_view(name)[0] == "xy" else view_dataset(dataset, name, maze, seed=seed, alloc=alloc)
