"""Learned compression function f_psi(z|s) from a trajectory dataset (thesis §6.1.1, loss 6.1).

Each iteration draws a batch D of transitions (s_t, s_{t+1}) uniformly at random from the whole
replay memory (the dataset), so consecutive samples are uncorrelated, and takes one AdamW step on
loss 6.1. Of ``restarts`` independent runs the one with the lowest loss 6.1 over the whole memory
is kept. The deterministic compression g(s) = argmax_z f_psi(z|s) (§6.1.2) partitions the states.

    run = train_compression(load_dataset("walks.hdf5"), "runs/comp", CompressionConfig(n_regions=9))
    comp = madrep.load_compression("runs/comp")
    comp.probs(obs)    # (N, |Z|) f_psi(.|s)
    comp.region(obs)   # (N,) g(s)
"""
from __future__ import annotations

import os
from dataclasses import asdict
from typing import Any

import numpy as np
import torch

from madrep.config import check_config
from madrep.data.dataset import Dataset
from madrep.device import describe, resolve_device, state_dict_cpu
from madrep.errors import BadInput
from madrep.load import Compression
from madrep.models.compression import build_compression_net
from madrep.models.encoders import FRAME_ENCODERS, default_bins
from madrep.runs import CHECKPOINT, WEIGHTS, RunDir, seed_everything, set_threads
from madrep.tables import format_table

from ._common import TrainLoop, gradient_step, resolve_encoder
from .configs import CompressionConfig

KIND = "compression"


