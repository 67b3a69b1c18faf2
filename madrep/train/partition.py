"""``train-partition``: a MAD centroid partition (Algorithm 7.1, eq. 7.13) saved as a run directory.

The run holds the centroid observations C (``centroids.safetensors``) and records the embedding
run it was built with (path and weights sha256), so ``madrep.load.load_partition`` rebuilds
g(s, C) from the two runs without executing code::

    run = train_partition(load_dataset("walks.hdf5"), "runs/part", PartitionConfig(embedding="runs/emb", threshold=4))
    g = madrep.load_partition("runs/part")    # also accepts a train-compression run
    g(obs)                                      # (N,) region ids
"""
from __future__ import annotations

import os
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from madrep.algorithms.partition import centroid_partition
from madrep.config import check_config
from madrep.data.dataset import Dataset
from madrep.errors import BadInput
from madrep.runs import CHECKPOINT, RunDir, check_obs_shape
from madrep.tables import format_table

from ._common import TrainLoop
from .configs import PartitionConfig

KIND = "partition"
CENTROIDS = "centroids.safetensors"


def train_partition(dataset: Dataset, out: str | os.PathLike, config: PartitionConfig | None = None, *, resume: bool = False,
                    overwrite: bool = False, progress: bool = False) -> RunDir:
    """Place MAD centroids over ``dataset`` with the learned distance of ``config.embedding``; write a run. The scan
    checkpoints after a centroid (every ``checkpoint_every`` seconds, and on SIGINT / SIGTERM); ``resume`` continues it."""
    from madrep.load import load_embedding

    cfg = config or PartitionConfig()
    check_config(cfg)
    if not cfg.embedding:
        raise BadInput("--embedding: a train-embedding run is required to place MAD centroids")
    emb = load_embedding(cfg.embedding)
    check_obs_shape(dataset.obs_shape, emb.obs_shape, dataset.source or "dataset", f"the embedding {cfg.embedding}")
    run = RunDir.create(out, kind=KIND, config=asdict(cfg), dataset=dataset, seed=cfg.seed, resume=resume, overwrite=overwrite,
                        extra={"method": "mad_centroids", "embedding": emb.identity, "obs_shape": list(emb.obs_shape),
                               "env_kwargs": dataset.metadata.get("env_kwargs")})
    loop = TrainLoop(run, len(dataset.observations), cfg.checkpoint_every, resume=resume)
    ck = loop.saved()
    scan = ck["parts"]["scan"] if ck is not None else None
    if scan is not None:
        scan = {**scan, "best": scan["best"].numpy()}

    def save(state: dict[str, Any]) -> dict[str, Any]:
        return {"scan": {"i": int(state["i"]), "best": torch.from_numpy(state["best"].copy()), "centroids": list(state["centroids"])}}

    def after(state: dict[str, Any]) -> None:
        n = len(state["best"])  # the scan's position: among the distinct observations
        loop.stop.raise_if_requested(state["i"], n, lambda i: loop.save(i, save(state)), what="state")
        if loop.stop.checkpoint_due():
            loop.save(state["i"], save(state))

    try:
        with loop:
            part = centroid_partition(emb, dataset.observations, cfg.threshold, scan=scan, after=after)
    except BadInput:
        if scan is None:
            run.discard()
        raise
    cent = np.ascontiguousarray(part.centroids)
    sha = run.save_weights({"centroids": torch.as_tensor(cent)}, name=CENTROIDS)
    used = np.bincount(part.assign(dataset.observations), minlength=part.n_regions)
    run.write_summary({"n_regions": int(part.n_regions), "threshold": cfg.threshold, "regions_used": int((used > 0).sum()),
                       "largest_region_share": round(float(used.max() / used.sum()), 4)}, weights={CENTROIDS: sha})
    (run.path / CHECKPOINT).unlink(missing_ok=True)
    return run


def format_partition_summary(summary: dict[str, Any]) -> str:
    return format_table([(k, v) for k, v in summary.items() if k != "weights_sha256"], align="ll")
