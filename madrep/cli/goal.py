"""Goal reaching (thesis ch. 8): ``train-dynamics``, ``train-gcsl``, ``eval plan-dist | gcsl | shaping | compare``."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.algorithms.plan_dist import PlanDistConfig
from madrep.cli import app, eval_app
from madrep.cli._options import DATASET_HELP, OUT_HELP, OVERWRITE_HELP, QUIET_HELP, config_options, json_object, progress_bar
from madrep.eval.episodes import GoalEvalConfig
from madrep.eval.shaping import ShapingConfig
from madrep.train.dynamics import DynamicsConfig
from madrep.train.gcsl import GCSLConfig

ENV_HELP = ("Goal-reaching env id: madrep/GridWorld40-v0 (a goal per episode), MountainCarGoal-v0, CartPoleGoal-v0, "
            "AcrobotGoal-v0, PendulumGoal-v0 (fixed goal states of §8.2.1; MountainCar-v0 etc. are aliases), FetchReachXYZGoal-v0 (gripper position) and FetchReachGoal-v0 (full observation), a goal per episode.")
ENV_KWARGS_HELP = "JSON object of env keyword arguments. Default: none."


@app.command("train-dynamics")
@config_options(DynamicsConfig, defaults={"embedding": ...})
def train_dynamics_cmd(
    dataset: str = typer.Argument(..., help=DATASET_HELP),
    out: str = typer.Option(..., "--out", help=OUT_HELP),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    config: DynamicsConfig = None,
) -> None:
    """Learn rho(phi(s), a) ~ phi(s') (eqs. 8.4, 8.7); print 1-, 5- and 10-step latent prediction errors.

    Example: madrep train-dynamics data/grid40.hdf5 --embedding runs/emb --out runs/dyn
    """
    from madrep.data import load_dataset
    from madrep.train.dynamics import format_dynamics_summary, train_dynamics

    run = train_dynamics(load_dataset(dataset), out, config, overwrite=overwrite, progress=progress_bar(quiet))
    typer.echo(format_dynamics_summary(run.read_summary(), config.eval_horizons))
    typer.echo(f"wrote {out}")


@app.command("train-gcsl")
@config_options(GCSLConfig)
def train_gcsl_cmd(
    dataset: str = typer.Argument(..., help=DATASET_HELP),
    out: str = typer.Option(..., "--out", help=OUT_HELP),
    overwrite: bool = typer.Option(False, "--overwrite", help=OVERWRITE_HELP),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    config: GCSLConfig = None,
) -> None:
    """Offline GCSL with hindsight relabelling (eq. 2.39): maximise log pi(a_t | s_t, g = s_{t+k} [, h = k]).

    Example: madrep train-gcsl data/grid40.hdf5 --out runs/gcsl-tvp --tvp
    """
    from madrep.data import load_dataset
    from madrep.train.gcsl import format_gcsl_summary, train_gcsl

    run = train_gcsl(load_dataset(dataset), out, config, overwrite=overwrite, progress=progress_bar(quiet))
    typer.echo(format_gcsl_summary(run.read_summary()))
    typer.echo(f"wrote {out}")


@eval_app.command("plan-dist")
@config_options(PlanDistConfig, param="planner")
@config_options(GoalEvalConfig)
def plan_dist_cmd(
    embedding: str = typer.Option(..., "--embedding", help="MAD embedding run directory."),
    dynamics: str = typer.Option(..., "--dynamics", help="train-dynamics run trained on that embedding."),
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    env_kwargs: Optional[str] = typer.Option(None, "--env-kwargs", help=ENV_KWARGS_HELP),
    report: Optional[str] = typer.Option(None, "--report", help="Write the metrics (and per-episode figures) as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for trajectories.npz, episodes.json and trajectories.png. Default: none."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    planner: PlanDistConfig = None,
    config: GoalEvalConfig = None,
) -> None:
    """Plan-Dist (Algorithm 8.1): replan every step over N latent rollouts of length H; act on the best's first action.

    Example: madrep eval plan-dist --embedding runs/emb --dynamics runs/dyn --env madrep/GridWorld40-v0 --episodes 100
    """
    from madrep.eval.episodes import format_metrics
    from madrep.eval.plan_dist import evaluate_plan_dist

    m = evaluate_plan_dist(embedding, dynamics, env, planner, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"),
                           plots=plots, report=report, progress=progress_bar(quiet))
    m.pop("_episodes")
    typer.echo(format_metrics({"Plan-Dist": m}))


@eval_app.command("gcsl")
@config_options(GoalEvalConfig)
def gcsl_cmd(
    run: str = typer.Argument(..., help="train-gcsl run directory (GCSL or GCSL-TVP)."),
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    env_kwargs: Optional[str] = typer.Option(None, "--env-kwargs", help=ENV_KWARGS_HELP),
    report: Optional[str] = typer.Option(None, "--report", help="Write the metrics as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for trajectories and plots. Default: none."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    config: GoalEvalConfig = None,
) -> None:
    """Roll out a GCSL / GCSL-TVP policy greedily on goal episodes (same metrics as plan-dist)."""
    from madrep.eval.episodes import format_metrics
    from madrep.eval.gcsl import evaluate_gcsl

    m = evaluate_gcsl(run, env, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"), plots=plots, report=report,
                      progress=progress_bar(quiet))
    m.pop("_episodes")
    typer.echo(format_metrics({m["method"].upper(): m}))


@eval_app.command("shaping")
@config_options(ShapingConfig)
def shaping_cmd(
    embedding: str = typer.Option(..., "--embedding", help="MAD embedding run directory giving d(phi(s), phi(g))."),
    env: str = typer.Option(..., "--env", help="Goal task with a fixed goal state (MountainCarGoal-v0, CartPoleGoal-v0, AcrobotGoal-v0, PendulumGoal-v0)."),
    report: Optional[str] = typer.Option(None, "--report", help="Write final returns and curves as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for shaping_curves.png (mean ± std). Default: none."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    config: ShapingConfig = None,
) -> None:
    """DDQN-PR / DDPG-PR with F = -gamma d(phi(s'), phi(g)) + d(phi(s), phi(g)) (eq. 8.6) against DDQN / DDPG."""
    from madrep.eval.shaping import evaluate_shaping, format_shaping

    m = evaluate_shaping(embedding, env, config, plots=plots, report=report, progress=progress_bar(quiet))
    typer.echo(format_shaping(m))


@eval_app.command("compare")
@config_options(PlanDistConfig, param="planner")
@config_options(GoalEvalConfig)
def compare_cmd(
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="The training dataset (its mean return is a row). Default: none."),
    embedding: Optional[str] = typer.Option(None, "--embedding", help="Embedding run for Plan-Dist (with --dynamics). Default: none."),
    dynamics: Optional[str] = typer.Option(None, "--dynamics", help="Dynamics run for Plan-Dist. Default: none."),
    gcsl: Optional[str] = typer.Option(None, "--gcsl", help="GCSL run. Default: none."),
    gcsl_tvp: Optional[str] = typer.Option(None, "--gcsl-tvp", help="GCSL-TVP run. Default: none."),
    shaping: Optional[str] = typer.Option(None, "--shaping", help="JSON written by 'eval shaping --report' (DDQN(-PR)/DDPG(-PR) rows). Default: none."),
    report: Optional[str] = typer.Option(None, "--report", help="Write the table as flat JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for compare.png (Figs. 8.2/8.3 style). Default: none."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_HELP),
    planner: PlanDistConfig = None,
    config: GoalEvalConfig = None,
) -> None:
    """The chapter-8 table: one row per method on the same goal episodes, plus the dataset's own figures."""
    from madrep.eval.compare import evaluate_compare
    from madrep.eval.episodes import format_metrics

    rows = evaluate_compare(env, dataset=dataset, embedding=embedding, dynamics=dynamics, gcsl=gcsl, gcsl_tvp=gcsl_tvp,
                            shaping_report=shaping, planner=planner, run=config, plots=plots, report=report,
                            progress=progress_bar(quiet))
    typer.echo(format_metrics(rows))
