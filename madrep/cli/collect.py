"""``madrep collect``: roll out random / DDQN / DDPG policies into a trajectory dataset."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import app
from madrep.agents.presets import AgentOptions
from madrep.cli._options import EnvKwargs, Quiet, config_options, json_object


@app.command("collect")
@config_options(AgentOptions, param="agent")
def collect_cmd(
    env: str = typer.Option(..., "--env", help="Environment id: a madrep env (madrep/NineRooms0-v0, madrep/MountainCarGoal-v0, ...; see `madrep envs`) or any gymnasium id (CartPole-v0, Pendulum-v1, ...)."),
    policy: str = typer.Option("random", "--policy", help="random: uniform actions; ddqn: Double DQN + prioritized replay (discrete actions); ddpg: DDPG (continuous actions). ddqn/ddpg record every episode they play while learning. navigate: point mazes (PointMaze_Medium-v3, PointMaze_Large-v3, or --env-kwargs '{\"maze_map\": [[1,1,...],...]}'): a noisy waypoint controller (random goal cell, BFS route over cells, PD steering to the next cell centre, Gaussian action noise 0.5), observations (x, y), --max-steps steps per episode (default 200); random on a point maze: uniform actions, same layout. random-start: MountainCar-v0 from uniform (position, velocity) starts with random actions."),
    episodes: int = typer.Option(..., "--episodes", help="Number of episodes to record (>= 1)."),
    out: str = typer.Option(..., "--out", help="Destination: a Minari dataset id (madrep/cartpole-ddqn-v0, stored under $MINARI_DATASETS_PATH), a directory (minari) or a file path (hdf5)."),
    seed: int = typer.Option(0, "--seed", help="Seed of the env resets, the actions and the agent's networks; same seed, same dataset."),
    format: Optional[str] = typer.Option(None, "--format", help="Dataset format: minari | hdf5 (Minari episode layout in one file) | npz (OGBench layout). Default: from --out's suffix (.hdf5 / .h5: hdf5, .npz: npz), else minari."),
    env_kwargs: EnvKwargs = None,
    max_steps: Optional[int] = typer.Option(None, "--max-steps", help="Episode length limit (grid worlds' max_steps, the TimeLimit of other envs). Default: the env's own."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing dataset at --out (default: refuse)."),
    quiet: Quiet = False,
    n_envs: int = typer.Option(16, "--n-envs", help="Random policy on non-grid envs: env copies stepped together as a vector env (part of what --seed reproduces)."),
    agent_config: Optional[str] = typer.Option(None, "--agent-config", help="JSON object of any other agent config fields (see DDQNConfig / DDPGConfig), e.g. '{\"target_update_interval\": 500}'."),
    threads: int = typer.Option(1, "--threads", help="torch CPU threads for DDQN/DDPG (default 1)."),
    warmup_episodes: int = typer.Option(0, "--warmup-episodes", help="DDQN/DDPG: learn for this many episodes before recording starts; the recorded episodes are still played while learning (default 0: record from the first episode)."),
    agent: AgentOptions = None,
) -> None:
    """Collect a trajectory dataset by running a policy on an environment.

    Example (thesis Table 8.1): madrep collect --env MountainCar-v0 --policy ddqn --episodes 100 --out madrep/mountaincar-ddqn-v0
    """
    from madrep.collect import collect, format_collect_summary

    from dataclasses import asdict

    from madrep.config import check_config

    check_config(agent)
    options = {**asdict(agent), **json_object(agent_config, "--agent-config")}
    result = collect(env, policy, episodes, out, seed=seed, format=format, env_kwargs=json_object(env_kwargs, "--env-kwargs"),
                     max_steps=max_steps, overwrite=overwrite, progress=not quiet, n_envs=n_envs, agent_options=options, threads=threads,
                     warmup_episodes=warmup_episodes)
    typer.echo(format_collect_summary(result.summary))
