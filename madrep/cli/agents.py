"""Hierarchical agents (thesis ch. 6, 7): ``train-partition``, ``train-agent``, ``eval agents``."""
from __future__ import annotations

from typing import List, Optional

import typer

from madrep.agents.configs import AgentConfig
from madrep.cli import app, eval_app
from madrep.cli._options import EnvKwargs, NoProgress, Out, Overwrite, Quiet, Report, check_plots, config_options, json_object, trainer_command
from madrep.eval.agents import AgentEvalConfig
from madrep.train.configs import PartitionConfig

trainer_command(app, "train-partition", PartitionConfig, "madrep.train.partition:train_partition", "madrep.train.partition:format_partition_summary",
                """Place MAD centroids (Algorithm 7.1) over a dataset with a learned embedding; save the partition g(s, C) (eq. 7.13) as a run.

    Example: madrep train-partition walks.hdf5 --embedding runs/emb --distance-threshold 4 --out runs/part;
    madrep.load_partition(run) gives g(obs) -> region for this run and for train-compression runs.
    """, defaults={"embedding": ...})


@app.command("train-agent")
@config_options(AgentConfig)
def train_agent_cmd(
    env: str = typer.Option(..., "--env", help="A grid world, e.g. NineRooms3-v0, KeyDoor-v0, EmptyGridWorld-v0, KeyDoorGridWorld-v0, KeyDoorTreasure1-v0, or madrep/MontezumaRoom1-v0 (any env whose steps report info['state']).", show_default=False),
    out: Out = ...,
    env_kwargs: EnvKwargs = None,
    overwrite: Overwrite = False,
    quiet: NoProgress = False,
    config: AgentConfig = None,
) -> None:
    """Train an online agent (hrl, hrl-transfer, skill-smdp, ddqn-per, q, sil, sil-exp, invariant-hrl); write curve.csv, option_graph.json, summary.json.

    Example: madrep train-agent --agent hrl --env NineRooms3-v0 --partition runs/comp9 --steps 100000 --seed 0 --out runs/hrl3-s0;
    ch. 5: madrep train-agent --agent invariant-hrl --env KeyDoorTreasure1-v0 --env-kwargs '{"sparse": true}' --cell 6 --out runs/inv1
    """
    from madrep.train.agent import train_agent
    from madrep.tables import format_table

    run = train_agent(env, out, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"), overwrite=overwrite)
    typer.echo(format_table([(k, v) for k, v in run.read_summary().items()], align="ll"))
    typer.echo(f"wrote {out}")


@eval_app.command("agents")
@config_options(AgentEvalConfig)
def eval_agents_cmd(
    runs: List[str] = typer.Argument(..., help="train-agent runs (several seeds, one or more agents).", show_default=False),
    report: Report = None,
    plots: Optional[str] = typer.Option(None, "--plots", callback=check_plots, help="Directory for curves.png (running mean ± std over seeds; Figs 6.5, 6.6, 7.4, 7.5). Default: none."),
    quiet: NoProgress = False,
    config: AgentEvalConfig = None,
) -> None:
    """Aggregate agent runs over seeds: steps to the threshold, seeds and episodes that reached it at all, final return,
    path lengths, and (invariant-hrl) the success share of the region options (flat report for one agent)."""
    from madrep.atomic import write_report
    from madrep.eval.agents import evaluate_agents, format_agents

    result = evaluate_agents(runs, config, plot_dir=plots)
    typer.echo(format_agents(result))
    if report is not None:
        write_report(report, result)
