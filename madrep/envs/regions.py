"""The known regions of the grid worlds (rooms, the has-key flag) that learned partitions are compared with."""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.errors import BadInput


def world_graph(env_id: str, obs_mode: str = "vector", **kwargs: Any) -> tuple[Any, Any]:
    """(GridWorld, StateGraph) of a madrep grid world, observations in ``obs_mode``."""
    from madrep.envs import grid_state_graph, is_discrete_world, make

    if not is_discrete_world(env_id):
        raise BadInput(f"--env {env_id}: partition properties need a grid world with a known state graph")
    env = make(env_id, obs_mode=obs_mode, **kwargs).unwrapped
    return env, grid_state_graph(env)


def reference_regions(env: Any, graph: Any) -> np.ndarray | None:
    """Known rooms of the world (has-key flag for inventory worlds), or None when it has none."""
    if getattr(env.grid_spec, "regions", None) is None:
        return None
    return env.room_labels(graph.states)


def doorway_states(env: Any, graph: Any) -> np.ndarray:
    """Doorway cells (walls on both sides along one axis, as in ``madrep.envs.grid.room_map``)."""
    wall = np.pad(env.wall, 1, constant_values=True)
    x, y = graph.states[:, 0] + 1, graph.states[:, 1] + 1
    return (wall[y, x - 1] & wall[y, x + 1]) | (wall[y - 1, x] & wall[y + 1, x])
