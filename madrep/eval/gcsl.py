"""``madrep eval gcsl``: roll out a GCSL / GCSL-TVP policy on goal-reaching episodes (same metrics as plan-dist).

GCSL-TVP is given the remaining episode budget as its horizon h (clipped to the trained H), as in
Ghosh et al. (2020).
"""
from __future__ import annotations

import os
from typing import Any

from madrep.eval.episodes import GoalEvalConfig, evaluate_policy, start
from madrep.load import load_gcsl


def evaluate_gcsl(run_dir: str | os.PathLike, env_id: str, run: GoalEvalConfig | None = None, *,
                  env_kwargs: dict[str, Any] | None = None, plots: str | os.PathLike | None = None,
                  report: str | os.PathLike | None = None, progress: bool = False) -> dict[str, Any]:
    """Run a GCSL run's greedy policy for ``run.episodes`` goal episodes of ``env_id``; return the metrics."""
    run = run or GoalEvalConfig()
    start(run)
    policy = load_gcsl(run_dir, run.device)
    return evaluate_policy(policy.act, env_id, run_dir, policy.obs_shape, policy.action_spec, run,
                           method="gcsl-tvp" if policy.tvp else "gcsl", env_kwargs=env_kwargs, plots=plots, report=report,
                           progress=progress, run_config=policy.config)
