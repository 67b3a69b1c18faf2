"""What every trainer shares: the divergence check and the resumable step loop.

:class:`TrainLoop` is the one checkpoint / resume loop of ``train-dynamics``, ``train-gcsl`` and
``train-compression`` (and, through ``save`` / ``saved`` / ``stop``, of ``train-partition``'s scan). A trainer builds everything as a fresh run would (same seed, same order),
then lets the loop overwrite the named parts with the checkpoint's::

    loop = TrainLoop(run, total=cfg.steps, every_s=cfg.checkpoint_every, resume=resume, dist=dist)
    parts = {"model": model, "opt": opt, "gen": gen}          # modules, optimisers, schedulers, streams
    start = loop.restore(parts)                                # 0, or the checkpoint's step
    with loop:                                                 # SIGINT / SIGTERM: madrep.stopping.GracefulStop
        for step in loop.steps(start + 1, cfg.steps, lambda: parts):
            ...one update, its metrics row...

After each update the loop writes a checkpoint when ``every_s`` seconds have passed, and on a signal
writes one and raises :class:`madrep.stopping.Stopped`. Under torchrun the ranks agree on both after
every update (one small all-reduce), since the checkpoint gathers every rank's streams. ``restore``
drops the metric rows logged after the checkpoint, so a resumed run ends with the files of an
uninterrupted one (CPU, fixed threads).
The last update is never checkpointed: the weights and summary follow it.
"""
from __future__ import annotations

import json
import signal
from typing import Any, Callable, Iterator, Mapping

import numpy as np
import torch

from madrep.device import cpu_state
from madrep.models.encoders import FRAME_ENCODERS, frame_layout
from madrep.errors import BadInput, RunDirError
from madrep.stopping import GracefulStop, Stopped

STREAMS = (np.random.Generator, torch.Generator)  # per-rank parts: each rank saves and restores its own


def check_loss(loss: torch.Tensor, step: int) -> None:
    """Refuse a run whose loss is NaN or infinite (it is not saved): BadInput naming the step."""
    if not torch.isfinite(loss):
        raise BadInput(f"training diverged: loss is {loss.item()} at step {step} (try a smaller --lr)")


def gradient_step(opt: torch.optim.Optimizer, loss: torch.Tensor, step: int, bar: Any = None) -> None:
    """One update of a trainer: refuse a diverged loss (:func:`check_loss`), then zero, backward, step (and the bar)."""
    check_loss(loss, step)
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()
    if bar is not None:
        bar.update(1)


def part_state(part: Any) -> Any:
    """The saved form of one part: a state dict, a generator's state, or the value itself (numbers, strings, lists)."""
    if isinstance(part, np.random.Generator):
        return json.dumps(part.bit_generator.state)
    if isinstance(part, torch.Generator):
        return part.get_state()
    if hasattr(part, "state_dict"):
        return cpu_state(part.state_dict())
    return part


def load_part(part: Any, state: Any) -> Any:
    """Put ``state`` back into ``part`` in place (modules, optimisers, schedulers, generators); returns the value
    for plain parts."""
    if isinstance(part, np.random.Generator):
        part.bit_generator.state = json.loads(state)
    elif isinstance(part, torch.Generator):
        part.set_state(state)
    elif hasattr(part, "load_state_dict"):
        part.load_state_dict(state)
    else:
        return state
    return part


