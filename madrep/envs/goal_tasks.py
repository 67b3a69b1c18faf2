"""Goal-reaching tasks of thesis §8.2.1: classic control with a fixed goal state, and a robot-arm reach.

The classic-control tasks subclass gymnasium's environments, keeping their reward, termination
and (through the registry) time limit, and add the thesis' goal state: ``goal_observation`` on the
unwrapped env, ``info["goal"]`` and ``info["goal_distance"]`` (Euclidean, observation space).

``FetchReachGoal`` wraps gymnasium-robotics' FetchReach (an optional extra: ``pip install
madrep[robotics]``), imported lazily so that ``import madrep`` never imports mujoco.
"""
from __future__ import annotations

import contextlib
import io
import sys
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.envs.classic_control import AcrobotEnv, CartPoleEnv, MountainCarEnv, PendulumEnv

from madrep.errors import BadInput

GOAL_STATES: dict[str, list[float]] = {  # thesis §8.2.1
    "MountainCarGoal-v0": [0.50427865, 0.02712902],
    "CartPoleGoal-v0": [0.0, 0.0, 0.0, 0.0],
    "AcrobotGoal-v0": [-0.9661, 0.2581, 0.8875, 0.4607, -1.8354, -5.0],
    "PendulumGoal-v0": [1.0, 0.0, 0.0],
}
BASE_TASKS: dict[str, str] = {  # goal task -> the gymnasium task it adds a goal state to
    "MountainCarGoal-v0": "MountainCar-v0", "CartPoleGoal-v0": "CartPole-v0", "AcrobotGoal-v0": "Acrobot-v1",
    "PendulumGoal-v0": "Pendulum-v1",
}
FETCH_SUCCESS_M = 0.05


