"""``madrep eval mad``: compare a MAD embedding with exact MAD over all state pairs."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import eval_app
from madrep.cli._options import EnvKwargs, Report, json_object, check_plots


@eval_app.command("mad")
def eval_mad_cmd(
    run_dir: str = typer.Argument(..., help="A finished train-embedding run directory."),
    env: str = typer.Option(..., "--env", help="World with a ground truth: a discrete madrep world (exact MAD, e.g. madrep/NineRooms0-v0; see `madrep envs`); a point maze, PointMaze_Medium-v3 / PointMaze_Large-v3 / PointMaze_UMaze-v3 or any id with --env-kwargs '{\"maze_map\": [[1,1,...],...]}' or '{\"maze\": \"dead-ends\"}' (cell-level BFS between the cells of two (x, y) observations); madrep/ContinuousOneWayMaze-v0 (exact asymmetric cell-level MAD); MountainCar-v0 (minimum-time MAD by a dynamic programme on 151- and 201-point grids over (position, velocity); the relative change between them is reported as dp_rel_change; --env-kwargs '{\"dp_grids\": [201, 301]}' to refine)."),
    env_kwargs: EnvKwargs = None,
    report: Report = None,
    plots: Optional[str] = typer.Option(None, "--plots", callback=check_plots, help="Directory for PNG plots: scatter.png (predicted vs exact), heatmap.png (distance from a state), projection.png (2-D PCA of the embedding). Default: none."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Held-out dataset whose trajectory pairs are checked against the upper bound d_MAD <= d_TD. Default: a fresh 100-episode random-walk rollout of --env."),
    pairs: int = typer.Option(20000, "--pairs", min=1, help="Held-out trajectory pairs to check (default 20000)."),
    seed: int = typer.Option(12345, "--seed", help="Seed of the held-out rollout and of the pair sample (default 12345)."),
    at: str = typer.Option("auto", "--at", help="Continuous worlds: where to compare. centres: every ordered pair of free-cell centres (Steccanella et al. 2025; point mazes and the one-way world); dataset: 400 x 50 observations of --dataset (MountainCar's only protocol). auto (default): centres where the world has cells."),
    reference: str = typer.Option("none", "--reference", help="Continuous worlds: graph adds reference_* rows, the shortest paths of the stitching graph of --dataset (the training data; the run's stitch options) read directly, no network. Euclidean_* rows (the floor: Euclidean distance in steps of --dataset) are always shown. Default: none."),
) -> None:
    """Pearson, Spearman, ratio CV, MSE, mean/max absolute error, upper-bound violation rate and asymmetry.

    On continuous worlds also the Euclidean floor and (--reference graph) the stitching-graph reference, side by side.
    """
    from madrep.atomic import write_report
    from madrep.eval.mad import evaluate_mad, report_rows
    from madrep.tables import format_table

    ds = None
    if dataset is not None:
        from madrep.data import load_dataset

        ds = load_dataset(dataset)
    metrics = evaluate_mad(run_dir, env, json_object(env_kwargs, "--env-kwargs"), dataset=ds, n_holdout_pairs=pairs, plots=plots, seed=seed,
                           at=at, reference=reference)
    typer.echo(format_table(report_rows(metrics), header=("eval mad", run_dir)))
    if "euclidean_pearson" in metrics:
        from madrep.eval.mad_continuous import comparison_rows

        rows = [("metric", "euclidean", "reference", "learned")] + comparison_rows(metrics)
        typer.echo("\n" + "\n".join(f"{a:<10}  {b:>10}  {c:>10}  {d:>10}" for a, b, c, d in rows))
    if report is not None:
        write_report(report, metrics)
