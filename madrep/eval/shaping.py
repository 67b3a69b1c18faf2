"""``madrep eval shaping``: potential-based reward shaping with a learned MAD (thesis §8.1.3, eqs. 8.5, 8.6).

DDQN-PR (discrete actions) / DDPG-PR (boxes) learn on r̄ = r + F(s, γ, s') with
F = −γ d(φ(s'), φ(g)) + d(φ(s), φ(g)), against DDQN / DDPG on r, over several seeds. The learning
curves (episode return against environment steps) are reported as mean ± std over seeds.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from madrep.config import check_config, device_option, force_option, option
from madrep.errors import BadInput
from madrep.tables import format_table


@dataclass
class ShapingConfig:
    """Reward shaping experiment: r̄(s, a, s') = r(s, a, s') + F(s, γ, s') (eq. 8.5),

        F(s, γ, s') = −γ d(φ(s'), φ(s_goal)) + d(φ(s), φ(s_goal))      (eq. 8.6)

    with γ the agent's discount, for ``seeds`` seeds of ``steps`` environment steps each.
    """

    seeds: int = option(3, "Seeds per method.", minimum=1)
    steps: int = option(20_000, "Environment steps per run (the thesis uses 200000).", minimum=1)
    seed: int = option(0, "First seed; runs use SEED .. SEED + seeds - 1.")
    scale: float = option(1.0, "Multiplier of F (1 = eq. 8.6).")
    window: int = option(10, "Episodes in the moving average of the curves.", minimum=1)
    threads: int = option(1, "torch CPU threads (1: fastest for small MLPs).", minimum=1)
    device: str = device_option()
    force: bool = force_option()


def shaping_reward(d_s: np.ndarray, d_next: np.ndarray, gamma: float) -> np.ndarray:
    """F(s, γ, s') = −γ d(φ(s'), φ(g)) + d(φ(s), φ(g)) (eq. 8.6), from the two distances to the goal."""
    return -gamma * np.asarray(d_next) + np.asarray(d_s)


def make_shaping(embedding: Any, goal: np.ndarray, gamma: float, scale: float = 1.0) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """The agents' hook ``shaping(obs, next_obs) -> F`` for a fixed goal observation (batched)."""
    goal = np.asarray(goal, dtype=np.float32)

    def shaping(obs: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs, dtype=np.float32)
        both = np.concatenate([obs, np.asarray(next_obs, dtype=np.float32)])
        d = np.asarray(embedding.distance(both, np.broadcast_to(goal, both.shape)), dtype=np.float64)
        return scale * shaping_reward(d[: len(obs)], d[len(obs):], gamma)

    return shaping


def _learn(env_id: str, shaped: bool, seed: int, steps: int, embedding: Any, scale: float) -> tuple[np.ndarray, np.ndarray]:
    """One agent's learning curve: (env steps at the end of each episode, episode return with the env reward)."""
    from madrep.agents.loop import learn_episodes
    from madrep.agents.presets import agent_config
    from madrep.envs.world import resolve_world

    env = resolve_world(env_id).goal_env()
    _, info = env.reset(seed=seed)
    goal = np.asarray(info.get("goal", getattr(env.unwrapped, "goal_observation", None)))
    if goal is None or goal.ndim == 0:
        raise BadInput(f"--env {env_id}: has no fixed goal state (info['goal']) to shape towards")
    obs_dim = int(np.prod(env.observation_space.shape))
    if isinstance(env.action_space, gym.spaces.Discrete):
        from madrep.agents.ddqn import DDQNAgent

        cfg = agent_config("ddqn", None, env_id)  # as `collect`: the env's tuned preset, observation scaling
        agent = DDQNAgent.create(seed, obs_dim, int(env.action_space.n), cfg,
                                 shaping=make_shaping(embedding, goal, cfg.gamma, scale) if shaped else None,
                                 obs_low=env.observation_space.low, obs_high=env.observation_space.high)
    else:
        from madrep.agents.ddpg import DDPGAgent

        cfg = agent_config("ddpg", None, env_id)
        agent = DDPGAgent.create(seed, obs_dim, env.action_space.low, env.action_space.high, cfg,
                                 shaping=make_shaping(embedding, goal, cfg.gamma, scale) if shaped else None)
    eps = learn_episodes(env, agent, n_episodes=10**9, seed=seed, max_steps=steps)
    ends = np.cumsum([len(ep["actions"]) for ep in eps])
    returns = np.array([float(ep["rewards"].sum()) for ep in eps])
    env.close()
    return ends, returns