def goal_distance(obs: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Euclidean distance between observations and goal observations (last axis)."""
    return np.linalg.norm(np.asarray(obs, np.float64) - np.asarray(goal, np.float64), axis=-1)


class _GoalMixin:
    """Adds a fixed goal observation and its distance to ``info`` of a gymnasium env."""

    GOAL_ID: str
    goal_observation: np.ndarray

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.goal_observation = np.asarray(GOAL_STATES[self.GOAL_ID], dtype=np.float32)

    def _goal_info(self, obs: np.ndarray, info: dict[str, Any]) -> dict[str, Any]:
        info = dict(info)
        info["goal"] = self.goal_observation.copy()
        info["goal_distance"] = float(goal_distance(obs, self.goal_observation))
        return info

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        self.goal_observation = np.asarray(GOAL_STATES[self.GOAL_ID], dtype=np.float32)
        obs, info = super().reset(seed=seed, options=options)
        return obs, self._goal_info(obs, info)

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, reward, terminated, truncated, self._goal_info(obs, info)


class MountainCarGoal(_GoalMixin, MountainCarEnv):
    """MountainCar-v0 with goal state [0.50427865, 0.02712902]."""

    GOAL_ID = "MountainCarGoal-v0"


class CartPoleGoal(_GoalMixin, CartPoleEnv):
    """CartPole-v0 with goal state [0, 0, 0, 0]."""

    GOAL_ID = "CartPoleGoal-v0"


class AcrobotGoal(_GoalMixin, AcrobotEnv):
    """Acrobot-v1 with goal state [-0.9661, 0.2581, 0.8875, 0.4607, -1.8354, -5.0]."""

    GOAL_ID = "AcrobotGoal-v0"


class PendulumGoal(_GoalMixin, PendulumEnv):
    """Pendulum-v1 with goal state [1, 0, 0] (upright, at rest)."""

    GOAL_ID = "PendulumGoal-v0"


# gymnasium-robotics prints this notice (through farama_notifications, with print(file=sys.stderr), not
# a warning) on its first import; it concerns the Adroit hand tasks, which madrep does not use.
_ADROIT_NOTICE = "environment's reward functions were updated"


def import_robotics(module: str, name: str) -> Any:
    """``from gymnasium_robotics.<module> import <name>``, dropping only its unrelated Adroit-hand notice from stderr."""
    import importlib

    buf = io.StringIO()
    try:
        with contextlib.redirect_stderr(buf):
            return getattr(importlib.import_module(f"gymnasium_robotics.{module}"), name)
    finally:
        rest = "".join(line for line in buf.getvalue().splitlines(keepends=True) if _ADROIT_NOTICE not in line)
        if rest:
            sys.stderr.write(rest)


class FetchReachGoal(gym.Env):
    """FetchReach with a flat Box observation (gripper position first) and a goal per episode.

    ``info["goal"]`` is observation-shaped: the reset observation with the desired goal position in
    the gripper slots; ``info["desired_goal"]`` is the 3-D goal. The episode terminates on success
    (gripper within 0.05 m of the goal); the reward is FetchReach's sparse reward (-1 / 0).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    OBS_DIMS: int | None = None  # observe the first OBS_DIMS entries of FetchReach's observation (None: all 10)

    def __init__(self, render_mode: str | None = None, **kwargs) -> None:
        try:
            MujocoFetchReachEnv = import_robotics("envs.fetch.reach", "MujocoFetchReachEnv")
        except ImportError as e:
            raise BadInput(f"FetchReachGoal-v0 needs gymnasium-robotics: pip install madrep[robotics] (import failed: {e})") from None
        self._env = MujocoFetchReachEnv(reward_type="sparse", render_mode=render_mode, **kwargs)
        self.render_mode = render_mode
        shape = (self.OBS_DIMS or self._env.observation_space["observation"].shape[0],)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=shape, dtype=np.float32)
        self.action_space = self._env.action_space
        self.goal_observation = np.zeros(shape, dtype=np.float32)
        self.desired_goal = np.zeros(3, dtype=np.float32)

    def _info(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> dict[str, Any]:
        dist = float(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]))
        return {**info, "goal": self.goal_observation.copy(), "desired_goal": self.desired_goal.copy(),
                "goal_distance": dist, "is_success": dist < FETCH_SUCCESS_M}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs, info = self._env.reset(seed=seed, options=options)
        flat = self._observe(obs)
        self.desired_goal = obs["desired_goal"].astype(np.float32)
        self.goal_observation = flat.copy()
        self.goal_observation[:3] = self.desired_goal
        return flat, self._info(obs, info)

    def step(self, action):
        obs, reward, _, truncated, info = self._env.step(action)
        info = self._info(obs, info)
        success = bool(info["is_success"])
        # reaching the goal on the time limit's last step is a termination, not also a truncation
        return self._observe(obs), float(reward), success, bool(truncated) and not success, info

    def _observe(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        return obs["observation"][: self.OBS_DIMS].astype(np.float32)

    def render(self):
        return self._env.render()

    def close(self) -> None:
        self._env.close()


class FetchReachXYZGoal(FetchReachGoal):
    """FetchReach observed by the gripper position alone (3-D), as SawyerReachXYZEnv-v1 of thesis
    Table 8.1 is; the goal observation is the desired position. The mocap-driven gripper is close to
    kinematic, so the position is (nearly) a Markov state, and every goal is a state of the dataset
    rather than a position paired with the velocities and finger state of the reset."""

    OBS_DIMS = 3


GOAL_TASKS: dict[str, tuple[str, int, str]] = {  # id -> (entry point, max_episode_steps, description)
    "MountainCarGoal-v0": ("madrep.envs.goal_tasks:MountainCarGoal", 200, "MountainCar-v0, goal [0.504, 0.027]"),
    "CartPoleGoal-v0": ("madrep.envs.goal_tasks:CartPoleGoal", 200, "CartPole-v0, goal [0, 0, 0, 0]"),
    "AcrobotGoal-v0": ("madrep.envs.goal_tasks:AcrobotGoal", 500, "Acrobot-v1, goal [-0.97, 0.26, 0.89, 0.46, -1.84, -5]"),
    "PendulumGoal-v0": ("madrep.envs.goal_tasks:PendulumGoal", 200, "Pendulum-v1, goal [1, 0, 0]"),
    "FetchReachGoal-v0": ("madrep.envs.goal_tasks:FetchReachGoal", 50, "FetchReach (gymnasium-robotics), goal per episode, success < 0.05 m"),
    "FetchReachXYZGoal-v0": ("madrep.envs.goal_tasks:FetchReachXYZGoal", 50, "FetchReach observed by gripper position (3-D, as SawyerReachXYZ), goal per episode"),
}
