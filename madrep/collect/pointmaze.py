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

from madrep.collect import partial as pt
from madrep.collect.results import fixed_length_dataset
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
                       kp: float = 10.0, kd: float = 1.0, n_envs: int = 16, metadata: dict | None = None,
                       partial: Any = None, checkpoint_every: float = 60.0):
    """Roll out ``episodes`` episodes of ``steps`` steps of ``policy`` (navigate | random) on a point maze.

    Returns a :class:`madrep.data.Dataset` of (x, y) observations, float32 actions, zero rewards, every
    episode truncated. With ``partial`` (:class:`madrep.collect.partial.Partial`), it checkpoints after a
    batch of ``n_envs`` episodes (each episode's env is reset with a seed from the stream, so the stream and
    the arrays so far are the whole state) and continues from such a checkpoint.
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
    def run_batch(e0: int) -> None:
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

    def get_state(done: int) -> dict[str, Any]:
        return {"rng": pt.stream_state(rng), **pt.arrays_state({"obs": obs_all[:done], "act": act_all[:done]})}

    def set_state(state: dict[str, Any]) -> None:
        pt.set_stream(rng, state["rng"])
        done = len(state["obs"])
        obs_all[:done], act_all[:done] = state["obs"].numpy(), state["act"].numpy()

    pt.resumable_batches(partial, checkpoint_every, episodes, n_envs, run_batch, get_state, set_state)
    for env in envs:
        env.close()
    return fixed_length_dataset(obs_all, act_all, {"policy": f"pointmaze-{policy}", "maze_map": as_maze_map(maze), "noise": noise,
                                                   "seed": seed, **(metadata or {})})
