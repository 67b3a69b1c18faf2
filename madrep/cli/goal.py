"""Goal reaching (thesis ch. 8): ``train-dynamics``, ``train-gcsl``, ``eval plan-dist | gcsl | shaping | compare``."""
from __future__ import annotations

import sys
from typing import Optional

import typer

from madrep.cli import app, eval_app
from madrep.cli._options import json_object

DATASET_HELP = "Dataset: a Minari id, a Minari dataset directory, a Minari-layout HDF5 file or an OGBench .npz file."
ENV_HELP = ("Goal-reaching env id: madrep/GridWorld40-v0 (a goal per episode), MountainCarGoal-v0, CartPoleGoal-v0, "
            "AcrobotGoal-v0, PendulumGoal-v0 (fixed goal states of §8.2.1; MountainCar-v0 etc. are aliases), FetchReachXYZGoal-v0 (gripper position) and FetchReachGoal-v0 (full observation), a goal per episode.")
SEED_OPT = "Seed (default 0): same seed, same result on CPU."
THREADS_OPT = "torch CPU threads (default 1: fastest for small MLPs)."
QUIET_OPT = "No progress bar (also off when stderr is not a terminal)."


def _progress(quiet: bool) -> bool:
    return not quiet and sys.stderr.isatty()


@app.command("train-dynamics")
def train_dynamics_cmd(
    dataset: str = typer.Argument(..., help=DATASET_HELP),
    embedding: str = typer.Option(..., "--embedding", help="MAD embedding run directory (train-embedding); phi stays frozen."),
    out: str = typer.Option(..., "--out", help="Run directory to write (config.json, metrics.csv, model.safetensors, summary.json)."),
    steps: int = typer.Option(10_000, "--steps", help="Gradient steps (default 10000, thesis §8.2.3)."),
    batch_size: int = typer.Option(512, "--batch-size", help="Transitions per step (default 512)."),
    lr: float = typer.Option(5e-4, "--lr", help="AdamW learning rate (default 5e-4)."),
    weight_decay: float = typer.Option(1e-2, "--weight-decay", help="AdamW weight decay (default 1e-2)."),
    hidden: int = typer.Option(64, "--hidden", help="Width of the residual MLP (default 64: planning cost grows with it; 128 gave no better Plan-Dist on GridWorld40)."),
    layers: int = typer.Option(2, "--layers", help="Hidden layers of the residual MLP (default 2)."),
    activation: str = typer.Option("relu", "--activation", help="Hidden activation, relu or silu (default relu: cheapest per planning step)."),
    holdout: float = typer.Option(0.1, "--holdout", help="Fraction of episodes held out for the prediction errors (default 0.1)."),
    seed: int = typer.Option(0, "--seed", help=SEED_OPT),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run in --out (default: refuse)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """Learn rho(phi(s), a) ~ phi(s') (eqs. 8.4, 8.7); print 1-, 5- and 10-step latent prediction errors.

    Example: madrep train-dynamics data/grid40.hdf5 --embedding runs/emb --out runs/dyn
    """
    from madrep.data import load_dataset
    from madrep.errors import BadInput
    from madrep.models.dynamics import ACTIVATIONS, DynamicsConfig
    from madrep.train.dynamics import train_dynamics

    if activation not in ACTIVATIONS:
        raise BadInput(f"--activation: expected one of {', '.join(ACTIVATIONS)}, got {activation!r}")
    cfg = DynamicsConfig(hidden=hidden, layers=layers, activation=activation, batch_size=batch_size, lr=lr, weight_decay=weight_decay,
                         steps=steps, holdout=holdout)
    train_dynamics(load_dataset(dataset), embedding, out, cfg, seed=seed, threads=threads, overwrite=overwrite,
                   progress=_progress(quiet), log=typer.echo)
    typer.echo(f"wrote {out}")


@app.command("train-gcsl")
def train_gcsl_cmd(
    dataset: str = typer.Argument(..., help=DATASET_HELP),
    out: str = typer.Option(..., "--out", help="Run directory to write."),
    horizon: Optional[int] = typer.Option(None, "--horizon", help="Largest relabelling offset k (and TVP horizon H). Default: the longest episode."),
    tvp: bool = typer.Option(False, "--tvp", help="GCSL-TVP: condition on the remaining horizon h (default: plain GCSL)."),
    steps: int = typer.Option(10_000, "--steps", help="Gradient steps (default 10000)."),
    batch_size: int = typer.Option(512, "--batch-size", help="Relabelled samples per step (default 512)."),
    lr: float = typer.Option(5e-4, "--lr", help="AdamW learning rate (default 5e-4)."),
    hidden: str = typer.Option("256,256", "--hidden", help="Hidden layer widths, comma-separated (default 256,256)."),
    continuous_loss: str = typer.Option("mse", "--continuous-loss", help="Box actions: mse (default) or gaussian (NLL with learned sigma)."),
    holdout: float = typer.Option(0.1, "--holdout", help="Fraction of episodes held out for the validation loss (default 0.1)."),
    seed: int = typer.Option(0, "--seed", help=SEED_OPT),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run in --out (default: refuse)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """Offline GCSL with hindsight relabelling (eq. 2.39): maximise log pi(a_t | s_t, g = s_{t+k} [, h = k]).

    Example: madrep train-gcsl data/grid40.hdf5 --out runs/gcsl-tvp --tvp
    """
    from madrep.data import load_dataset
    from madrep.errors import BadInput
    from madrep.models.policy import GCSLConfig
    from madrep.train.gcsl import train_gcsl

    try:
        widths = tuple(int(h) for h in hidden.split(",") if h.strip())
    except ValueError:
        raise BadInput(f"--hidden: expected comma-separated integers, got {hidden!r}") from None
    cfg = GCSLConfig(hidden=widths, batch_size=batch_size, lr=lr, steps=steps, horizon=horizon, tvp=tvp,
                     continuous_loss=continuous_loss, holdout=holdout)
    train_gcsl(load_dataset(dataset), out, cfg, seed=seed, threads=threads, overwrite=overwrite,
               progress=_progress(quiet), log=typer.echo)
    typer.echo(f"wrote {out}")


@eval_app.command("plan-dist")
def plan_dist_cmd(
    embedding: str = typer.Option(..., "--embedding", help="MAD embedding run directory."),
    dynamics: str = typer.Option(..., "--dynamics", help="train-dynamics run trained on that embedding."),
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    episodes: int = typer.Option(20, "--episodes", help="Goal episodes (default 20); episode i is reset with seed SEED + i."),
    n_sequences: int = typer.Option(1024, "--n-sequences", help="N sampled action sequences per step (default 1024)."),
    horizon: int = typer.Option(10, "--horizon", help="H, length of each sequence (default 10)."),
    bins: int = typer.Option(5, "--bins", help="Box actions: bins per dimension (default 5)."),
    env_kwargs: Optional[str] = typer.Option(None, "--env-kwargs", help="JSON object of env keyword arguments. Default: none."),
    report: Optional[str] = typer.Option(None, "--report", help="Write the metrics (and per-episode figures) as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for trajectories.npz, episodes.json and trajectories.png. Default: none."),
    seed: int = typer.Option(0, "--seed", help=SEED_OPT),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """Plan-Dist (Algorithm 8.1): replan every step over N latent rollouts of length H; act on the best's first action.

    Example: madrep eval plan-dist --embedding runs/emb --dynamics runs/dyn --env madrep/GridWorld40-v0 --episodes 100
    """
    from madrep.eval.plan_dist import PlanDistConfig, evaluate_plan_dist, format_metrics

    m = evaluate_plan_dist(embedding, dynamics, env, PlanDistConfig(n_sequences, horizon, bins, episodes, seed),
                           env_kwargs=json_object(env_kwargs, "--env-kwargs"), plots=plots, report=report,
                           threads=threads, progress=_progress(quiet))
    m.pop("_episodes")
    typer.echo(format_metrics({"Plan-Dist": m}))


@eval_app.command("gcsl")
def gcsl_cmd(
    run: str = typer.Argument(..., help="train-gcsl run directory (GCSL or GCSL-TVP)."),
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    episodes: int = typer.Option(20, "--episodes", help="Goal episodes (default 20); episode i is reset with seed SEED + i."),
    env_kwargs: Optional[str] = typer.Option(None, "--env-kwargs", help="JSON object of env keyword arguments. Default: none."),
    report: Optional[str] = typer.Option(None, "--report", help="Write the metrics as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for trajectories and plots. Default: none."),
    seed: int = typer.Option(0, "--seed", help=SEED_OPT),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """Roll out a GCSL / GCSL-TVP policy greedily on goal episodes (same metrics as plan-dist)."""
    from madrep.eval.gcsl import evaluate_gcsl
    from madrep.eval.plan_dist import format_metrics

    m = evaluate_gcsl(run, env, episodes=episodes, seed=seed, env_kwargs=json_object(env_kwargs, "--env-kwargs"),
                      plots=plots, report=report, threads=threads, progress=_progress(quiet))
    m.pop("_episodes")
    typer.echo(format_metrics({m["method"].upper(): m}))


@eval_app.command("shaping")
def shaping_cmd(
    embedding: str = typer.Option(..., "--embedding", help="MAD embedding run directory giving d(phi(s), phi(g))."),
    env: str = typer.Option(..., "--env", help="Goal task with a fixed goal state (MountainCarGoal-v0, CartPoleGoal-v0, AcrobotGoal-v0, PendulumGoal-v0)."),
    seeds: int = typer.Option(3, "--seeds", help="Seeds per method (default 3)."),
    steps: int = typer.Option(20_000, "--steps", help="Environment steps per run (default 20000; the thesis uses 200000)."),
    scale: float = typer.Option(1.0, "--scale", help="Multiplier of F (default 1 = eq. 8.6)."),
    window: int = typer.Option(10, "--window", help="Episodes in the moving average of the curves (default 10)."),
    report: Optional[str] = typer.Option(None, "--report", help="Write final returns and curves as JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for shaping_curves.png (mean ± std). Default: none."),
    seed: int = typer.Option(0, "--seed", help="First seed (default 0); runs use SEED .. SEED + seeds - 1."),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """DDQN-PR / DDPG-PR with F = -gamma d(phi(s'), phi(g)) + d(phi(s), phi(g)) (eq. 8.6) against DDQN / DDPG."""
    from madrep.eval.shaping import ShapingConfig, evaluate_shaping, format_shaping

    m = evaluate_shaping(embedding, env, ShapingConfig(seeds, steps, seed, scale, window), plots=plots, report=report,
                         threads=threads, progress=_progress(quiet))
    typer.echo(format_shaping(m))


@eval_app.command("compare")
def compare_cmd(
    env: str = typer.Option(..., "--env", help=ENV_HELP),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="The training dataset (its mean return is a row). Default: none."),
    embedding: Optional[str] = typer.Option(None, "--embedding", help="Embedding run for Plan-Dist (with --dynamics). Default: none."),
    dynamics: Optional[str] = typer.Option(None, "--dynamics", help="Dynamics run for Plan-Dist. Default: none."),
    gcsl: Optional[str] = typer.Option(None, "--gcsl", help="GCSL run. Default: none."),
    gcsl_tvp: Optional[str] = typer.Option(None, "--gcsl-tvp", help="GCSL-TVP run. Default: none."),
    shaping: Optional[str] = typer.Option(None, "--shaping", help="JSON written by 'eval shaping --report' (DDQN(-PR)/DDPG(-PR) rows). Default: none."),
    episodes: int = typer.Option(20, "--episodes", help="Goal episodes per method, the same for all (default 20)."),
    n_sequences: int = typer.Option(1024, "--n-sequences", help="Plan-Dist N (default 1024)."),
    horizon: int = typer.Option(10, "--horizon", help="Plan-Dist H (default 10)."),
    bins: int = typer.Option(5, "--bins", help="Plan-Dist bins per box-action dimension (default 5)."),
    report: Optional[str] = typer.Option(None, "--report", help="Write the table as flat JSON here. Default: none."),
    plots: Optional[str] = typer.Option(None, "--plots", help="Directory for compare.png (Figs. 8.2/8.3 style). Default: none."),
    seed: int = typer.Option(0, "--seed", help=SEED_OPT),
    threads: int = typer.Option(1, "--threads", help=THREADS_OPT),
    quiet: bool = typer.Option(False, "--quiet", "-q", help=QUIET_OPT),
) -> None:
    """The chapter-8 table: one row per method on the same goal episodes, plus the dataset's own figures."""
    from madrep.eval.compare import evaluate_compare, format_compare

    rows = evaluate_compare(env, dataset=dataset, embedding=embedding, dynamics=dynamics, gcsl=gcsl, gcsl_tvp=gcsl_tvp,
                            shaping_report=shaping, episodes=episodes, seed=seed, n_sequences=n_sequences, horizon=horizon,
                            bins=bins, plots=plots, report=report, threads=threads, progress=_progress(quiet))
    typer.echo(format_compare(rows))
