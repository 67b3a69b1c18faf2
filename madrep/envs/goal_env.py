"""Goal-reaching episodes' environment side: the goal tasks plain ids map to, an env's time limit, its own
distance to the goal and its success rule (shared by ``eval plan-dist``, ``eval gcsl`` and ``eval compare``;
the env of an id is :meth:`madrep.envs.world.World.goal_env`)."""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from .goal_tasks import BASE_TASKS

# Plain gymnasium ids map to the goal tasks of §8.2.1 (same dynamics and reward, plus the goal state).
GOAL_ALIASES = {base: goal for goal, base in BASE_TASKS.items()} | {
    "CartPole-v1": "CartPoleGoal-v0", "Pendulum-v0": "PendulumGoal-v0",
    "FetchReach": "FetchReachGoal-v0", "FetchReach-v4": "FetchReachGoal-v0",
}
SUCCESS_RADIUS = 0.1  # success on goal tasks whose termination is not the goal (Euclidean, obs space)


def base_task(env_id: str | None) -> str | None:
    """The gymnasium task an id names, namespace and goal wrapper stripped: ``madrep/MountainCarGoal-v0``,
    ``MountainCarGoal-v0`` and ``MountainCar-v0`` all give ``MountainCar-v0``."""
    if not env_id:
        return None
    name = env_id.split("/", 1)[1] if env_id.startswith("madrep/") else env_id
    name = GOAL_ALIASES.get(name, name)
    return BASE_TASKS.get(name, name)


def max_episode_steps(env: gym.Env) -> int:
    steps = getattr(env.spec, "max_episode_steps", None) if env.spec is not None else None
    return int(steps or getattr(env.unwrapped, "max_steps", 0) or 1000)


def is_grid(env: gym.Env) -> bool:
    from madrep.envs.grid import GridWorld

    return isinstance(env.unwrapped, GridWorld)


def true_distance(env: gym.Env, obs: np.ndarray, info: dict[str, Any], goal: np.ndarray) -> float:
    """The env's own distance to the goal: cell L1 on grids (the MAD of open grids), else Euclidean."""
    if is_grid(env):
        g = env.unwrapped.goal
        return float(abs(int(info["state"][0]) - g[0]) + abs(int(info["state"][1]) - g[1]))
    if "goal_distance" in info:
        return float(info["goal_distance"])
    return float(np.linalg.norm(np.asarray(obs, np.float64).ravel() - np.asarray(goal, np.float64).ravel()))


def reached(env: gym.Env, terminated: bool, info: dict[str, Any], distance: float) -> bool:
    """Goal reached: ``info["is_success"]``; termination on grids, MountainCar and Acrobot (their goal
    ends the episode); else final distance <= SUCCESS_RADIUS."""
    from gymnasium.envs.classic_control import AcrobotEnv, MountainCarEnv

    if "is_success" in info:
        return bool(info["is_success"])
    if is_grid(env) or isinstance(env.unwrapped, (MountainCarEnv, AcrobotEnv)):
        return bool(terminated)
    return distance <= SUCCESS_RADIUS
