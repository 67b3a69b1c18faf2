"""``madrep eval mad``: compare a MAD embedding with exact MAD over all state pairs."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import eval_app
from madrep.cli._options import EnvKwargs, Report, json_object, check_plots


@eval_app.command("mad")
def eval_mad_cmd(
    run_dir: str = typer.Argument(..., help="A finished train-embedding run directory."),
    env: str = typer.Option(..., "--env", help="Discrete world with exact MAD, e.g. madrep/NineRooms0-v0 (see `madrep envs`)."),
    env_kwargs: EnvKwargs = None,
    report: Report = None,
    plots: Optional[str] = typer.Option(None, "--plots", callback=check_plots, help="Directory for PNG plots: scatter.png (predicted vs exact), heatmap.png (distance from a state), projection.png (2-D PCA of the embedding). Default: none."),
    dataset: Optional[str] = typer.Option(None, "--dataset", help="Held-out dataset whose trajectory pairs are checked against the upper bound d_MAD <= d_TD. Default: a fresh 100-episode random-walk rollout of --env."),
    pairs: int = typer.Option(20000, "--pairs", help="Held-out trajectory pairs to check (default 20000)."),
    seed: int = typer.Option(12345, "--seed", help="Seed of the held-out rollout and of the pair sample (default 12345)."),
) -> None:
    """Pearson, Spearman, ratio CV, MSE, mean/max absolute error, upper-bound violation rate and asymmetry."""
    from madrep.atomic import write_report
    from madrep.eval.mad import evaluate_mad, report_rows
    from madrep.tables import format_table

    ds = None
    if dataset is not None:
        from madrep.data import load_dataset

        ds = load_dataset(dataset)
    metrics = evaluate_mad(run_dir, env, json_object(env_kwargs, "--env-kwargs"), dataset=ds, n_holdout_pairs=pairs, plots=plots, seed=seed)
    typer.echo(format_table(report_rows(metrics), header=("eval mad", run_dir)))
    if report is not None:
        write_report(report, metrics)
