"""``madrep collect``: roll out random / DDQN / DDPG policies into a trajectory dataset."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import app
from madrep.collect.core import CollectConfig
from madrep.agents.presets import AgentOptions
from madrep.cli._options import EnvKwargs, Quiet, config_options, json_object


@app.command("collect")
@config_options(CollectConfig)
@config_options(AgentOptions, param="agent")
def collect_cmd(
    env: str = typer.Option(..., "--env", help="Environment id: a madrep env (madrep/NineRooms0-v0, madrep/MountainCarGoal-v0, ...; see `madrep envs`) or any gymnasium id (CartPole-v0, Pendulum-v1, ...)."),
    out: str = typer.Option(..., "--out", help="Destination: a Minari dataset id (madrep/cartpole-ddqn-v0, stored under $MINARI_DATASETS_PATH), a directory (minari) or a file path (hdf5)."),
    env_kwargs: EnvKwargs = None,
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing dataset at --out (default: refuse)."),
    resume: bool = typer.Option(False, "--resume", help="Continue a stopped ddqn / ddpg / scripted collection to --out from its checkpoint (.NAME.partial beside it; same options required)."),
    quiet: Quiet = False,
    agent_config: Optional[str] = typer.Option(None, "--agent-config", help="JSON object of any other agent config fields (see DDQNConfig / DDPGConfig), e.g. '{\"target_update_interval\": 500}'."),
    agent: AgentOptions = None,
    config: CollectConfig = None,
) -> None:
    """Collect a trajectory dataset by running a policy on an environment.

    Example (thesis Table 8.1): madrep collect --env MountainCar-v0 --policy ddqn --episodes 100 --out madrep/mountaincar-ddqn-v0
    """
    from madrep.collect import collect, format_collect_summary

    from dataclasses import asdict

    from madrep.config import check_config

    check_config(agent)
    options = {**asdict(agent), **json_object(agent_config, "--agent-config")}
    result = collect(env, out, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"), overwrite=overwrite,
                     progress=not quiet, agent_options=options, resume=resume)
    typer.echo(format_collect_summary(result.summary))
