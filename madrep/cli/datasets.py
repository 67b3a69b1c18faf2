"""``madrep datasets show | validate | convert``: inspect, check and convert trajectory datasets."""
from __future__ import annotations

from typing import Optional

import typer

from madrep.cli import datasets_app
from madrep.cli._options import DatasetArg, NoProgress, Quiet, Report, progress_bar


@datasets_app.command("show")
def show(
    dataset: DatasetArg,
    report: Report = None,
    quiet: NoProgress = False,
) -> None:
    """Summarise a dataset like thesis Table 8.1: trajectories, steps, collecting policy, avg/max return."""
    from madrep.atomic import write_report
    from madrep.data import dataset_summary, format_dataset_summary, load_dataset

    summary = dataset_summary(load_dataset(dataset))
    typer.echo(format_dataset_summary(summary))
    if report is not None:
        write_report(report, summary)


@datasets_app.command("validate")
def validate(
    dataset: DatasetArg,
    quiet: NoProgress = False,
) -> None:
    """Check a dataset; print "ok" (exit 0) or one line naming the file, field and problem (exit 2)."""
    from madrep.data import load_dataset

    ds = load_dataset(dataset)
    typer.echo(f"ok: {dataset}: {ds.n_episodes} episodes, {ds.n_steps} steps, {ds.fingerprint()}")


@datasets_app.command("convert")
def convert(
    src: DatasetArg,
    dest: str = typer.Argument(..., help="Destination: a Minari id or directory (--format minari), or a file path (hdf5, npz)."),
    format: Optional[str] = typer.Option(None, "--format", help="Output format: minari, hdf5 (one file, madrep's flat layout: contiguous arrays with step offsets) or npz (OGBench layout). Default: from DEST's suffix (.hdf5 / .h5: hdf5, .npz: npz), else minari."),
    dataset_id: Optional[str] = typer.Option(None, "--dataset-id", help="Minari dataset id to record (needs a -vN suffix). Default: DEST if it is an id, else madrep/<name>-v0."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing dataset at DEST. Default: refuse."),
    quiet: Quiet = False,
) -> None:
    """Copy a dataset into another format; arrays and metadata are preserved bit for bit."""
    from madrep.data import load_dataset, write_dataset

    ds = load_dataset(src)
    path = write_dataset(ds, dest, format=format, dataset_id=dataset_id, overwrite=overwrite, progress=progress_bar(quiet))
    typer.echo(f"wrote {path} ({ds.n_episodes} episodes, {ds.n_steps} steps, {ds.fingerprint()})")
