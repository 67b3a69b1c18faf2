"""OGBench point mazes (``pointmaze-{medium,large,giant}-{navigate,stitch}-v0``): maps, tasks, cell truth, goal env.

OGBench's convention (``ogbench/locomaze/maze.py``) differs from gymnasium-robotics': the maze unit
is 4, cell (i, j) of the map has its centre at x = 4 j - 4, y = 4 i - 4 (``ij_to_xy``; y grows with
the row, the border walls included in the map), and ``xy_to_ij`` rounds to the nearest centre. The
observation of ``pointmaze-*`` is the point's (x, y) (its qpos); an action a in [-1, 1]^2 moves it
by 0.2 a before MuJoCo resolves the wall contacts, so one cell is about 20 steps. A goal counts as
reached within 1.0 of the goal position (``info['success']``); episodes last 1000 steps.

The maps and the five evaluation tasks (init cell, goal cell) are copied here so that the truth
needs no MuJoCo; ``tests/test_ogbench.py`` checks them against the installed ``ogbench``.
The truth is cell-level BFS over the 4-connected free cells (``madrep.envs.pointmaze.CellMaze``).
"""
from __future__ import annotations

import re
from typing import Any

import gymnasium as gym
import numpy as np

from madrep.errors import BadInput
from madrep.tempfiles import private_tempdir

from .ogbench_goal import OGBenchTaskEnv, check_task
from .pointmaze import LARGE_MAZE, MEDIUM_MAZE

MAZE_UNIT = 4.0
BALL = 0.7  # radius of OGBench's point (locomaze/assets/point.xml, pointbody), in world units
OFFSET = 4.0
GOAL_TOL = 1.0  # point mazes: success within 1.0 of the goal (OGBench's _goal_tol for 'point')
EPISODE_STEPS = 1000  # max_episode_steps of every pointmaze-*-v0
FRAME = (-OFFSET, MAZE_UNIT, -OFFSET, MAZE_UNIT)  # (x0, sx, y0, sy) of madrep.envs.pointmaze.cell_maze