def curve_on_grid(ends: np.ndarray, returns: np.ndarray, grid: np.ndarray, window: int) -> np.ndarray:
    """Moving average of the last ``window`` episode returns finished by each step of ``grid``."""
    csum = np.concatenate([[0.0], np.cumsum(returns)])
    k = np.searchsorted(ends, grid, side="right")  # episodes finished by each grid step
    lo = np.maximum(k - window, 0)
    out = np.full(len(grid), np.nan)
    ok = k > 0
    out[ok] = (csum[k[ok]] - csum[lo[ok]]) / (k[ok] - lo[ok])
    return out


def evaluate_shaping(embedding_run: str | os.PathLike, env_id: str, config: ShapingConfig | None = None, *,
                     plots: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                     progress: bool = False) -> dict[str, Any]:
    """DDQN(-PR) or DDPG(-PR) on ``env_id`` for every seed; curves, final returns and a summary table."""
    from tqdm import tqdm

    from madrep.atomic import write_report
    from madrep.envs.world import resolve_world
    from madrep.eval.env_rule import check_env
    from madrep.load import load_embedding
    from madrep.runs import set_threads

    cfg = config or ShapingConfig()
    check_config(cfg)
    set_threads(cfg.threads)
    embedding = load_embedding(embedding_run, cfg.device)
    probe = resolve_world(env_id).goal_env()
    check_env(embedding_run, embedding.config, env_id, probe.observation_space.shape, embedding.obs_shape, force=cfg.force)
    discrete = isinstance(probe.action_space, gym.spaces.Discrete)
    probe.close()
    base = "DDQN" if discrete else "DDPG"
    methods = {base: False, f"{base}-PR": True}
    grid = np.linspace(0, cfg.steps, 101)[1:]
    curves: dict[str, np.ndarray] = {}
    finals: dict[str, list[float]] = {}
    bar = tqdm(total=len(methods) * cfg.seeds, desc="shaping", disable=not progress, leave=False)
    for name, shaped in methods.items():
        rows = []
        finals[name] = []
        for s in range(cfg.seeds):
            ends, rets = _learn(env_id, shaped, cfg.seed + s, cfg.steps, embedding, cfg.scale)
            rows.append(curve_on_grid(ends, rets, grid, cfg.window))
            tail = rets[-max(1, len(rets) // 10):]
            finals[name].append(float(tail.mean()))
            bar.update(1)
        curves[name] = np.stack(rows)
    bar.close()
    metrics: dict[str, Any] = {"env_id": env_id, "seeds": cfg.seeds, "steps": cfg.steps}
    for name in methods:
        key = name.lower().replace("-", "_")
        metrics[f"{key}_final_return_mean"] = float(np.mean(finals[name]))
        metrics[f"{key}_final_return_std"] = float(np.std(finals[name]))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            metrics[f"{key}_auc_return"] = float(np.nanmean(curves[name]))
    if plots is not None:
        _plot(curves, grid, Path(plots), env_id, cfg)
    if report is not None:
        write_report(report, {**metrics, "curve_steps": grid.tolist(),
                            "curves": {k: [[None if np.isnan(x) else float(x) for x in row] for row in v]
                                       for k, v in curves.items()}})
    metrics["_finals"] = finals
    return metrics


def format_shaping(metrics: dict[str, Any]) -> str:
    """Aligned table: method, final return mean ± std over seeds, mean return over the run."""
    rows = []
    for name in metrics.get("_finals", {}):
        key = name.lower().replace("-", "_")
        rows.append((name, f"{metrics[f'{key}_final_return_mean']:.2f}", f"{metrics[f'{key}_final_return_std']:.2f}",
                     f"{metrics[f'{key}_auc_return']:.2f}"))
    return format_table(rows, ("method", "final_return", "std", "mean_over_run"), rule=False)


def _plot(curves: dict[str, np.ndarray], grid: np.ndarray, out: Path, env_id: str, cfg: ShapingConfig) -> None:
    from madrep.eval.plots import pyplot

    plt = pyplot()

    from madrep.eval.plots import save_png

    out.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    for name, c in curves.items():
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # grid points before any episode ended
            m, s = np.nanmean(c, axis=0), np.nanstd(c, axis=0)
        ax.plot(grid, m, label=name)
        ax.fill_between(grid, m - s, m + s, alpha=0.25)
    ax.set_xlabel("environment steps")
    ax.set_ylabel(f"episode return (moving average of {cfg.window})")
    ax.set_title(f"{env_id}: reward shaping, {cfg.seeds} seeds (mean ± std)")
    ax.legend()
    fig.tight_layout()
    save_png(fig, out / "shaping_curves.png")