def compression_loss(logits_t: torch.Tensor, logits_t1: torch.Tensor, w_h: float, w_d: float) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Loss 6.1 (eq. 6.1) of a batch of consecutive-state logits (m, |Z|) and (m, |Z|)."""
    p_t = torch.softmax(logits_t, dim=-1)
    logp_t, logp_t1 = torch.log_softmax(logits_t, dim=-1), torch.log_softmax(logits_t1, dim=-1)
    l_z = -(p_t * logp_t1).sum(-1).mean()
    f = p_t.mean(0)
    l_h = (f * torch.log(f.clamp_min(1e-12))).sum()
    l_d = -(p_t * logp_t).sum(-1).mean()
    loss = l_z + w_h * l_h + w_d * l_d
    return loss, {"loss": loss.detach(), "l_z": l_z.detach(), "l_h": l_h.detach(), "l_d": l_d.detach()}


def check_dataset(dataset: Dataset) -> None:
    """A dataset must hold transitions between at least two distinct observations."""
    src = dataset.source or "dataset"
    if dataset.n_steps < 1:
        raise BadInput(f"{src}: has no transitions to train a compression function on")
    obs = dataset.observations.reshape(len(dataset.observations), -1)
    rows = max(1, (64 << 20) // max(obs.shape[1] * obs.dtype.itemsize, 1))  # in chunks: frames may be memory-mapped
    if all(np.array_equal(obs[k : k + rows], np.broadcast_to(obs[:1], obs[k : k + rows].shape)) for k in range(0, len(obs), rows)):
        raise BadInput(f"{src}: every observation is the same state; a partition needs at least two states")


def _arch(cfg: CompressionConfig, dataset: Dataset) -> dict[str, Any]:
    shape = list(dataset.obs_shape)
    encoder = resolve_encoder(cfg.encoder, cfg.augment, tuple(shape), "compression", dataset.source or "dataset")
    n = int(np.prod(shape))
    bins = cfg.bins if cfg.bins >= 0 else default_bins(n)
    return {"obs_shape": shape, "encoder": encoder, "n_regions": cfg.n_regions, "hidden": list(cfg.hidden), "bins": bins, "batchnorm": cfg.batchnorm,
            **({"augment": cfg.augment} if encoder in FRAME_ENCODERS else {})}


def _stats(obs: np.ndarray) -> dict[str, torch.Tensor]:
    x = torch.as_tensor(obs.reshape(len(obs), -1), dtype=torch.float32)
    return {"low": x.min(0).values, "high": x.max(0).values, "mean": x.mean(0), "std": x.std(0) if len(x) > 1 else torch.ones(x.shape[1])}


def train_compression(
    dataset: Dataset,
    out: str | os.PathLike,
    config: CompressionConfig | None = None,
    *,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = False,
) -> RunDir:
    """Train f_psi with loss 6.1 on ``dataset``; write a ``compression`` run directory at ``out``. With ``resume``,
    continue an unfinished run from its checkpoint: the restart in progress, and the best of the finished ones."""
    from tqdm import tqdm

    cfg = config or CompressionConfig()
    check_config(cfg)
    check_dataset(dataset)
    arch = _arch(cfg, dataset)
    device = resolve_device(cfg.device)
    set_threads(cfg.threads)
    stats = _stats(dataset.observations) if arch["encoder"] == "mlp" else None
    if stats is not None:
        arch["live"] = ((stats["high"] - stats["low"]) > 1e-6).tolist()
    run = RunDir.create(out, kind=KIND, config=asdict(cfg), dataset=dataset, seed=cfg.seed, resume=resume, overwrite=overwrite,
                        extra={"arch": arch, "env_kwargs": dataset.metadata.get("env_kwargs"), "device": describe(device)})
    obs = dataset.observations  # numpy, maybe memory-mapped: only the gathered batches become tensors on the device
    first = dataset.step_obs_index()  # s_t of every transition; s_{t+1} = first + 1
    # one loop over steps x restarts; its metric rows are keyed (restart, step)
    loop = TrainLoop(run, cfg.steps * cfg.restarts, cfg.checkpoint_every, resume=resume, step_key=("restart", "step"),
                     metrics_at=lambda g: ((g - 1) // cfg.steps, (g - 1) % cfg.steps + 1) if g else (0, 0))
    ck = loop.saved()
    g0 = ck["step"] if ck is not None else 0
    r0 = (g0 - 1) // cfg.steps if g0 else 0  # the restart in progress at the checkpoint
    bar = tqdm(total=cfg.steps * cfg.restarts, initial=g0, desc="train-compression", disable=not progress, leave=False)
    losses: list[dict[str, float]] = []
    best: tuple[float, int, dict[str, torch.Tensor]] | None = None  # (loss 6.1 over the memory, restart, weights)
    with loop:
        for r in range(r0, cfg.restarts):
            rng = seed_everything(cfg.seed + r)
            net = build_compression_net(arch, stats).to(device)
            opt = torch.optim.AdamW(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
            parts = {"net": net, "opt": opt, "rng": rng, "losses": losses, "best": best}
            start = r * cfg.steps
            if r == r0:
                start = loop.restore(parts)  # 0 without a checkpoint
                if loop.checkpoint is not None:
                    losses, best = list(loop.checkpoint["parts"]["losses"]), loop.checkpoint["parts"]["best"]
                    best = tuple(best) if best is not None else None
            _train_one(cfg, net, opt, rng, obs, first, r, start, loop, run, bar, device,
                       lambda: {**parts, "losses": losses, "best": best})
            full = replay_loss(net, obs, first, cfg)  # loss 6.1 over every transition of the replay memory
            losses.append(full)
            if best is None or full["loss"] < best[0]:
                best = (full["loss"], r, state_dict_cpu(net))
    bar.close()
    _, chosen, weights = best
    net = build_compression_net(arch, stats).to(device)
    net.load_state_dict(weights)
    used = np.bincount(Compression(net.eval(), arch).region(dataset.observations), minlength=cfg.n_regions)
    sha = run.save_weights(state_dict_cpu(net))
    run.write_summary(
        {**{f"final_{k}": v for k, v in losses[chosen].items()}, "restart_chosen": chosen,
         "restart_losses": [round(x["loss"], 6) for x in losses], "regions_used": int((used > 0).sum()), "steps": cfg.steps},
        weights={WEIGHTS: sha},
    )
    (run.path / CHECKPOINT).unlink(missing_ok=True)
    return run


def format_compression_summary(summary: dict[str, Any]) -> str:
    """The summary of a compression run as a two-column table."""
    return format_table([(k, v) for k, v in summary.items() if k != "weights_sha256"], align="ll")


def _train_one(cfg: CompressionConfig, net: torch.nn.Module, opt: torch.optim.Optimizer, rng: np.random.Generator, obs: np.ndarray,
               first: np.ndarray, restart: int, start: int, loop: TrainLoop, run: RunDir, bar: Any, device: torch.device,
               parts: Any) -> torch.nn.Module:
    """One training run of f_psi: AdamW steps on batches drawn uniformly from the replay memory, from the loop's
    step ``start`` + 1 to the end of restart ``restart`` (steps count over every restart)."""
    m = cfg.batch
    net.train()
    for g in loop.steps(start + 1, (restart + 1) * cfg.steps, parts):
        step = g - restart * cfg.steps
        idx = first[rng.integers(len(first), size=m)]
        logits = net(torch.as_tensor(np.concatenate([obs[idx], obs[idx + 1]])).to(device))
        loss, terms = compression_loss(logits[:m], logits[m:], cfg.w_h, cfg.w_d)
        gradient_step(opt, loss, step, bar)
        if step % cfg.log_every == 0 or step == cfg.steps:
            terms_f = {k: float(v) for k, v in terms.items()}
            run.log_metrics({"restart": restart, "step": step, **terms_f})
            bar.set_postfix(loss=f"{terms_f['loss']:.3f}")
    return net.eval()


@torch.no_grad()
def replay_loss(net: torch.nn.Module, obs: np.ndarray, first: np.ndarray, cfg: CompressionConfig, chunk: int = 8192) -> dict[str, float]:
    """Loss 6.1 with D = every transition of the replay memory (how restarts are compared)."""
    net.eval()
    dev = next(net.parameters()).device
    lt = torch.cat([net(torch.as_tensor(obs[first[k : k + chunk]]).to(dev)) for k in range(0, len(first), chunk)])
    lt1 = torch.cat([net(torch.as_tensor(obs[first[k : k + chunk] + 1]).to(dev)) for k in range(0, len(first), chunk)])
    _, terms = compression_loss(lt, lt1, cfg.w_h, cfg.w_d)
    return {k: float(v) for k, v in terms.items()}
