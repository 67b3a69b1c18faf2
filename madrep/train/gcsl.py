"""``madrep train-gcsl``: offline GCSL and GCSL-TVP with hindsight relabelling (thesis eq. 2.39, §8.2.4).

Every sub-trajectory of the dataset is a successful demonstration of reaching its last state: a
sample is (s_t, a_t, g = s_{t+k}, h = k) with 1 <= k <= min(H, T_e − t) inside one episode. The
policy π_θ(a | s, g) (GCSL) or π_θ(a | s, g, h) (GCSL-TVP) is fitted by maximum likelihood, or, with
``--embedding``, by likelihood weighted with each sample's MAD advantage (:class:`MadAdvantage`).
"""
from __future__ import annotations

import os
from dataclasses import asdict, replace
from typing import Any

import numpy as np
import torch

from madrep.config import check_config
from madrep.data.actions import action_array, action_spec
from madrep.data.dataset import Dataset
from madrep.data.samplers import episode_steps, split_episodes
from madrep.device import as_tensor, autocast, check_amp, describe, resolve_device, state_dict_cpu
from madrep.errors import BadInput
from madrep.models.encoders import FRAME_ENCODERS
from madrep.models.policy import FRAME_FEATURES, GCSLPolicy, gcsl_loss, policy_encoder
from madrep.runs import CHECKPOINT, RunDir, check_obs_shape, seed_everything, set_threads

from . import distributed
from ._common import TrainLoop, gradient_step, resolve_encoder
from .mad_embedding import observation_stats
from .configs import GCSLConfig

KIND = "gcsl"


