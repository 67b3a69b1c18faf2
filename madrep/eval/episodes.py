"""Goal-reaching episodes: the runner, the metrics and one evaluator for any policy.

``evaluate_policy(act, ...)`` is what ``eval plan-dist`` and ``eval gcsl`` share: run ``episodes``
goal episodes with ``act`` (batched over envs in lockstep), then report success rate, final true
distance to the goal (cell L1 on grids, Euclidean otherwise), path length and return.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Optional

import gymnasium as gym
import numpy as np

from madrep.config import check_config, device_option, option
from madrep.data.actions import ActionSpec
from madrep.envs.goal_env import is_grid, make_goal_env, max_episode_steps, reached, true_distance
from madrep.errors import BadInput
from madrep.runs import check_obs_shape, seed_everything, set_threads
from madrep.tables import format_table


@dataclass
class GoalEvalConfig:
    """Goal-reaching evaluation: ``episodes`` episodes, episode i reset with seed ``seed + i``."""

    episodes: Optional[int] = option(None, "Goal episodes; episode i is reset with seed SEED + i. Default 20; on OGBench "
                                     "pointmaze-* ids the episodes of each evaluation task, default 50 (OGBench's reference runs).", minimum=1)
    tasks: tuple[int, ...] = option((1, 2, 3, 4, 5), "OGBench pointmaze-* ids: the evaluation tasks to run (comma-separated, 1-5); "
                                    "each task is a row, and the mean over them is the success rate.")
    seed: int = option(0, "Seed: same seed, same result on CPU.")
    threads: int = option(1, "torch CPU threads (1: fastest for small MLPs).", minimum=1)
    device: str = device_option()


@dataclass
class Episode:
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    goal: np.ndarray
    success: bool
    final_distance: float
    path_length: int

    @property
    def ret(self) -> float:
        return float(self.rewards.sum())


# act(obs (B, ...), goal (B, ...), remaining steps (B,)) -> actions (B, ...)
Actor = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def run_goal_episodes(env_fn: Callable[[], gym.Env], act: Actor, episodes: int, seed: int, *, parallel: int = 16,
                      progress: bool = False, desc: str = "episodes") -> list[Episode]:
    """Run ``episodes`` goal-reaching episodes, ``parallel`` envs in lockstep so ``act`` sees batches.

    Episode i is reset with seed ``seed + i`` (its start and goal depend only on that), the goal is
    ``info["goal"]`` (an observation-shaped goal).
    """
    from tqdm import tqdm

    out: list[Episode] = []
    bar = tqdm(total=episodes, desc=desc, disable=not progress, leave=False)
    for first in range(0, episodes, parallel):
        ids = list(range(first, min(first + parallel, episodes)))
        envs = [env_fn() for _ in ids]
        limit = max_episode_steps(envs[0])
        obs, goals, traj, acts, rews, done, last = [], [], [], [], [], [], []
        for env, i in zip(envs, ids):
            o, info = env.reset(seed=seed + i)
            if "goal" not in info:
                raise BadInput(f"env {env.spec.id if env.spec else type(env).__name__}: no info['goal'] at reset (not a goal-reaching env)")
            obs.append(o); goals.append(np.asarray(info["goal"])); traj.append([o]); acts.append([]); rews.append([])
            done.append(False); last.append((False, info))
        t = 0
        while not all(done):
            alive = [j for j, d in enumerate(done) if not d]
            a = act(np.stack([obs[j] for j in alive]), np.stack([goals[j] for j in alive]), np.full(len(alive), limit - t))
            for j, aj in zip(alive, a):
                env_action = int(aj) if isinstance(envs[j].action_space, gym.spaces.Discrete) else np.asarray(aj, np.float32)
                o, r, term, trunc, info = envs[j].step(env_action)
                obs[j] = o
                traj[j].append(o); acts[j].append(aj); rews[j].append(r)
                last[j] = (term, info)
                if term or trunc:
                    done[j] = True
            t += 1
        for j, env in enumerate(envs):
            term, info = last[j]
            dist = true_distance(env, obs[j], info, goals[j])
            out.append(Episode(np.stack(traj[j]), np.asarray(acts[j]), np.asarray(rews[j], np.float64), goals[j],
                               reached(env, bool(term), info, dist), dist, len(acts[j])))
            env.close()
        bar.update(len(ids))
    bar.close()
    return out


def goal_metrics(episodes: list[Episode]) -> dict[str, float]:
    """Aggregated goal-reaching metrics (flat, snake_case)."""
    fd = np.array([e.final_distance for e in episodes])
    pl = np.array([e.path_length for e in episodes], dtype=np.float64)
    ret = np.array([e.ret for e in episodes])
    ok = np.array([e.success for e in episodes], dtype=np.float64)
    return {
        "n_episodes": len(episodes),
        "success_rate": float(ok.mean()),
        "mean_final_distance": float(fd.mean()), "std_final_distance": float(fd.std()),
        "mean_path_length": float(pl.mean()), "std_path_length": float(pl.std()),
        "mean_path_length_success": float(pl[ok > 0].mean()) if ok.any() else None,
        "mean_return": float(ret.mean()), "std_return": float(ret.std()),
    }


def per_episode(episodes: list[Episode]) -> list[dict[str, Any]]:
    return [{"episode": i, "success": e.success, "final_distance": e.final_distance, "path_length": e.path_length,
             "return": e.ret, "goal": np.asarray(e.goal).ravel().tolist()} for i, e in enumerate(episodes)]


def format_metrics(rows: dict[str, dict[str, float]]) -> str:
    """Aligned table, one row per method."""
    cols = [("method", None), ("episodes", "n_episodes"), ("success_rate", "success_rate"),
            ("final_distance", "mean_final_distance"), ("path_length", "mean_path_length"), ("return", "mean_return")]
    table = []
    for name, m in expand_tasks(rows).items():
        cells = [name]
        for _, key in cols[1:]:
            v = m.get(key)
            cells.append("-" if v is None or (isinstance(v, float) and np.isnan(v)) else (f"{v:d}" if isinstance(v, int) else f"{v:.3f}"))
        table.append(cells)
    return format_table(table, [c for c, _ in cols], rule=False)


def expand_tasks(rows: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """One row per OGBench task (``NAME task1`` ...) and the mean (``NAME mean``) where a row has ``per_task``."""
    out: dict[str, dict[str, Any]] = {}
    for name, m in rows.items():
        for t in m.get("per_task") or []:
            out[f"{name} {t['task']}"] = t
        out[f"{name} mean" if m.get("per_task") else name] = m
    return out


def save_episodes(episodes: list[Episode], metrics: dict[str, Any], out_dir: str | os.PathLike, title: str,
                  env: gym.Env | None = None) -> list[Path]:
    """Write trajectories (``trajectories.npz``, ``episodes.json``) and plots into ``out_dir``."""
    from madrep.atomic import atomic_path, write_json
    from madrep.eval.plots import pyplot, save_png

    plt = pyplot()

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lengths = np.array([len(e.observations) for e in episodes])
    with atomic_path(out / "trajectories.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, observations=np.concatenate([e.observations for e in episodes]).astype(np.float32),
                                obs_offsets=np.concatenate([[0], np.cumsum(lengths)]),
                                actions=np.concatenate([np.asarray(e.actions, np.float32).reshape(len(e.actions), -1) for e in episodes]),
                                goals=np.stack([np.asarray(e.goal, np.float32).ravel() for e in episodes]),
                                success=np.array([e.success for e in episodes]),
                                final_distance=np.array([e.final_distance for e in episodes]))
    write_json(out / "episodes.json", {"metrics": metrics, "episodes": per_episode(episodes)})
    paths = [out / "trajectories.npz", out / "episodes.json"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    obs_dim = episodes[0].observations.reshape(len(episodes[0].observations), -1).shape[1]
    ax = axes[0]
    if obs_dim >= 2:
        for e in episodes[:20]:
            o = e.observations.reshape(len(e.observations), -1)
            line, = ax.plot(o[:, 0], o[:, 1], lw=1, alpha=0.8)
            g = np.asarray(e.goal).ravel()
            ax.plot(g[0], g[1], marker="*", ms=10, color=line.get_color())
            ax.plot(o[0, 0], o[0, 1], marker="o", ms=4, color=line.get_color())
        ax.set_xlabel("obs[0]")
        ax.set_ylabel("obs[1]")
        if env is not None and is_grid(env):
            ax.invert_yaxis()
        ax.set_title(f"{title}: trajectories (o start, * goal)")
    ax = axes[1]
    ax.hist([e.final_distance for e in episodes], bins=20)
    ax.set_xlabel("final distance to goal")
    ax.set_ylabel("episodes")
    ax.set_title(f"success {metrics['success_rate']:.2f}, mean path {metrics['mean_path_length']:.1f}")
    fig.tight_layout()
    save_png(fig, out / "trajectories.png")
    paths.append(out / "trajectories.png")
    return paths


def evaluate_policy(act: Actor, env_id: str, run_dir: str | os.PathLike, obs_shape: tuple[int, ...], action_spec: ActionSpec,
                    config: GoalEvalConfig, *, method: str, env_kwargs: dict[str, Any] | None = None,
                    plots: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                    progress: bool = False, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Run ``act`` on ``config.episodes`` goal episodes of ``env_id``; return (and optionally write) the metrics.

    The env must fit the run ``run_dir`` (its observation shape and action space), else BadInput.
    """
    from madrep.atomic import write_report
    from madrep.envs.ogbench_maze import is_ogbench_maze

    if is_ogbench_maze(env_id):
        from madrep.eval.ogbench_tasks import evaluate_tasks

        return evaluate_tasks(act, env_id, run_dir, obs_shape, action_spec, config, method=method, plots=plots,
                              report=report, progress=progress, extra=extra)
    env_fn = lambda: make_goal_env(env_id, **(env_kwargs or {}))  # noqa: E731
    probe = env_fn()
    check_obs_shape(probe.observation_space.shape, obs_shape, f"--env {env_id}", str(run_dir))
    action_spec.check_env(probe.action_space, str(run_dir))
    episodes = run_goal_episodes(env_fn, act, config.episodes or 20, config.seed, progress=progress, desc=method)
    metrics = {"method": method, "env_id": env_id, **goal_metrics(episodes), **(extra or {}), "seed": config.seed}
    if plots is not None:
        save_episodes(episodes, metrics, plots, method.upper() if method.startswith("gcsl") else "Plan-Dist", probe)
    probe.close()
    if report is not None:
        write_report(report, {**metrics, "episodes": per_episode(episodes)})
    return {**metrics, "_episodes": episodes}


def start(config: GoalEvalConfig) -> None:
    """Check the evaluation options; set threads and seeds."""
    check_config(config)
    set_threads(config.threads)
    seed_everything(config.seed)
