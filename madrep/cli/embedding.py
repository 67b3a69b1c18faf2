"""``madrep train-embedding``: learn a Minimum Action Distance embedding from a trajectory dataset."""
from __future__ import annotations

import json
from typing import Optional

import typer

from madrep.cli import app
from madrep.cli._options import json_object


@app.command("train-embedding")
def train_embedding_cmd(
    dataset: str = typer.Argument(..., help="Dataset: a Minari id, a Minari dataset directory, a Minari-layout HDF5 file or an OGBench .npz file."),
    out: str = typer.Option(..., "--out", help="Run directory to write (config.json, metrics.csv, model.safetensors, summary.json)."),
    objective: str = typer.Option("auto", "--objective", help="auto (default): 'graph' (regression to shortest paths over the dataset's observed transitions) when observations repeat or noisy observations form separable groups and cover at least 90 % of the (state, action) pairs; on continuous states (nothing repeats, <= 8 coordinates) 'stitch' when its stitching graph links the trajectories (largest strongly connected component >= 50 % of the observations); else 'thesis-ch8' with raw inputs. Also: graph | stitch (regression to shortest paths on a directed graph that links trajectories of continuous states: voxel nodes, trajectory edges and stitching edges s_i -> s_{j+1} for s_i near s_j, costs = move lengths in steps) | qrl (quasimetric RL, Lagrangian) | thesis-ch8 (eqs. 8.2, 8.3 + PER) | thesis-ch7 (eqs. 7.9, 7.10) | thesis-ch7-wide (eqs. 7.11, 7.12, asymmetric Wide Norm)."),
    head: str = typer.Option("", "--head", help="Distance head: maxmean (asymmetric max-mean quasimetric) | l1 | l2 (symmetric norms) | widenorm (asymmetric Wide Norm) | widenorm-sym. Default: maxmean; l1 for thesis-ch8 / thesis-ch7; thesis-ch7-wide always uses widenorm.", show_default=False),
    dim: int = typer.Option(64, "--dim", help="Embedding dimension (default 64, thesis §8.2.2)."),
    hidden: int = typer.Option(128, "--hidden", help="Width of the MLP's hidden layers (default 128)."),
    layers: int = typer.Option(2, "--layers", help="Number of hidden layers of the MLP (default 2)."),
    bins: int = typer.Option(-1, "--bins", help="Radial-basis input bins per coordinate (-1: 32 for <= 4-D observations, 8 up to 16-D, none above; 0: raw inputs only)."),
    steps: int = typer.Option(3000, "--steps", help="Gradient steps (default 3000)."),
    batch: int = typer.Option(512, "--batch", help="Pairs per gradient step (default 512, thesis §8.2.2)."),
    lr: float = typer.Option(0.0, "--lr", help="AdamW learning rate, cosine-decayed to 5 % (default 0: 3e-3 for graph / qrl, 5e-4 for the thesis objectives as in §8.2.2).", show_default=False),
    weight_decay: float = typer.Option(1e-4, "--weight-decay", help="AdamW weight decay (default 1e-4)."),
    gamma: float = typer.Option(0.95, "--gamma", help="thesis-ch7 objectives: weight gamma^d_TD of eq. 7.9 (default 0.95)."),
    seed: int = typer.Option(0, "--seed", help="Seed of initialisation and pair sampling; same seed, same weights (default 0)."),
    threads: int = typer.Option(1, "--threads", help="torch CPU threads (default 1: fastest for small MLPs)."),
    eval_env: Optional[str] = typer.Option(None, "--eval-env", help="Env id with exact MAD (e.g. madrep/NineRooms0-v0; also the continuous truths of `madrep eval mad` that have cells: PointMaze_Medium-v3, madrep/ContinuousOneWayMaze-v0, a maze_map in --eval-env-kwargs): log pearson, spearman, ratio_cv, mse to metrics.csv during training. Default: none."),
    eval_env_kwargs: Optional[str] = typer.Option(None, "--eval-env-kwargs", help="JSON object of keyword arguments for --eval-env, e.g. '{\"random_start\": true}'. Default: the dataset's env_kwargs when --eval-env is its env, else none."),
    eval_every: int = typer.Option(250, "--eval-every", help="Steps between metric rows in metrics.csv (default 250)."),
    checkpoint_every: int = typer.Option(1000, "--checkpoint-every", help="Steps between resumable checkpoints (default 1000)."),
    resume: bool = typer.Option(False, "--resume", help="Continue an unfinished run in --out from its checkpoint (same options required)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing run in --out (default: refuse)."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress bar (also off when stderr is not a terminal)."),
) -> None:
    """Learn phi so that d(phi(s), phi(g)) approximates the Minimum Action Distance from s to g.

    Example: madrep train-embedding madrep/ninerooms-random-v0 --out runs/emb --eval-env madrep/NineRooms0-v0
    """
    from madrep.data import load_dataset
    from madrep.eval.mad import format_table
    from madrep.train import EmbeddingConfig, train_embedding

    ds = load_dataset(dataset)
    kwargs = json_object(eval_env_kwargs, "--eval-env-kwargs")
    if eval_env is not None and eval_env_kwargs is None:
        kwargs = default_eval_kwargs(ds, eval_env)
    cfg = EmbeddingConfig(objective=objective, head=head, dim=dim, hidden=hidden, layers=layers, bins=bins, steps=steps,
                          batch=batch, lr=lr, weight_decay=weight_decay, gamma=gamma, seed=seed, threads=threads,
                          eval_every=eval_every, checkpoint_every=checkpoint_every, eval_env=eval_env, eval_env_kwargs=kwargs)
    run = train_embedding(ds, out, cfg, resume=resume, overwrite=overwrite, progress=not quiet)
    summary = json.loads((run / "summary.json").read_text())
    typer.echo(format_table([(k, v) for k, v in summary.items() if k != "weights_sha256"], header=("train-embedding", str(run))))


def default_eval_kwargs(ds, eval_env: str) -> dict:
    """The dataset's env kwargs (minus jitter: exact MAD is on noise-free states) when it came from ``eval_env``."""
    env_id = ds.metadata.get("env_id")
    if env_id and env_id.split("/")[-1] == eval_env.split("/")[-1]:
        kw = dict(ds.metadata.get("env_kwargs") or {})
        kw.pop("jitter", None)
        kw.pop("render_mode", None)
        return kw
    return {}
