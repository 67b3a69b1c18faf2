"""torchrun / DistributedDataParallel for the trainers (gloo on the CPU, nccl on CUDA).

``torchrun --nproc-per-node N -m madrep train-embedding ...`` starts N processes with ``RANK``,
``WORLD_SIZE`` and ``LOCAL_RANK`` set; each trainer calls :func:`start` once. Every rank builds the
same network (same seed) and the same samplers, then draws its own pairs from its own stream:
rank 0 keeps the single-process stream of ``--seed`` (so a world of 1 is exactly the single-process
run), rank r > 0 uses ``numpy.random.default_rng([seed, r])``. DDP averages the gradients, so one
step sees ``batch x world_size`` samples (the global batch); the learning rate is not rescaled
(measured on NineRooms0 / CliffWalking, README "Scale"): N ranks with ``--steps S / N`` see as
many samples as one process with ``--steps S``. Rank 0 alone writes the run directory; the other
ranks hold a :class:`Follower` that reads (a checkpoint to resume) but never writes.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from madrep.runs import RunDir


@dataclass
class Dist:
    """This process's place in the job: rank, world size, local rank (all 0 / 1 / 0 without torchrun)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1

    def barrier(self) -> None:
        if self.enabled:
            torch.distributed.barrier()

    def gather(self, obj: Any) -> list[Any] | None:
        """Every rank's ``obj`` on rank 0 (None elsewhere); ``[obj]`` without torchrun."""
        if not self.enabled:
            return [obj]
        out: list[Any] | None = [None] * self.world_size if self.is_main else None
        torch.distributed.gather_object(obj, out, dst=0)
        return out

    def mean(self, value: float, device: torch.device) -> float:
        """The mean of ``value`` over the ranks."""
        if not self.enabled:
            return value
        t = torch.tensor([value], dtype=torch.float64, device=device)
        torch.distributed.all_reduce(t)
        return float(t.item()) / self.world_size


def from_env() -> Dist:
    """The torchrun environment of this process (``WORLD_SIZE`` unset or 1: a single process)."""
    world = int(os.environ.get("WORLD_SIZE", "1") or 1)
    if world <= 1:
        return Dist()
    return Dist(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def start(dist: Dist, device: torch.device) -> None:
    """Join the process group (nccl on CUDA, gloo on the CPU) once per process; it stays joined for
    the next trainer call of the process (``madrep.cli.main`` leaves it at the end)."""
    if dist.enabled and not torch.distributed.is_initialized():
        backend = "nccl" if device.type == "cuda" else "gloo"
        if device.type == "cuda":
            torch.cuda.set_device(device)
        torch.distributed.init_process_group(backend=backend, rank=dist.rank, world_size=dist.world_size)


def rank_seed(seed: int, dist: Dist) -> int:
    """The torch seed of this rank: ``seed`` itself on rank 0 (so a one-process run is unchanged),
    else drawn from (seed, r), so no two (seed, rank) pairs share a stream."""
    return int(seed) if dist.rank == 0 else int(np.random.default_rng([int(seed), dist.rank]).integers(1 << 62))


def rank_stream(rng: np.random.Generator, seed: int, dist: Dist, step: int = 0) -> None:
    """Give rank r > 0 its own sample stream, in place (``rng`` is shared by the samplers): seeded
    by (seed, r), or (seed, r, step) when resuming at ``step`` without a saved state for rank r."""
    if dist.rank > 0:
        key = [int(seed), dist.rank] + ([int(step)] if step else [])
        rng.bit_generator.state = np.random.default_rng(key).bit_generator.state
        torch.manual_seed(np.random.default_rng(key).integers(1 << 62))


def wrap(module: torch.nn.Module, dist: Dist, device: torch.device) -> torch.nn.Module:
    """``module`` under DistributedDataParallel when running under torchrun, else itself."""
    if not dist.enabled:
        return module
    from torch.nn.parallel import DistributedDataParallel

    return DistributedDataParallel(module, device_ids=[device] if device.type == "cuda" else None)


class Follower(RunDir):
    """The run directory as a rank > 0 sees it: it may read a checkpoint, it never writes."""

    def log_metrics(self, row: Any) -> None:
        pass

    def discard(self) -> None:
        pass

    def truncate_metrics(self, after_step: int, step_key: str = "step") -> None:
        pass

    def save_weights(self, tensors: Any, name: str = "", metadata: Any = None) -> str:
        return ""

    def save_checkpoint(self, state: Any) -> None:
        pass

    def write_summary(self, summary: Any, weights: Any = None) -> None:
        pass


def open_run(dist: Dist, out: Any, **create: Any) -> RunDir:
    """Rank 0 creates (or reopens) the run directory; the other ranks wait for it, then follow."""
    if dist.is_main:
        run = RunDir.create(out, **create)
        dist.barrier()
        return run
    dist.barrier()
    return Follower(out)
