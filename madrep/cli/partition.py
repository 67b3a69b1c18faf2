"""``madrep train-compression``, ``madrep eval partition | bottleneck | compression-curve``."""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from madrep.cli import app, eval_app
from madrep.cli._options import Device, EnvKwargs, NoProgress, Quiet, Report, config_options, deprecated_flags, json_object, progress_bar, trainer_command, check_plots
from madrep.config import FORCE_HELP
from madrep.errors import BadInput
from madrep.runs import check_obs_shape
from madrep.eval.bottleneck import BottleneckConfig
from madrep import experiments as curve
from madrep.train.configs import CompressionConfig

trainer_command(app, "train-compression", CompressionConfig, "madrep.train.compression:train_compression",
                "madrep.train.compression:format_compression_summary",
                """Learn a compression function f_psi(z|s) with loss 6.1; g(s) = argmax_z f_psi(z|s) partitions the states.

    Example: madrep train-compression walks.hdf5 --regions 9 --out runs/comp9, then
    madrep eval partition runs/comp9 --env madrep/NineRooms0-v0
    """, defaults={"n_regions": ...})


@eval_app.command("partition")
@deprecated_flags(distance_threshold=("--threshold", "-t"))
def eval_partition_cmd(
    run_dir: Optional[str] = typer.Argument(None, help="A finished train-compression run (omit with --embedding)."),
    embedding: Optional[str] = typer.Option(None, "--embedding", help="A train-embedding run: build the MAD centroid partition (Algorithm 7.1, g(s, C) of eq. 7.13) from its learned distance over --dataset."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Dataset whose states, in trajectory order, propose the centroids (needed with --embedding); with a compression run: also report regions over it."),
    distance_threshold: Optional[float] = typer.Option(None, "--distance-threshold", min=0.0, help="Distance threshold d_t of Algorithm 7.1: a state farther than d_t from every centroid becomes a centroid (needed with --embedding)."),
    env: Optional[str] = typer.Option(None, "--env", help="Grid world with a known state graph (e.g. madrep/NineRooms0-v0): report M, |E|, strong connectivity, equivalent subMDPs, ARI/NMI against its rooms."),
    env_kwargs: EnvKwargs = None,
    report: Report = None,
    device: Device = "auto",
    plots: Optional[str] = typer.Option(None, "--plots", callback=check_plots, help="Directory for regions.png, the region map: with --env over the grid, one panel per inventory value (Fig. 6.1, 6.2); without, over the 2-D box of --dataset's observations (MountainCar position x velocity, Fig. 6.7). Default: none."),
    quiet: NoProgress = False,
    force: bool = typer.Option(False, "--force", help=FORCE_HELP),
) -> None:
    """Evaluate a state partition: number of regions, max subMDP size M (Def. 2), exit states |E| (Def. 4),
    strong connectivity (Def. 5), candidate equivalent subMDPs (Def. 3), agreement with the known rooms."""
    from madrep.atomic import write_report
    from madrep.algorithms.partition import CompressionPartition, centroid_partition
    from madrep.eval.partition import evaluate_partition
    from madrep.tables import format_table

    ds = _load(dataset)
    if (run_dir is None) == (embedding is None):
        raise BadInput("give either a compression RUN or --embedding RUN (with --dataset and --distance-threshold)")
    if embedding is not None:
        if ds is None or distance_threshold is None:
            raise BadInput("--embedding needs --dataset (states that propose centroids) and --distance-threshold d_t")
        emb = _embedding(embedding, ds, device)
        part = centroid_partition(emb, ds.observations, distance_threshold)
        shape, source, made = emb.obs_shape, embedding, emb.config
    else:
        from madrep.load import load_compression

        comp = load_compression(run_dir, device)
        if ds is not None:
            check_obs_shape(ds.obs_shape, comp.obs_shape, str(dataset), f"the compression run {run_dir}")
        part, shape, source, made = CompressionPartition(comp), comp.obs_shape, run_dir, comp.config
    result = evaluate_partition(part, env_id=env, dataset=ds, obs_shape=shape, env_kwargs=json_object(env_kwargs, "--env-kwargs"),
                                plot=_in_dir(plots, "regions.png"), run=source, run_config=made, force=force)
    result = {"source": str(source), **result}
    typer.echo(format_table(list(result.items()), align="ll"))
    if report is not None:
        write_report(report, result)


@eval_app.command("bottleneck")
@config_options(BottleneckConfig)
def eval_bottleneck_cmd(
    embedding: str = typer.Option(..., "--embedding", help="A finished train-embedding run whose learned distance d_MAD is used."),
    env: Optional[str] = typer.Option(None, "--env", help="Grid world with a known state graph: score all its states and compare with exact MAD and networkx closeness/betweenness. Default: none (score --dataset's states)."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Without --env: score the dataset's distinct observations (at most --max-states of them)."),
    env_kwargs: EnvKwargs = None,
    report: Report = None,
    plots: Optional[str] = typer.Option(None, "--plots", callback=check_plots, help="Directory for bottleneck.png, the heat map of the score with the top-k marked (Fig. 7.2). Default: none."),
    quiet: NoProgress = False,
    config: BottleneckConfig = None,
) -> None:
    """Bottleneck states by MAD centrality (eq. 7.15) of a learned embedding; with --env, compared with
    exact-MAD centrality and networkx closeness and betweenness (Spearman, overlap@k)."""
    from madrep.atomic import write_report
    from madrep.eval.bottleneck import evaluate_bottlenecks, format_bottlenecks

    ds = _load(dataset)
    emb = _embedding(embedding, ds, config.device)
    rep, tops = evaluate_bottlenecks(emb, config, env_id=env, dataset=ds, obs_shape=emb.obs_shape,
                                     env_kwargs=json_object(env_kwargs, "--env-kwargs"), plot=_in_dir(plots, "bottleneck.png"))
    typer.echo(format_bottlenecks({"embedding": embedding, **rep}, tops))
    if report is not None:
        write_report(report, {"embedding": embedding, **rep, "top_states": [list(s) if isinstance(s, tuple) else s for s, _ in tops],
                            "top_scores": [v for _, v in tops]})


@eval_app.command("compression-curve")
@deprecated_flags(max_steps=("--episode-steps",))
@config_options(CompressionConfig, skip=("encoder", "weight_decay", "hidden", "bins", "batchnorm"))
def eval_compression_curve_cmd(
    env: str = typer.Option("madrep/NineRooms0-v0", "--env", help="Grid world with known rooms."),
    sizes: str = typer.Option(",".join(map(str, curve.SIZES)), "--sizes", help="Replay-memory sizes in trajectories, comma separated."),
    seeds: int = typer.Option(curve.SEEDS, "--seeds", min=1, help="Seeds per size; run s trains with seed + s on walks seeded 1000 * s + size."),
    out: str = typer.Option(..., "--out", help="Directory for curve.json, curve.png and the runs/ trained on the way."),
    max_steps: int = typer.Option(curve.EPISODE_STEPS, "--max-steps", min=1, help="Length of every random trajectory (§6.2.1): the episode length limit of the reward-free walks."),
    env_kwargs: EnvKwargs = None,
    quiet: Quiet = False,
    config: CompressionConfig = None,
) -> None:
    """Fig. 6.3: error of the compression function against the rooms as the replay memory grows."""
    from madrep.config import check_config
    from madrep.experiments.compression_curve import compression_curve, format_curve

    try:
        ns = [int(s) for s in sizes.split(",") if s.strip()]
    except ValueError:
        raise BadInput(f"--sizes: expected comma-separated integers, got {sizes!r}") from None
    check_config(config)
    result = compression_curve(env, ns, seeds, out, config, env_kwargs=json_object(env_kwargs, "--env-kwargs"),
                               episode_steps=max_steps, progress=progress_bar(quiet))
    typer.echo(format_curve(result))


def _load(dataset: Optional[str]):
    if dataset is None:
        return None
    from madrep.data import load_dataset

    return load_dataset(dataset)


def _embedding(run: str, ds, device: str = "auto"):
    import madrep

    emb = madrep.load_embedding(run, device)
    if ds is not None:
        check_obs_shape(ds.obs_shape, emb.obs_shape, ds.source or "dataset", f"the embedding {run}")
    return emb


def _in_dir(directory: Optional[str], name: str) -> Optional[str]:
    """``directory/name`` for a ``--plots DIR`` option (None when not given)."""
    return None if directory is None else str(Path(directory) / name)