class HindsightSampler:
    """Relabelled samples (s_t, a_t, g = s_{t+k}, h = k) of eq. 2.39, vectorised over the batch."""

    def __init__(self, dataset: Dataset, steps: np.ndarray, horizon: int, rng: np.random.Generator) -> None:
        if len(steps) == 0:
            raise BadInput(f"{dataset.source or 'dataset'}: no transitions to relabel")
        self.steps = np.asarray(steps, dtype=np.int64)
        ep = dataset.step_episode()[self.steps]
        self.obs = self.steps + ep  # observation index of s_t
        self.remaining = dataset.episode_lengths[ep] - (self.steps - dataset.step_offsets[ep])  # T_e − t >= 1
        self.horizon, self.rng = int(horizon), rng

    def sample(self, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Indices (obs of s_t, step of a_t, obs of g) and the horizon h = k, each of shape (batch,)."""
        j = self.rng.integers(len(self.steps), size=batch)
        k_max = np.minimum(self.remaining[j], self.horizon)
        k = 1 + (self.rng.random(batch) * k_max).astype(np.int64)
        return self.obs[j], self.steps[j], self.obs[j] + k, k


class MadAdvantage:
    """The MAD-advantage weights of :class:`GCSLConfig` (goal-conditioned AWR with V = -d):
    w = min(exp(beta * A), w_max), A = d(s_t, g) - d(s_{t+1}, g) - 1, with every observation embedded once."""

    def __init__(self, embedding: Any, dataset: Dataset, beta: float, max_weight: float) -> None:
        check_obs_shape(dataset.obs_shape, embedding.obs_shape, dataset.source or "dataset", f"embedding {embedding.path}")
        self.embedding, self.z = embedding, embedding.embed(dataset.observations)
        self.beta, self.max_weight = float(beta), float(max_weight)

    def advantage(self, s_i: np.ndarray, g_i: np.ndarray) -> np.ndarray:
        """A of the samples whose s_t is observation ``s_i`` (so s_{t+1} is ``s_i + 1``) and whose goal is ``g_i``."""
        d = self.embedding.distance_z
        return d(self.z[s_i], self.z[g_i]) - d(self.z[s_i + 1], self.z[g_i]) - 1.0

    def __call__(self, s_i: np.ndarray, g_i: np.ndarray) -> np.ndarray:
        return np.minimum(np.exp(np.minimum(self.beta * self.advantage(s_i, g_i), 50.0)), self.max_weight).astype(np.float32)


def train_gcsl(dataset: Dataset, out: str | os.PathLike, config: GCSLConfig | None = None, *, resume: bool = False,
               overwrite: bool = False, progress: bool = True) -> RunDir:
    """Fit a GCSL (or, with ``config.tvp``, GCSL-TVP) policy offline; write the run directory. With ``resume``,
    continue an unfinished run at ``out`` from its checkpoint (:class:`madrep.train._common.TrainLoop`)."""
    cfg = config or GCSLConfig()
    check_config(cfg)
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
    horizon = int(cfg.horizon) if cfg.horizon else int(dataset.episode_lengths.max())
    dist = distributed.from_env()
    device = resolve_device(cfg.device, local_rank=dist.local_rank)
    check_amp(cfg.amp, device)
    set_threads(cfg.threads)
    distributed.start(dist, device)
    cfg = replace(cfg, world_size=dist.world_size)
    rng = seed_everything(cfg.seed)
    spec = action_spec(dataset)
    train_eps, hold_eps = split_episodes(dataset.n_episodes, cfg.holdout, rng)
    train_steps, hold_steps = episode_steps(dataset, train_eps), episode_steps(dataset, hold_eps)
    obs = dataset.observations.reshape(len(dataset.observations), -1)  # numpy (maybe memory-mapped): batches are gathered from it
    A = action_array(dataset)
    encoder = resolve_encoder(cfg.encoder, cfg.augment, dataset.obs_shape, "gcsl", dataset.source or "dataset")
    arch = {"hidden": list(cfg.hidden), "obs_dim": int(obs.shape[1]), "horizon": horizon, "encoder": encoder}
    if encoder in FRAME_ENCODERS:
        arch.update(obs_shape=list(dataset.obs_shape), augment=cfg.augment, obs_dim=FRAME_FEATURES)
        mean, std = None, None
    else:  # per-coordinate statistics of the training observations, read in chunks (never a float copy of the dataset)
        stats = observation_stats(obs, rows=train_steps + dataset.step_episode()[train_steps])
        mean, std = torch.as_tensor(stats["mean"], dtype=torch.float32), torch.as_tensor(stats["std"], dtype=torch.float32).clamp_min(1e-3)
    policy = GCSLPolicy(
        arch["obs_dim"], spec.dim, spec.discrete, tuple(cfg.hidden), cfg.tvp, horizon, obs_mean=mean, obs_std=std,
        a_low=None if spec.discrete else torch.tensor(spec.low), a_high=None if spec.discrete else torch.tensor(spec.high),
        encoder=policy_encoder(arch), obs_shape=dataset.obs_shape,
    ).to(device)
    weigh = None
    if cfg.embedding:
        from madrep.load import load_embedding

        weigh = MadAdvantage(load_embedding(cfg.embedding), dataset, cfg.advantage_beta, cfg.advantage_max_weight)
    run = distributed.open_run(dist, out, kind=KIND, config=asdict(replace(cfg, horizon=horizon)), dataset=dataset,
                               seed=cfg.seed, resume=resume, overwrite=overwrite,
                               extra={"action_spec": spec.to_dict(), "obs_shape": list(dataset.obs_shape), "tvp": bool(cfg.tvp),
                                      "arch": arch,
                                      "device": describe(device), "global_batch": cfg.batch_size * dist.world_size,
                                      **({"embedding": weigh.embedding.identity} if weigh is not None else {})})
    ddp = distributed.wrap(policy, dist, device)
    val_rng = np.random.default_rng([cfg.seed, 7])
    sampler = HindsightSampler(dataset, train_steps, horizon, rng)
    distributed.rank_stream(rng, cfg.seed, dist)  # each rank its own relabelled samples
    val_sampler = HindsightSampler(dataset, hold_steps, horizon, val_rng) if len(hold_steps) else None
    val_batch = val_sampler.sample(4096) if val_sampler is not None else None
    opt = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    from tqdm import tqdm

    def batch_loss(b, module: torch.nn.Module = policy) -> tuple[torch.Tensor, torch.Tensor]:
        s_i, a_i, g_i, h = b  # numpy indices: gather on the CPU, move only the batch
        f32 = torch.float32 if policy.encoder is None else None  # frames stay uint8 up to the encoder
        with autocast(device, cfg.amp):
            out_ = module(as_tensor(obs[s_i], device, f32), as_tensor(obs[g_i], device, f32), as_tensor(h, device) if cfg.tvp else None)
        w = None if weigh is None else as_tensor(weigh(s_i, g_i), device)
        return gcsl_loss(policy, out_.float(), as_tensor(A[a_i], device), cfg.continuous_loss, w), out_

    def validate() -> dict[str, float]:
        if val_batch is None:
            return {}
        policy.eval()  # no augmentation, BatchNorm in inference mode
        with torch.no_grad():
            loss_, out_ = batch_loss(val_batch)
        policy.train()
        res = {"val_loss": float(loss_)}
        if spec.discrete:
            res["val_accuracy"] = float((out_.argmax(-1).cpu() == torch.as_tensor(A[val_batch[1]])).float().mean())
        return res

    parts = {"policy": policy, "opt": opt, "rng": rng}
    loop = TrainLoop(run, cfg.steps, cfg.checkpoint_every, resume=resume, dist=dist, device=device)
    start = loop.restore(parts, reseed=lambda step: distributed.rank_stream(rng, cfg.seed, dist, step))
    bar = tqdm(total=cfg.steps, initial=start, desc="train-gcsl-tvp" if cfg.tvp else "train-gcsl", disable=not progress or not dist.is_main,
               leave=False)
    with loop:
        for step in loop.steps(start + 1, cfg.steps, lambda: parts):
            loss, _ = batch_loss(sampler.sample(cfg.batch_size), ddp)
            gradient_step(opt, loss, step, bar)
            if step % cfg.log_every == 0 or step == cfg.steps:
                run.log_metrics({"step": step, "loss": loss.item(), **validate()})
                bar.set_postfix(loss=f"{loss.item():.4g}")
    bar.close()
    sha = run.save_weights(state_dict_cpu(policy))
    summary = {"train_loss": loss.item(), **validate(), "horizon": horizon, "tvp": bool(cfg.tvp),
               "n_train_transitions": int(len(train_steps)), "n_heldout_transitions": int(len(hold_steps)),
               "world_size": dist.world_size, "device": describe(device)}
    run.write_summary(summary, weights={"model.safetensors": sha})
    if dist.is_main:
        (run.path / CHECKPOINT).unlink(missing_ok=True)
    dist.barrier()
    return run


def format_gcsl_summary(summary: dict) -> str:
    """One line: train and held-out loss (and accuracy) of a GCSL run."""
    extra = f", held-out loss {summary['val_loss']:.4g}" if "val_loss" in summary else ""
    acc = f", held-out accuracy {summary['val_accuracy']:.3f}" if "val_accuracy" in summary else ""
    return f"{'GCSL-TVP' if summary['tvp'] else 'GCSL'}: train loss {summary['train_loss']:.4g}{extra}{acc} (H = {summary['horizon']})"
