"""Environments of the thesis under the gymnasium ``madrep/`` namespace, and their exact MAD.

Importing this package registers every env (idempotently, with string entry points, so nothing
heavy is imported until an env is made)::

    env = madrep.envs.make("NineRooms0-v0", jitter=0.1)      # or "madrep/NineRooms0-v0"
    graph = madrep.envs.exact_mad("NineRooms0-v0")           # StateGraph with all-pairs d_MAD

Grid worlds accept ``random_start``, ``max_steps``, ``goal`` (None: reward-free, no termination),
``jitter`` and ``obs_mode`` ("vector" | "image"). ``MontezumaRoom1-v0`` (ale-py, imported only when
made) is the first room of Montezuma's Revenge observed through RAM (``madrep.envs.montezuma``).
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from madrep.errors import BadInput
from madrep.tempfiles import private_tempdir

from .continuous import CONTINUOUS_WORLDS
from .goal_tasks import GOAL_TASKS
from .grid import GridSpec, GridWorld
from .mad import StateGraph, all_pairs_mad, grid_state_graph
from .montezuma import MontezumaRoom1
from .worlds import WORLDS

# Worlds that are not grids but give the agents an integer info["state"] (ale_py is imported only on make).
STATE_WORLDS = {"MontezumaRoom1-v0": MontezumaRoom1}

NAMESPACE = "madrep"

__all__ = [
    "CONTINUOUS_WORLDS", "GridSpec", "GridWorld", "StateGraph", "all_pairs_mad", "grid_state_graph", "make", "list_envs",
    "exact_mad", "describe_env", "is_discrete_world", "provides_state", "STATE_WORLDS", "register_envs", "env_ids", "full_id", "make_env", "is_madrep_env",
]


def _descriptions() -> dict[str, str]:
    out = {name: cls.SPEC.description for name, cls in WORLDS.items()}
    out.update({name: desc for name, (_, _, desc) in GOAL_TASKS.items()})
    out.update({name: cls.DESCRIPTION for name, cls in CONTINUOUS_WORLDS.items()})
    out.update({name: cls.DESCRIPTION for name, cls in STATE_WORLDS.items()})
    return out


def register_envs() -> None:
    """Register every madrep env with gymnasium (a no-op for ids already registered)."""
    for name, cls in WORLDS.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{cls.__module__}:{cls.__name__}")
    for name, (entry, steps, _) in GOAL_TASKS.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry, max_episode_steps=steps)
    for name, cls in {**CONTINUOUS_WORLDS, **STATE_WORLDS}.items():
        env_id = f"{NAMESPACE}/{name}"
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=f"{cls.__module__}:{cls.__name__}")


def env_ids() -> list[str]:
    """Every registered madrep env id, without the namespace."""
    return list(WORLDS) + list(GOAL_TASKS) + list(CONTINUOUS_WORLDS) + list(STATE_WORLDS)


def full_id(env_id: str) -> str:
    """``madrep/<name>`` for a madrep env name (with or without the namespace); BadInput if unknown."""
    name = env_id.split("/", 1)[1] if env_id.startswith(NAMESPACE + "/") else env_id
    if name not in WORLDS and name not in GOAL_TASKS and name not in CONTINUOUS_WORLDS and name not in STATE_WORLDS:
        raise BadInput(f"unknown env {env_id!r}; known: {', '.join(env_ids())}")
    return f"{NAMESPACE}/{name}"


def list_envs() -> list[tuple[str, str]]:
    """(id, one-line description) of every madrep env."""
    desc = _descriptions()
    return [(f"{NAMESPACE}/{name}", desc[name]) for name in env_ids()]


def is_discrete_world(env_id: str) -> bool:
    """Whether ``env_id`` is a finite grid world with an exact state graph."""
    return full_id(env_id).split("/", 1)[1] in WORLDS


def provides_state(env_id: str) -> bool:
    """Whether ``env_id``'s ``info["state"]`` is the integer state vector the agents read: the grid
    worlds and the :data:`STATE_WORLDS` (MontezumaRoom1-v0: (x, y, has_key) from RAM)."""
    name = full_id(env_id).split("/", 1)[1]
    return name in WORLDS or name in STATE_WORLDS


def make(env_id: str, **kwargs: Any) -> gym.Env:
    """``gymnasium.make`` for a madrep env (``"NineRooms0-v0"`` or ``"madrep/NineRooms0-v0"``)."""
    register_envs()
    fid = full_id(env_id)
    try:
        with private_tempdir():  # some envs wrap gymnasium-robotics mazes, which leave an XML per env
            return gym.make(fid, **kwargs)
    except TypeError as e:
        if "keyword argument" not in str(e):
            raise
        raise BadInput(f"bad keyword argument for env {env_id!r}: {e}") from None


def is_madrep_env(env_id: str) -> bool:
    """Whether ``env_id`` names a madrep env (with or without the ``madrep/`` namespace)."""
    return env_id.startswith(NAMESPACE + "/") or env_id in env_ids()


def make_env(env_id: str, env_kwargs: dict | None = None, max_steps: int | None = None) -> gym.Env:
    """A madrep env (``madrep/...``) or any registered gymnasium env; BadInput when unknown.

    ``max_steps`` is the grid worlds' own ``max_steps`` argument, and the ``TimeLimit`` of others.
    """
    kwargs = dict(env_kwargs or {})
    if is_madrep_env(env_id):
        if max_steps is not None:
            kwargs["max_steps" if provides_state(env_id) else "max_episode_steps"] = max_steps
        return make(env_id, **kwargs)
    try:
        spec = gym.spec(env_id)
    except gym.error.Error as e:
        raise BadInput(f"--env: unknown environment {env_id!r} ({str(e).splitlines()[0]})") from None
    try:
        with private_tempdir():  # gymnasium-robotics' mazes leave /tmp/ant_maze<time>.xml per env otherwise
            return gym.make(spec, max_episode_steps=max_steps, **kwargs)
    except TypeError as e:
        raise BadInput(f"--env-kwargs: bad keyword argument for env {env_id!r}: {e}") from None


def describe_env(env_id: str, **kwargs: Any) -> list[tuple[str, str]]:
    """(field, value) rows describing one env: spaces, horizon, start, goal and state-graph size."""
    env = make(env_id, **kwargs)
    inner = env.unwrapped
    rows = [("id", full_id(env_id)), ("description", dict(list_envs())[full_id(env_id)]),
            ("observation_space", str(env.observation_space)), ("action_space", str(env.action_space))]
    if isinstance(inner, GridWorld):
        graph = grid_state_graph(inner)
        rows += [("size", f"{inner.width - 2}x{inner.height - 2} interior"), ("max_steps", str(inner.max_steps)),
                 ("start", "uniform over free cells" if inner.random_start else str(inner.start)),
                 ("goal", "sampled per episode" if inner.sample_goal else str(inner.goal)),
                 ("random_action_prob", str(inner.grid_spec.random_action_prob)),
                 ("stay_prob", str(inner.grid_spec.stay_prob)), ("n_states", str(graph.n_states)),
                 ("max_finite_mad", str(int(graph.distances[np.isfinite(graph.distances)].max())))]
    elif hasattr(inner, "describe"):
        rows += inner.describe()
    else:
        rows += [("max_episode_steps", str(env.spec.max_episode_steps)),
                 ("goal", str(getattr(inner, "goal_observation", None)))]
    env.close()
    return rows


def exact_mad(env_id: str, **kwargs: Any) -> StateGraph:
    """Exact all-pairs Minimum Action Distance of a discrete world (thesis §7.1.1) as a StateGraph."""
    if not is_discrete_world(env_id):
        raise BadInput(f"env {env_id!r} has no finite state graph; exact MAD needs one of: {', '.join(WORLDS)}")
    env = WORLDS[full_id(env_id).split("/", 1)[1]](**kwargs)
    return grid_state_graph(env)


register_envs()
