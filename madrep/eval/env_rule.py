"""The one rule for evaluating a run on an environment: every evaluator that takes a run and an ``--env``
(``eval mad``, ``bottleneck``, ``partition``, ``plan-dist``, ``gcsl``, ``compare``, ``shaping``) calls :func:`check_env`.

A run records the environment it was made on (its dataset's ``env_id``; an agent run's own ``env_id``).
Given another ``--env`` the evaluator refuses with one line unless ``--force``; the observation shapes
must match in every case.
"""
from __future__ import annotations

from typing import Any

from madrep.envs.goal_env import base_task
from madrep.errors import RunDirError
from madrep.runs import check_obs_shape


def made_on(config: dict[str, Any]) -> str | None:
    """The environment a run was made on: an agent run's ``env_id``, else its dataset's (None when unrecorded)."""
    if isinstance(config.get("env_id"), str):
        return config["env_id"]
    return (config.get("dataset") or {}).get("env_id")


def check_env(run: Any, config: dict[str, Any], env_id: str, got: Any | None, expected: Any, *, force: bool = False) -> None:
    """Whether the run ``run`` (its ``config.json`` record ``config``) may be evaluated on ``--env env_id``.

    A run made on another environment (a different task once namespace and goal wrapper are stripped,
    :func:`madrep.envs.goal_env.base_task`) is refused unless ``force``; a run that does not record its
    environment is taken as made on any. The env's observations (shape ``got``; None: checked where they are
    embedded) must fit the run's (``expected``) in every case, ``force`` or not. RunDirError (one line, exit 2) otherwise.
    """
    if got is not None:  # first: no --force helps here
        check_obs_shape(got, expected, f"--env {env_id}", str(run))
    trained = made_on(config)
    if trained and base_task(trained) != base_task(env_id) and not force:
        raise RunDirError(f"{run}: made on {trained}, not on --env {env_id}; pass --force to evaluate it there anyway")
