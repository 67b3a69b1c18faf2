"""Ground truths of continuous worlds for ``madrep eval mad`` and the trainer's ``--eval-env``.

Point mazes: cell-level BFS (``madrep.envs.pointmaze``; OGBench's ``pointmaze-*`` in OGBench's own
frame, ``madrep.envs.ogbench_maze``); madrep's continuous grid worlds: the exact
cell-level MAD of their layout (``madrep.envs.continuous``); MountainCar-v0: minimum-time MAD by a
exact forward search on the true dynamics (``madrep.envs.mountaincar_truth``), on (src, goal) grids of states.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.errors import BadInput

POINT_MAZE_PREFIX = "PointMaze_"


class MountainCarTruth:
    """Minimum-time MAD of MountainCar-v0 for (src, goal) grids of states (no cell centres)."""

    observations = None

    def __init__(self, refine: tuple[float, ...] = (6.0, 9.0), tol: float = 0.02) -> None:
        self.refine, self.tol = tuple(refine), float(tol)
        self.info: dict[str, Any] = {}

    def matrix(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        from madrep.envs.mountaincar_truth import HIGH, LOW, converged_truth

        for name, a in (("source", src), ("goal", dst)):  # a goal outside the box has no cell for the search to enter
            a = np.asarray(a, np.float64).reshape(len(a), -1)
            bad = np.ones(len(a), bool) if a.shape[1] != 2 else np.any((a < LOW - 1e-6) | (a > HIGH + 1e-6), axis=1)
            if bad.any():
                raise BadInput(f"MountainCar-v0: {name} observation {np.round(a[bad][0], 4).tolist()} is not a (position, velocity) "
                               "in [-1.2, 0.6] x [-0.07, 0.07]: is --dataset a MountainCar dataset?")
        d, self.info = converged_truth(src, dst, refine=self.refine, tol=self.tol)
        return d


def is_continuous_env(env_id: str, env_kwargs: dict[str, Any] | None = None) -> bool:
    kw = env_kwargs or {}
    from madrep.envs.ogbench_maze import is_ogbench_maze

    return (env_id.startswith(POINT_MAZE_PREFIX) or is_ogbench_maze(env_id) or "maze_map" in kw or "maze" in kw or env_id.startswith("MountainCar")
            or env_id.split("/", 1)[-1] in _continuous_worlds())


def _continuous_worlds() -> tuple[str, ...]:
    from madrep.envs.continuous import CONTINUOUS_WORLDS

    return tuple(CONTINUOUS_WORLDS)


def continuous_truth(env_id: str, env_kwargs: dict[str, Any] | None = None) -> Any:
    """The ground truth of a continuous world (module docstring); BadInput for an unknown one."""
    kw = dict(env_kwargs or {})
    from madrep.envs.ogbench_maze import is_ogbench_maze, ogbench_cell_maze, parse_id

    if is_ogbench_maze(env_id) and not ("maze_map" in kw or "maze" in kw):
        return ogbench_cell_maze(parse_id(env_id)[0])
    if env_id.startswith(POINT_MAZE_PREFIX) or "maze_map" in kw or "maze" in kw:
        from madrep.envs.pointmaze import cell_maze

        return cell_maze(kw.get("maze_map") or kw.get("maze") or env_id, scale=float(kw.get("maze_size_scaling", 1.0)))
    if env_id.startswith("MountainCar"):
        try:
            refine = tuple(float(g) for g in kw.get("truth_refine", (6.0, 9.0)))
            tol = float(kw.get("truth_tol", 0.02))
        except (TypeError, ValueError):
            raise BadInput(f"--env-kwargs: truth_refine must be a list of numbers and truth_tol a number, got {kw!r}") from None
        if not refine or min(refine) < 1 or not 0 < tol < 0.5:
            raise BadInput(f"--env-kwargs: truth_refine needs numbers >= 1 and truth_tol one in (0, 0.5), got {kw!r}")
        return MountainCarTruth(refine=refine, tol=tol)
    name = env_id.split("/", 1)[-1]
    if name in _continuous_worlds():
        from madrep.envs.continuous import continuous_truth as world_truth

        return world_truth(name, **kw)
    raise BadInput(f"--env: {env_id!r} has no ground truth (discrete madrep worlds, PointMaze_*, pointmaze-*-v0, a maze_map, "
                   f"MountainCar-v0 or {', '.join(_continuous_worlds())})")
