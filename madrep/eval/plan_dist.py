"""``madrep eval plan-dist``: Plan-Dist (thesis Algorithm 8.1) on goal-reaching episodes.

The planner is ``madrep.algorithms.plan_dist``; the episodes and metrics are ``madrep.eval.episodes``.
"""
from __future__ import annotations

import os
from typing import Any

from madrep.algorithms.configs import PlanDistConfig
from madrep.algorithms.plan_dist import load_planner
from madrep.config import check_config
from madrep.eval.episodes import GoalEvalConfig, evaluate_policy, start


def evaluate_plan_dist(embedding_run: str | os.PathLike, dynamics_run: str | os.PathLike, env_id: str,
                       config: PlanDistConfig | None = None, run: GoalEvalConfig | None = None, *,
                       env_kwargs: dict[str, Any] | None = None, plots: str | os.PathLike | None = None,
                       report: str | os.PathLike | None = None, progress: bool = False) -> dict[str, Any]:
    """Run Plan-Dist on ``env_id`` for ``run.episodes`` goal episodes; return (and optionally write) metrics."""
    cfg, run = config or PlanDistConfig(), run or GoalEvalConfig()
    check_config(cfg)
    start(run)
    planner = load_planner(embedding_run, dynamics_run, cfg, run.seed, device=run.device)
    return evaluate_policy(planner.act, env_id, dynamics_run, planner.dynamics.obs_shape, planner.dynamics.action_spec, run,
                           method="plan-dist", env_kwargs=env_kwargs, plots=plots, report=report, progress=progress,
                           extra=planner_figures(planner.config), run_config=planner.dynamics.config)


def planner_figures(cfg: PlanDistConfig) -> dict[str, Any]:
    """The planner settings a report records (``auto`` already decided)."""
    return {"n_sequences": cfg.n_sequences, "horizon": cfg.horizon,
            **({"waypoints": cfg.waypoints, "waypoint_radius": cfg.waypoint_radius} if cfg.waypoints else {})}