class TrainLoop:
    """Checkpoint, resume and graceful stop around a trainer's update loop (module docstring)."""

    def __init__(self, run: Any, total: int, every_s: float, *, resume: bool = False, dist: Any = None, device: Any = "cpu",
                 step_key: str | tuple[str, ...] = "step", metrics_at: Callable[[int], Any] | None = None) -> None:
        self.run, self.total, self.every_s, self.resume, self.dist = run, int(total), float(every_s), resume, dist
        self.device = device  # of the collective that makes every rank agree on checkpoints and stops
        self.step_key, self.metrics_at = step_key, metrics_at or (lambda step: step)
        self.stop = GracefulStop(every_s=self.every_s)
        self.checkpoint: dict[str, Any] | None = None

    # ------------------------------------------------------------------ resume
    def restore(self, parts: Mapping[str, Any], reseed: Callable[[int], None] | None = None) -> int:
        """With ``resume``, load the run's checkpoint into ``parts`` and drop the metric rows after it; the step to
        continue after (0 without a checkpoint). ``reseed(step)`` gives a rank the checkpoint has no streams for its
        own (a larger world than the one that wrote it). Plain parts come back in ``self.checkpoint["parts"]``.
        Call it last before the loop: it also restores the global torch stream."""
        ck, run = self.saved(), self.run
        if ck is None:
            if self.resume:  # killed before its first checkpoint: it starts again, without the rows it logged
                run.truncate_metrics(self.metrics_at(0), step_key=self.step_key)
            return 0
        rank = self.dist.rank if self.dist is not None else 0
        try:
            step = int(ck["step"])
            saved, streams = ck["parts"], ck["ranks"]
            mine = streams[rank] if rank < len(streams) else None
            for name, part in parts.items():
                if isinstance(part, STREAMS):
                    if mine is not None:
                        load_part(part, mine[name])
                else:
                    load_part(part, saved[name])
            if mine is not None:
                torch.set_rng_state(mine["torch_rng"])
            elif reseed is not None:
                reseed(step)
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as e:
            what = f"missing {e}" if isinstance(e, KeyError) else str(e).splitlines()[0][:120]
            raise RunDirError(f"{run.path / 'checkpoint.pt'}: not a checkpoint of this run ({type(e).__name__}: {what}); "
                              "rerun with --overwrite") from None
        self.checkpoint = ck
        run.truncate_metrics(self.metrics_at(step), step_key=self.step_key)
        return step

    def saved(self) -> dict[str, Any] | None:
        """With ``resume``, the run's checkpoint (None when it has none); read once."""
        if not self.resume:
            return None
        if not hasattr(self, "_saved"):
            if (self.run.path / "summary.json").exists():
                raise RunDirError(f"{self.run.path}: run already finished (summary.json exists); nothing to resume")
            self._saved = self.run.load_checkpoint()
            if self._saved is not None and not isinstance(self._saved.get("step"), int):
                raise RunDirError(f"{self.run.path / 'checkpoint.pt'}: not a checkpoint of this run (no step); rerun with --overwrite")
        return self._saved

    def save(self, step: int, parts: Mapping[str, Any]) -> None:
        """Write the checkpoint of ``step``: every rank's streams (gathered on rank 0), rank 0's other parts."""
        streams = {k: part_state(v) for k, v in parts.items() if isinstance(v, STREAMS)}
        streams["torch_rng"] = torch.get_rng_state()
        ranks = self.dist.gather(streams) if self.dist is not None else [streams]
        if ranks is None:  # not rank 0
            return
        self.run.save_checkpoint({"step": int(step), "ranks": ranks,
                                  "parts": {k: part_state(v) for k, v in parts.items() if not isinstance(v, STREAMS)}})

    # ------------------------------------------------------------------ the loop
    def __enter__(self) -> "TrainLoop":
        self.stop.__enter__()
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop.__exit__(*exc)

    def steps(self, first: int, last: int, parts: Callable[[], Mapping[str, Any]]) -> Iterator[int]:
        """Yield ``first .. last``; after each update, checkpoint when due and stop on a signal. Steps count towards
        ``total`` (``last`` < ``total`` for one phase of a longer run, e.g. a restart)."""
        for step in range(first, last + 1):
            yield step
            if step >= self.total:  # the weights and the summary follow
                continue
            requested, due = self.stop.requested, self.stop.checkpoint_due()
            if self.dist is not None and self.dist.enabled:  # every rank must reach the checkpoint's gather together
                flags = torch.tensor([requested, due], dtype=torch.int64, device=self.device)
                torch.distributed.all_reduce(flags, op=torch.distributed.ReduceOp.MAX)
                requested, due = bool(flags[0]), bool(flags[1])
            if requested or due:
                self.save(step, parts())
            if requested:
                raise Stopped(step, self.total, self.stop.signum or signal.SIGTERM)


__all__ = ["TrainLoop", "Stopped", "check_loss", "cpu_state", "gradient_step", "load_part", "part_state", "resolve_encoder"]


def resolve_encoder(choice: str, augment: str, obs_shape: tuple[int, ...], command: str, source: str = "dataset") -> str:
    """``--encoder`` of ``command`` (a key of :data:`madrep.train.configs.FRAMES_AUTO`) on observations of
    ``obs_shape``: ``auto`` is the command's network for frames (rank-3 observations), else ``mlp``; a frame network
    on vectors, or on frames smaller than it takes, is refused (BadInput), and so is ``--augment shift`` (it moves
    frames) with any other encoder. The one place every trainer's encoder is chosen."""
    from .configs import FRAMES_AUTO

    image = len(obs_shape) == 3
    if choice in FRAME_ENCODERS and not image:
        raise BadInput(f"{source}: --encoder {choice}: needs frames (H, W, C), the observations have shape {tuple(obs_shape)}")
    name = choice if choice != "auto" else (FRAMES_AUTO[command] if image else "mlp")
    if name in FRAME_ENCODERS:
        _, h, w = frame_layout(tuple(obs_shape))
        if min(h, w) < FRAME_ENCODERS[name].min_side:
            side = FRAME_ENCODERS[name].min_side
            raise BadInput(f"{source}: --encoder {name}: needs frames of at least {side} x {side} pixels, the frames are {h} x {w}")
    if augment != "none" and name not in FRAME_ENCODERS:
        raise BadInput(f"{source}: --augment {augment}: needs a frame encoder ({', '.join(FRAME_ENCODERS)}), not --encoder {name}")
    return name
