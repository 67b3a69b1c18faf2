"""Hierarchical agents (thesis ch. 6, 7): ``train-partition``, ``train-agent``, ``eval agents``."""
from __future__ import annotations

import dataclasses
from typing import List, Optional

import typer

from madrep.agents.configs import AgentConfig, applies, help_panel
from madrep.cli import app, eval_app
from madrep.cli._options import EnvKwargs, NoProgress, Out, Overwrite, Quiet, Report, Resume, check_plots, config_options, json_object, trainer_command
from madrep.config import flag_of
from madrep.errors import BadInput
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
    ctx: typer.Context,
    env: str = typer.Option(..., "--env", help="A grid world, e.g. NineRooms3-v0, KeyDoor-v0, EmptyGridWorld-v0, KeyDoorGridWorld-v0, KeyDoorTreasure1-v0, or madrep/MontezumaRoom1-v0 (any env whose steps report info['state']).", show_default=False),
    out: Out = ...,
    env_kwargs: EnvKwargs = None,
    overwrite: Overwrite = False,
    resume: Resume = False,
    quiet: NoProgress = False,
    config: AgentConfig = None,
) -> None:
    """Train an online agent (hrl, hrl-transfer, skill-smdp, ddqn-per, q, sil, sil-exp, invariant-hrl); write curve.csv, option_graph.json, summary.json.

    The options are grouped by the agents they apply to; an option given for another agent is refused.
    Example: madrep train-agent --agent hrl --env NineRooms3-v0 --partition runs/comp9 --steps 100000 --seed 0 --out runs/hrl3-s0;
    ch. 5: madrep train-agent --agent invariant-hrl --env KeyDoorTreasure1-v0 --env-kwargs '{"sparse": true}' --cell 6 --out runs/inv1;
    the thesis' settings: madrep train-agent --agent ddqn-per --preset thesis --env NineRooms2-v0 --out runs/ddqn2.
    Ctrl-C (SIGINT) or SIGTERM checkpoints at the end of the episode in progress and stops; the same command with
    --resume continues bit-identically (a checkpoint is also written every --checkpoint-every seconds).
    """
    from madrep.agents.presets import preset_config
    from madrep.train.agent import train_agent
    from madrep.tables import format_table

    given = given_fields(ctx, AgentConfig)
    for name in given:
        if not applies(name, config.agent):
            agents = AgentConfig.__dataclass_fields__[name].metadata["agents"]
            raise BadInput(f"{flag_of(AgentConfig.__dataclass_fields__[name])} does not apply to --agent {config.agent} "
                           f"(it is an option of {', '.join(agents)})")
    if config.preset != "none":
        config = preset_config(config.preset, env, **{name: getattr(config, name) for name in ("agent", *given)})
    run = train_agent(env, out, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"), overwrite=overwrite, resume=resume)
    typer.echo(format_table([(k, v) for k, v in run.read_summary().items()], align="ll"))
    typer.echo(f"wrote {out}")


def given_fields(ctx: typer.Context, cls: type) -> list[str]:
    """The fields of ``cls`` whose option, or a deprecated spelling of it (a parameter ``FIELD__...``), is on the command line."""
    given = {name.split("__")[0] for name in ctx.params if getattr(ctx.get_parameter_source(name), "name", None) == "COMMANDLINE"}
    return [f.name for f in dataclasses.fields(cls) if f.name in given]


for _p in train_agent_cmd.__signature__.parameters.values():  # the --help panel of each option: the agents it applies to
    if _p.name in AgentConfig.__dataclass_fields__:
        _p.default.rich_help_panel = help_panel(AgentConfig.__dataclass_fields__[_p.name].metadata["agents"])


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
