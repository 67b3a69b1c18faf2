"""``madrep eval gcsl``: roll out a GCSL / GCSL-TVP policy on goal-reaching episodes (same metrics as plan-dist).

GCSL-TVP is given the remaining episode budget as its horizon h (clipped to the trained H), as in
Ghosh et al. (2020).
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from madrep.errors import BadInput
from madrep.eval.plan_dist import (goal_metrics, make_goal_env, per_episode, run_goal_episodes,
                                   save_episodes)
from madrep.train.gcsl import load_gcsl


def evaluate_gcsl(run_dir: str | os.PathLike, env_id: str, *, episodes: int = 20, seed: int = 0,
                  env_kwargs: dict[str, Any] | None = None, plots: str | os.PathLike | None = None,
                  report: str | os.PathLike | None = None, threads: int | None = 1, progress: bool = False) -> dict[str, Any]:
    """Run a GCSL run's greedy policy for ``episodes`` goal episodes of ``env_id``; return the metrics."""
    from madrep.atomic import write_json
    from madrep.runs import check_obs_shape, seed_everything, set_threads

    if episodes < 1:
        raise BadInput(f"--episodes must be >= 1, got {episodes}")
    set_threads(threads)
    seed_everything(seed)
    run = load_gcsl(run_dir)
    env_fn = lambda: make_goal_env(env_id, **(env_kwargs or {}))  # noqa: E731
    probe = env_fn()
    check_obs_shape(probe.observation_space.shape, run.obs_shape, f"--env {env_id}", str(run_dir))
    run.action_spec.check_env(probe.action_space, str(run_dir))

    def act(obs: np.ndarray, goal: np.ndarray, remaining: np.ndarray) -> np.ndarray:
        return run.act(obs, goal, remaining)

    name = "gcsl-tvp" if run.tvp else "gcsl"
    eps = run_goal_episodes(env_fn, act, episodes, seed, progress=progress, desc=name)
    metrics = {"method": name, "env_id": env_id, **goal_metrics(eps), "seed": seed}
    if plots is not None:
        save_episodes(eps, metrics, plots, name.upper(), probe)
    probe.close()
    if report is not None:
        write_json(report, {**metrics, "episodes": per_episode(eps)})
    return {**metrics, "_episodes": eps}
