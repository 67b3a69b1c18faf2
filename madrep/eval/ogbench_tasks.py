"""Goal episodes on OGBench's envs (point mazes and manipulation): its five evaluation tasks, each a row, and their mean.

As OGBench's own evaluation (``impls/main.py``, ``impls/utils/evaluation.py``): each task resets the env
with ``options={'task_id': k}`` (the task's start, its goal observation in ``info['goal']``), the episode
ends on ``info['success']`` (OGBench's success rule) or at the env's time limit, and the score is the
success of the last step, its rate per task and the mean over the tasks; 50 episodes per task by default
(the number of OGBench's reference runs, ``--eval_episodes=50``). Episode i of every task is reset with
seed ``seed + i``. The envs (``min(episodes, 50)`` in lockstep, fewer where memory is short: :func:`pool_size`)
are made once, the first and its replicas (:meth:`madrep.envs.ogbench_goal.OGBenchTaskEnv.replica`), and serve
every task (the task is a reset option).
"""
from __future__ import annotations

import os
from typing import Any

import numpy as np

from madrep.envs.ogbench_goal import N_TASKS
from madrep.envs.world import World
from madrep.errors import BadInput
from madrep.eval.rollouts import episode_count, goal_metrics, per_episode, run_goal_episodes, save_episodes

PARALLEL = 50  # envs in lockstep (the actor sees batches of up to this many)
POOL_MEMORY = 0.5  # the pool of envs takes at most this fraction of the memory available when it is made


def _meminfo_mb(key: str, path: str = "/proc/meminfo") -> float | None:
    """A field of /proc/meminfo (or /proc/self/status) in MB; None where there is none (not Linux)."""
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def pool_size(want: int, per_env_mb: float | None, available_mb: float | None) -> int:
    """Envs to run in lockstep: ``want``, or fewer so that the pool fits ``POOL_MEMORY`` of the available memory
    (a manipulation env takes about 370 MB after its first reset, measured on cube-single: 50 of them, 18 GB, do not
    fit in 24 GB beside a model); at least 1, and ``want`` where either figure is unknown."""
    if not per_env_mb or per_env_mb <= 0 or available_mb is None:
        return max(1, want)
    return int(max(1, min(want, 1 + POOL_MEMORY * available_mb // per_env_mb)))


def evaluate_tasks(act: Any, world: World, run_dir: str | os.PathLike, obs_shape: tuple[int, ...], action_spec: Any, config: Any, *,
                   method: str, plots: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                   progress: bool = False, extra: dict[str, Any] | None = None, run_config: dict[str, Any] | None = None) -> dict[str, Any]:
    """``evaluate_policy`` for the world of an OGBench id: ``config.episodes`` (default 50) episodes on each of ``config.tasks``.

    The metrics are the mean over tasks (``success_rate`` etc.), ``task{k}_success_rate`` flat, and
    ``per_task``, one dict per task with the goal-episode metrics of that task."""
    from madrep.atomic import write_report

    tasks = tuple(int(t) for t in config.tasks)
    env_id = world.env_id
    if not tasks or any(not 1 <= t <= N_TASKS for t in tasks):
        raise BadInput(f"--tasks: {env_id} has OGBench's evaluation tasks 1-{N_TASKS}, got {','.join(map(str, tasks)) or 'none'}")
    n = episode_count(config, world)
    from madrep.eval.env_rule import check_env

    probe = world.goal_env(tasks[0])
    try:
        check_env(run_dir, run_config or {}, env_id, probe.observation_space.shape, obs_shape, force=config.force)
        action_spec.check_env(probe.action_space, str(run_dir))
    except BaseException:
        probe.close()
        raise
    pool = [probe]
    rows, every = [], []
    try:
        want = min(n, PARALLEL)
        if want > 1:  # the first replica, reset, measures what one env costs
            before = _meminfo_mb("VmRSS", "/proc/self/status")
            pool.append(probe.replica())
            pool[-1].reset(seed=config.seed, options={"task_id": tasks[0]})
            after = _meminfo_mb("VmRSS", "/proc/self/status")
            per_env = None if before is None or after is None else after - before
            pool += [probe.replica() for _ in range(pool_size(want, per_env, _meminfo_mb("MemAvailable")) - 2)]
        for t in tasks:
            eps = run_goal_episodes(None, act, n, config.seed, pool=pool, options={"task_id": t}, progress=progress,
                                    desc=f"{method} task{t}")
            rows.append({"task": f"task{t}", "method": method, **goal_metrics(eps)})
            every += eps
    finally:
        for env in pool:
            env.close()
    keys = ("success_rate", "mean_final_distance", "mean_path_length", "mean_return")
    metrics: dict[str, Any] = {"method": method, "env_id": env_id, "n_episodes": len(every), "episodes_per_task": n,
                               "tasks": [r["task"] for r in rows]}
    metrics.update({k: float(np.mean([r[k] for r in rows])) for k in keys})
    metrics.update({f"{r['task']}_success_rate": r["success_rate"] for r in rows})
    metrics.update({**(extra or {}), "seed": config.seed, "per_task": rows})
    if plots is not None:
        save_episodes(every, metrics, plots, method.upper() if method.startswith("gcsl") else "Plan-Dist")
    if report is not None:
        write_report(report, {**metrics, "episodes": per_episode(every)})
    return {**metrics, "_episodes": every}
