"""The training loop of :func:`madrep.train.mad_embedding.train_embedding`: resume from a checkpoint, the
gradient steps with their metric rows and checkpoints, the final weights and summary.

A checkpoint holds every rank's sampler streams, so that a resumed run (same world size) continues
bit-identically; the metrics mean and the checkpoint gather are collectives every rank reaches at
the same step (``madrep.train.distributed``). Checkpoints are due every ``config.checkpoint_every``
seconds and on SIGINT / SIGTERM (:class:`madrep.stopping.GracefulStop`; the step in progress finishes,
its checkpoint is written, :class:`madrep.stopping.Stopped` is raised); under torchrun every rank
takes rank 0's clock and any rank's signal, so that all reach the gather at the same step.
"""
from __future__ import annotations

import json
import sys
import time
from typing import Any

import numpy as np
import torch

from madrep.device import autocast, cpu_state, describe, state_dict_cpu
from madrep.errors import BadInput, RunDirError
from madrep.stopping import GracefulStop, Stopped

from . import distributed
from .configs import EmbeddingConfig
from .objective_base import PairModel


class EmbeddingLoop:
    """The training loop and what it carries between its phases: resume from a checkpoint, the steps (with
    metric rows and checkpoints), the final weights and summary."""

    def __init__(self, config: EmbeddingConfig, dist: Any, device: torch.device, run: Any, net: torch.nn.Module, objective: Any,
                 rng: np.random.Generator, opt: torch.optim.Optimizer, sched: Any, evaluator: Any | None) -> None:
        self.config, self.dist, self.device, self.run, self.net = config, dist, device, run, net
        self.objective, self.rng, self.opt, self.sched, self.evaluator = objective, rng, opt, sched, evaluator
        self.start_step, self.elapsed = 0, 0.0  # training seconds before this process (resume)
        self.t0 = self.eval_time = 0.0  # this process's training start; --eval-env seconds, excluded from time_s
        self.loss: torch.Tensor | None = None  # the last step's loss
        self.last_metrics: dict[str, float] = {}
        self.loss_sum, self.loss_n = 0.0, 0  # the losses since the last metric row (a resumed row averages the same steps)

    def resume(self) -> None:
        """Continue from the run's checkpoint (if it has one): weights, optimiser, schedule, objective, streams."""
        run, dist, config = self.run, self.dist, self.config
        if (run.path / "summary.json").exists():
            raise RunDirError(f"{run.path}: run already finished (summary.json exists); nothing to resume")
        ck = run.load_checkpoint()
        if ck is None:
            return
        try:
            self.net.load_state_dict(ck["net"])
            self.opt.load_state_dict(ck["opt"])
            self.sched.load_state_dict(ck["sched"])
            self.start_step, self.elapsed = int(ck["step"]), float(ck["elapsed"])
            mine = _rank_state(ck, dist.rank)  # this rank's streams, if the checkpoint's world had it
            self.objective.load_state_dict(mine["objective"] if mine else ck["objective"])
            if mine:
                self.rng.bit_generator.state = json.loads(mine["rng"])
                torch.set_rng_state(mine["torch_rng"])
                self.loss_sum, self.loss_n = float(mine.get("loss_sum", 0.0)), int(mine.get("loss_n", 0))
            else:
                distributed.rank_stream(self.rng, config.seed, dist, self.start_step)
        except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as e:
            what = f"missing {e}" if isinstance(e, KeyError) else str(e).splitlines()[0][:120]
            raise RunDirError(f"{run.path / 'checkpoint.pt'}: not a checkpoint of this run ({type(e).__name__}: {what}); "
                              "rerun with --overwrite") from None
        run.truncate_metrics(self.start_step)

    def save_checkpoint(self, step: int) -> None:
        """Gather every rank's streams and write the checkpoint of ``step`` (rank 0 writes)."""
        ranks = self.dist.gather({"objective": cpu_state(self.objective.state_dict()), "rng": json.dumps(self.rng.bit_generator.state),
                                  "torch_rng": torch.get_rng_state(), "loss_sum": float(self.loss_sum), "loss_n": self.loss_n})
        if ranks is None:
            return
        self.run.save_checkpoint({
            "net": state_dict_cpu(self.net), "opt": cpu_state(self.opt.state_dict()), "sched": self.sched.state_dict(), **ranks[0],
            "ranks": ranks[1:], "world_size": self.dist.world_size,
            "step": step, "elapsed": self.elapsed + (time.perf_counter() - self.t0) - self.eval_time,
        })

    def train(self, step_fn: Any, progress: bool, stop_at_step: int | None) -> bool:
        """The steps from ``start_step + 1`` to ``config.steps``; False when it stopped at ``stop_at_step`` (after
        writing that step's checkpoint, as a signal would). Raises :class:`Stopped` on SIGINT / SIGTERM."""
        with GracefulStop(every_s=self.config.checkpoint_every) as stop:
            return self._train(step_fn, progress, stop_at_step, stop)

    def _poll(self, stop: GracefulStop) -> tuple[bool, int]:
        """(a checkpoint is due, the signal to stop on or 0), the same on every rank: rank 0's clock, any rank's signal."""
        due, signum = stop.checkpoint_due(), stop.signum or 0
        if self.dist.enabled:
            t = torch.tensor([int(due) if self.dist.is_main else 0, signum], dtype=torch.int64, device=self.device)
            torch.distributed.all_reduce(t, op=torch.distributed.ReduceOp.MAX)
            due, signum = bool(t[0]), int(t[1])
        return due or bool(signum), signum

    def _train(self, step_fn: Any, progress: bool, stop_at_step: int | None, stop: GracefulStop) -> bool:
        from tqdm import tqdm

        config, dist, device, objective, opt, sched = self.config, self.dist, self.device, self.objective, self.opt, self.sched
        bar = tqdm(total=config.steps, initial=self.start_step, disable=not progress or not sys.stderr.isatty() or not dist.is_main,
                   desc="train-embedding", unit="step")
        self.t0 = time.perf_counter()
        t_last, step_last = self.t0, self.start_step
        # the loss sum and the first non-finite step stay on the device: read (a sync on CUDA) only at logging,
        # checkpoints and the end, before anything is evaluated or saved
        self.loss_sum = torch.full((), float(self.loss_sum), dtype=torch.float64, device=device)
        diverged = torch.full((), -1, dtype=torch.int64, device=device)
        diverged_loss = torch.zeros((), device=device)

        def check_finite() -> None:
            if int(diverged) >= 0:
                raise BadInput(f"training diverged: loss is {float(diverged_loss)} at step {int(diverged)} (try a smaller --lr)")

        logged: dict[str, Any] = {}
        b = config.batch
        for step in range(self.start_step + 1, config.steps + 1):
            loss, logged = step_fn(step)
            first = (diverged < 0) & ~torch.isfinite(loss)
            diverged = torch.where(first, step, diverged)
            diverged_loss = torch.where(first, loss.detach(), diverged_loss)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            self.loss_sum += loss.detach()  # float64 on the device, as a Python float sum of the float32 losses
            self.loss_n += 1
            self.loss = loss
            bar.update(1)

            if step % config.eval_every == 0 or step == config.steps:
                check_finite()
                now = time.perf_counter()
                dt = max(now - t_last, 1e-9)
                row: dict[str, Any] = {
                    "step": step,
                    "time_s": self.elapsed + (now - self.t0) - self.eval_time,
                    "loss": dist.mean(float(self.loss_sum) / max(self.loss_n, 1), device),
                    "steps_per_s": (step - step_last) / dt,
                    "pairs_per_s": (step - step_last) * b * objective.pairs_per_step * dist.world_size / dt,
                    "lr": sched.get_last_lr()[0],
                    **{k: float(v) for k, v in logged.items()},  # the last step's (tensors: read here, not every step)
                }
                if self.evaluator is not None and dist.is_main:
                    te = time.perf_counter()
                    self.last_metrics = self.evaluator(self.net)
                    self.eval_time += time.perf_counter() - te
                    row.update({k: self.last_metrics[k] for k in ("pearson", "spearman", "ratio_cv", "mse")})
                    bar.set_postfix(pearson=f"{self.last_metrics['pearson']:.3f}", ratio_cv=f"{self.last_metrics['ratio_cv']:.3f}")
                self.run.log_metrics(row)
                self.loss_sum, self.loss_n = torch.zeros_like(self.loss_sum), 0
                t_last, step_last = time.perf_counter(), step
            if step < config.steps:
                due, signum = self._poll(stop)
                stopping = signum or (stop_at_step is not None and step >= stop_at_step)
                if due or stopping:
                    check_finite()
                    self.save_checkpoint(step)
                if stopping:
                    bar.close()
                    if signum:
                        raise Stopped(step, config.steps, signum)
                    return False
        bar.close()
        check_finite()
        return True

    def finalise(self, objective_name: str, head: str, info: dict[str, Any], setup_s: float) -> None:
        """Save the weights and write the summary; drop the checkpoint."""
        config, dist, run, objective = self.config, self.dist, self.run, self.objective
        self.elapsed += time.perf_counter() - self.t0 - self.eval_time
        objective.finalize(self.net)  # e.g. stitch: back from scaled training targets to steps
        sha = run.save_weights(state_dict_cpu(self.net))
        summary: dict[str, Any] = {
            "steps": config.steps,
            "train_time_s": self.elapsed,  # excludes --eval-env evaluations
            "setup_s": setup_s,  # pair samplers, graphs, observation groups
            "objective": objective_name,
            "head": head,
            "final_loss": float(self.loss.detach()) if config.steps > self.start_step else None,
            **info,
        }
        cap = objective.distance_cap()
        if cap is not None:
            summary["distance_cap"] = float(cap)  # load_embedding clamps every distance to it
        if self.evaluator is not None:
            summary.update({f"eval_{k}": v for k, v in self.last_metrics.items()})
        summary.update(world_size=dist.world_size, global_batch=config.batch * dist.world_size, device=describe(self.device))
        run.write_summary(summary, weights={"model.safetensors": sha})
        if dist.is_main:
            (run.path / "checkpoint.pt").unlink(missing_ok=True)
        dist.barrier()


class Step(torch.nn.Module):
    """One step's loss as a module call, so that DistributedDataParallel sees the forward that precedes
    each backward (the objective samples its pairs and runs phi and d inside)."""

    def __init__(self, net: torch.nn.Module, objective: Any, model: PairModel, device: torch.device, amp: bool) -> None:
        super().__init__()
        self.net, self.objective, self.model, self.device, self.amp = net, objective, model, device, amp

    def forward(self, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        with autocast(self.device, self.amp):
            loss, logged = self.objective.loss(self.model, self.objective.config.batch, step)
        return loss.float(), logged


def _rank_state(ck: dict[str, Any], rank: int) -> dict[str, Any] | None:
    """Rank ``rank``'s sampler streams in a checkpoint (rank 0: the top level; older checkpoints: rank 0 only)."""
    if rank == 0:
        return {"objective": ck["objective"], "rng": ck["rng"], "torch_rng": ck["torch_rng"],
                **{k: ck[k] for k in ("loss_sum", "loss_n") if k in ck}}
    others = ck.get("ranks") or []
    return others[rank - 1] if rank - 1 < len(others) else None