MAPS: dict[str, list[list[int]]] = {
    "medium": MEDIUM_MAZE,  # the same maps as gymnasium-robotics'
    "large": LARGE_MAZE,
    "giant": [
        [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
        [1, 0, 1, 0, 0, 0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 1],
        [1, 0, 1, 0, 1, 1, 0, 1, 0, 1, 0, 0, 1, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 1, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
        [1, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 1],
        [1, 1, 1, 0, 1, 0, 1, 0, 0, 1, 0, 1, 0, 1, 1, 1],
        [1, 0, 0, 0, 1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
        [1, 0, 1, 0, 1, 0, 1, 1, 1, 1, 1, 1, 0, 1, 0, 1],
        [1, 0, 1, 1, 1, 0, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1],
        [1, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1],
        [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    ],
}
# (init_ij, goal_ij) of task1..task5 (MazeEnv.set_tasks)
TASKS: dict[str, list[tuple[tuple[int, int], tuple[int, int]]]] = {
    "medium": [((1, 1), (6, 6)), ((6, 1), (1, 6)), ((5, 3), (4, 2)), ((6, 5), (6, 1)), ((2, 6), (1, 1))],
    "large": [((1, 1), (7, 10)), ((5, 4), (7, 1)), ((7, 4), (1, 10)), ((3, 8), (5, 4)), ((1, 1), (5, 4))],
    "giant": [((1, 1), (10, 14)), ((1, 14), (10, 1)), ((8, 14), (1, 1)), ((8, 3), (5, 12)), ((5, 9), (3, 8))],
}
DATASET_TYPES = ("navigate", "stitch")
_ID = re.compile(r"^(?:ogbench/)?pointmaze-(medium|large|giant)(?:-(navigate|stitch))?(?:-singletask(?:-task([1-5]))?)?-v0$")


def parse_id(env_id: str) -> tuple[str, str | None, int | None]:
    """(maze, dataset type or None, task or None) of ``pointmaze-MAZE[-TYPE][-singletask-taskK]-v0``; BadInput otherwise."""
    m = _ID.match(str(env_id))
    if not m:
        raise BadInput(f"--env: {env_id!r} is not an OGBench point maze (pointmaze-{{medium,large,giant}}-{{navigate,stitch}}-v0)")
    return m.group(1), m.group(2), int(m.group(3)) if m.group(3) else None


def is_ogbench_maze(env_id: str | None) -> bool:
    return bool(env_id) and _ID.match(str(env_id)) is not None


def ogbench_cell_maze(maze: str):
    """The cell-level truth of an OGBench maze (``CellMaze`` in OGBench's frame: centres at 4 j - 4, 4 i - 4)."""
    from madrep.envs.pointmaze import cell_maze

    if maze not in MAPS:
        raise BadInput(f"unknown OGBench maze {maze!r}; known: {', '.join(MAPS)}")
    return cell_maze(MAPS[maze], scale=MAZE_UNIT, frame=FRAME, ball=BALL)


def next_cell_table(cm: Any) -> np.ndarray:
    """``nxt[a, b]``: OGBench's oracle subgoal cell from cell a toward cell b (``get_oracle_subgoal``).

    The first of the neighbours in the order (-1, 0), (0, -1), (1, 0), (0, 1) whose BFS distance to b
    is below the current one; a itself when none is (a == b)."""
    n = cm.n_states
    h, w = cm.wall.shape
    best = np.tile(np.arange(n)[:, None], (1, n))
    best_d = cm.distances.copy()
    for di, dj in ((-1, 0), (0, -1), (1, 0), (0, 1)):
        r, c = cm.cells[:, 0] + di, cm.cells[:, 1] + dj
        ok = (0 <= r) & (r < h) & (0 <= c) & (c < w)
        nb = np.where(ok, cm.cell_index[np.where(ok, r * w + c, 0)], -1)
        d = np.where(nb[:, None] >= 0, cm.distances[np.maximum(nb, 0)], np.inf)  # (n, n)
        better = d < best_d
        best = np.where(better, np.maximum(nb, 0)[:, None], best)
        best_d = np.where(better, d, best_d)
    return best


def vertex_cells(cm: Any) -> np.ndarray:
    """Rows of ``cm.cells`` that are not straight hallway cells (OGBench's navigate goals)."""
    wall = cm.wall
    i, j = cm.cells[:, 0], cm.cells[:, 1]
    vertical = ~wall[i - 1, j] & ~wall[i + 1, j] & wall[i, j - 1] & wall[i, j + 1]
    horizontal = ~wall[i, j - 1] & ~wall[i, j + 1] & wall[i - 1, j] & wall[i + 1, j]
    return np.flatnonzero(~(vertical | horizontal))


def add_noise(xy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """OGBench's ``add_noise``: uniform in +-maze_unit/4 on each coordinate."""
    return xy + rng.uniform(-1.0, 1.0, size=np.shape(xy)) * MAZE_UNIT / 4


class OGBenchGoalEnv(OGBenchTaskEnv):
    """An OGBench ``pointmaze-MAZE-v0`` env on one evaluation task (:class:`madrep.envs.ogbench_goal.OGBenchTaskEnv`).

    OGBench's noisy start and goal are drawn with numpy's global generator, which ``reset(seed)`` seeds
    with ``seed`` first; ``info['goal']`` is the goal (x, y); ``goal_distance`` is the Euclidean distance
    of the point to the goal position. The episode ends on success (within 1.0 of the goal) or after 1000 steps."""

    def __init__(self, maze: str, task_id: int) -> None:
        check_task(f"pointmaze-{maze}-v0", task_id)
        super().__init__(make_ogbench_env(maze), f"pointmaze-{maze}-v0", task_id)
        self.maze = maze

    def replica(self) -> "OGBenchGoalEnv":
        return OGBenchGoalEnv(self.maze, self.task_id)

    def seed_extra(self, seed: int) -> None:
        np.random.seed(seed)

    def goal_distance(self) -> float:
        return float(np.linalg.norm(self.env.unwrapped.get_xy() - self.env.unwrapped.cur_goal_xy))


def make_ogbench_env(maze: str) -> gym.Env:
    """OGBench's own ``pointmaze-MAZE-v0``, leaving no file behind (its maze XML goes to a private
    folder, :func:`madrep.tempfiles.private_tempdir`)."""
    import ogbench.locomaze  # noqa: F401  (registers pointmaze-*-v0)

    with private_tempdir():
        return gym.make(f"pointmaze-{maze}-v0")


def make_task_env(env_id: str, task_id: int) -> gym.Env:
    """The goal env of ``env_id``'s evaluation task ``task_id`` (1..5)."""
    maze, _, _ = parse_id(env_id)
    try:
        return OGBenchGoalEnv(maze, task_id)
    except ImportError as e:
        raise BadInput(f"--env {env_id}: needs ogbench (pip install madrep[ogbench]; import failed: {e})") from None
