"""Navigate-style and random-action datasets of gymnasium-robotics point mazes.

``navigate``: a noisy waypoint controller (what OGBench's and D4RL's maze generators do): each
episode starts where the env resets it, draws a random goal cell, follows the BFS route over cells
by PD steering to the centre of the next cell on the route, a = clip(kp (c - x) - kd v + N(0, sigma^2)),
and draws a new goal cell whenever it reaches the goal. ``random``: uniform actions in [-1, 1]^2.
The recorded observation is the ball's (x, y) (``obs['observation'][:2]``).

The controller is vectorised over a batch of env copies stepped together (MuJoCo steps each copy;
everything else is array code).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.data.dataset import Dataset
from madrep.envs.pointmaze import as_maze_map, bfs_next_cell, cell_maze
from madrep.errors import BadInput
from madrep.tempfiles import private_tempdir

POLICIES = ("navigate", "random")


def make_point_maze(maze: Any, seed: int | None = None, **kwargs: Any):
    """A gymnasium-robotics PointMazeEnv on ``maze`` (name, gymnasium id or maze_map), continuing, no time limit."""
    from madrep.envs.goal_tasks import import_robotics

    PointMazeEnv = import_robotics("envs.maze.point_maze", "PointMazeEnv")
    with private_tempdir():  # gymnasium-robotics leaves /tmp/ant_maze<time>.xml per env otherwise
        return PointMazeEnv(maze_map=as_maze_map(maze), continuing_task=True, reset_target=False, **kwargs)


def collect_point_maze(maze: Any, policy: str, episodes: int, steps: int, *, seed: int = 0, noise: float = 0.5,
                       kp: float = 10.0, kd: float = 1.0, n_envs: int = 16, metadata: dict | None = None):
    """Roll out ``episodes`` episodes of ``steps`` steps of ``policy`` (navigate | random) on a point maze.

    Returns a :class:`madrep.data.Dataset` of (x, y) observations, float32 actions, zero rewards, every
    episode truncated.
    """

    if policy not in POLICIES:
        raise BadInput(f"--policy: unknown point-maze policy {policy!r} (choose from {', '.join(POLICIES)})")
    if episodes <= 0 or steps <= 0:
        raise BadInput("episodes and steps must be positive")
    truth = cell_maze(maze)
    nxt = bfs_next_cell(truth) if policy == "navigate" else None
    rng = np.random.default_rng(seed)
    n_envs = max(1, min(n_envs, episodes))
    envs = [make_point_maze(maze) for _ in range(n_envs)]
    obs_all = np.zeros((episodes, steps + 1, 2), np.float32)
    act_all = np.zeros((episodes, steps, 2), np.float32)
    for e0 in range(0, episodes, n_envs):
        batch = list(range(e0, min(e0 + n_envs, episodes)))
        state = np.zeros((len(batch), 4))
        for k, e in enumerate(batch):
            o, _ = envs[k].reset(seed=int(rng.integers(2**31 - 1)))
            state[k] = o["observation"]
        goal = rng.integers(truth.n_states, size=len(batch))
        last = np.maximum(truth.cell_of(state[:, :2]), 0)
        obs_all[batch, 0] = state[:, :2]
        for t in range(steps):
            if policy == "navigate":
                cur = truth.cell_of(state[:, :2])
                cur = np.where(cur >= 0, cur, last)
                last = cur
                reached = cur == goal
                goal = np.where(reached, rng.integers(truth.n_states, size=len(batch)), goal)
                target = truth.observations[nxt[cur, goal]].astype(np.float64)
                a = kp * (target - state[:, :2]) - kd * state[:, 2:4] + rng.normal(0.0, noise, size=(len(batch), 2))
            else:
                a = rng.uniform(-1.0, 1.0, size=(len(batch), 2))
            a = np.clip(a, -1.0, 1.0).astype(np.float32)
            for k in range(len(batch)):
                o, *_ = envs[k].step(a[k])
                state[k] = o["observation"]
            obs_all[batch, t + 1] = state[:, :2]
            act_all[batch, t] = a
    for env in envs:
        env.close()
    return fixed_length_dataset(obs_all, act_all, {"policy": f"pointmaze-{policy}", "maze_map": as_maze_map(maze), "noise": noise,
                                                   "seed": seed, **(metadata or {})})


def fixed_length_dataset(obs_all: np.ndarray, act_all: np.ndarray, metadata: dict) -> Dataset:
    """A Dataset of E episodes of T steps from (E, T + 1, d) observations and (E, T, k) actions: no
    reward, no termination, each episode truncated at its last step."""
    episodes, steps = act_all.shape[:2]
    n = episodes * steps
    return Dataset(
        observations=obs_all.reshape(n + episodes, -1), actions=act_all.reshape(n, -1), rewards=np.zeros(n, np.float32),
        terminations=np.zeros(n, bool), truncations=np.tile(np.arange(steps) == steps - 1, episodes),
        step_offsets=np.arange(episodes + 1, dtype=np.int64) * steps, metadata=metadata,
    )


def collect_special(env_id: str, policy: str, episodes: int, out: Any, *, seed: int, format: str,
                    env_kwargs: dict | None, max_steps: int | None, overwrite: bool, n_envs: int):
    """``madrep collect`` for the continuous-state generators: ``--policy navigate | random`` on a point maze
    (``PointMaze_*`` ids or ``--env-kwargs '{"maze_map": ...}'``; ``--max-steps`` = episode length, default
    200) and ``--policy random-start`` on MountainCar-v0 (uniform starts, random actions, 200 steps)."""
    import time
    from pathlib import Path

    from madrep.collect.core import CollectResult, _destination
    from madrep.data import write_dataset

    kw = dict(env_kwargs or {})
    if policy == "ogbench":
        from madrep.collect.ogbench import collect_ogbench_dataset

        return collect_ogbench_dataset(env_id, episodes, out, seed=seed, format=format, max_steps=max_steps, overwrite=overwrite,
                                       n_envs=n_envs, noise=float(kw.get("noise", 0.5)))
    if episodes <= 0:
        raise BadInput(f"--episodes: must be >= 1, got {episodes}")
    dest = _destination(out, format)
    if dest.exists() and not overwrite:
        raise BadInput(f"{dest}: already exists (pass --overwrite to replace it)")
    t0 = time.perf_counter()
    steps = int(max_steps or 200)
    if policy == "random-start":
        if not env_id.startswith("MountainCar"):
            raise BadInput(f"--policy random-start: only for MountainCar-v0, not {env_id!r}")
        from madrep.collect.mountaincar import mountaincar_random_starts

        ds = mountaincar_random_starts(episodes, steps, seed=seed)
    else:
        maze = kw.get("maze_map") or kw.get("maze") or env_id
        ds = collect_point_maze(maze, policy, episodes, steps, seed=seed, noise=float(kw.get("noise", 0.5)), n_envs=n_envs)
    seconds = time.perf_counter() - t0
    meta = {k: v for k, v in ds.metadata.items() if k != "policy"}
    meta.update({"seed": seed, "episodes": episodes, "max_steps": steps, "collect_seconds": round(seconds, 3)})
    path = write_dataset(ds, out, format=format, env_id=env_id, env_kwargs=kw, policy=policy, metadata=meta, overwrite=overwrite)
    returns = ds.episode_returns()
    summary = {"path": str(path), "env_id": env_id, "policy": policy, "episodes": int(ds.n_episodes), "steps": int(ds.n_steps),
               "mean_return": float(returns.mean()), "max_return": float(returns.max()), "min_return": float(returns.min()),
               "seconds": seconds, "env_steps": int(ds.n_steps), "steps_per_s": ds.n_steps / max(seconds, 1e-9),
               "fingerprint": ds.fingerprint()}
    return CollectResult(path=Path(path), summary=summary)
