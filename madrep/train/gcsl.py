"""``madrep train-gcsl``: offline GCSL and GCSL-TVP with hindsight relabelling (thesis eq. 2.39, §8.2.4).

Every sub-trajectory of the dataset is a successful demonstration of reaching its last state: a
sample is (s_t, a_t, g = s_{t+k}, h = k) with 1 <= k <= min(H, T_e − t) inside one episode. The
policy π_θ(a | s, g) (GCSL) or π_θ(a | s, g, h) (GCSL-TVP) is fitted by maximum likelihood.
"""
from __future__ import annotations

import os
from dataclasses import asdict, replace

import numpy as np
import torch

from madrep.config import check_config
from madrep.data.actions import action_array, action_spec
from madrep.data.dataset import Dataset
from madrep.data.samplers import episode_steps, split_episodes
from madrep.errors import BadInput
from madrep.models.policy import GCSLPolicy, gcsl_loss
from madrep.runs import RunDir, seed_everything, set_threads

from ._common import check_loss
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


def train_gcsl(dataset: Dataset, out: str | os.PathLike, config: GCSLConfig | None = None, *, overwrite: bool = False,
               progress: bool = True) -> RunDir:
    """Fit a GCSL (or, with ``config.tvp``, GCSL-TVP) policy offline; write the run directory."""
    cfg = config or GCSLConfig()
    check_config(cfg)
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
    horizon = int(cfg.horizon) if cfg.horizon else int(dataset.episode_lengths.max())
    set_threads(cfg.threads)
    rng = seed_everything(cfg.seed)
    spec = action_spec(dataset)
    train_eps, hold_eps = split_episodes(dataset.n_episodes, cfg.holdout, rng)
    train_steps, hold_steps = episode_steps(dataset, train_eps), episode_steps(dataset, hold_eps)
    obs = torch.as_tensor(dataset.observations.reshape(len(dataset.observations), -1).astype(np.float32))
    A = torch.as_tensor(action_array(dataset))
    train_obs = obs[torch.as_tensor(train_steps + dataset.step_episode()[train_steps])]
    policy = GCSLPolicy(
        obs.shape[1], spec.dim, spec.discrete, tuple(cfg.hidden), cfg.tvp, horizon,
        obs_mean=train_obs.mean(0), obs_std=train_obs.std(0).clamp_min(1e-3),
        a_low=None if spec.discrete else torch.tensor(spec.low), a_high=None if spec.discrete else torch.tensor(spec.high),
    )
    run = RunDir.create(out, kind=KIND, config=asdict(replace(cfg, horizon=horizon)), dataset=dataset,
                        seed=cfg.seed, overwrite=overwrite,
                        extra={"action_spec": spec.to_dict(), "obs_shape": list(dataset.obs_shape), "tvp": bool(cfg.tvp),
                               "arch": {"hidden": list(cfg.hidden), "obs_dim": int(obs.shape[1]), "horizon": horizon}})
    sampler = HindsightSampler(dataset, train_steps, horizon, rng)
    val_sampler = HindsightSampler(dataset, hold_steps, horizon, np.random.default_rng([cfg.seed, 7])) if len(hold_steps) else None
    val_batch = val_sampler.sample(4096) if val_sampler is not None else None
    opt = torch.optim.AdamW(policy.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    from tqdm import tqdm

    def batch_loss(b) -> tuple[torch.Tensor, torch.Tensor]:
        s_i, a_i, g_i, h = (torch.as_tensor(x) for x in b)
        out_ = policy(obs[s_i], obs[g_i], h if cfg.tvp else None)
        return gcsl_loss(policy, out_, A[a_i], cfg.continuous_loss), out_

    def validate() -> dict[str, float]:
        if val_batch is None:
            return {}
        with torch.no_grad():
            loss_, out_ = batch_loss(val_batch)
            res = {"val_loss": float(loss_)}
            if spec.discrete:
                res["val_accuracy"] = float((out_.argmax(-1) == A[torch.as_tensor(val_batch[1])]).float().mean())
        return res

    bar = tqdm(range(1, cfg.steps + 1), desc="train-gcsl-tvp" if cfg.tvp else "train-gcsl", disable=not progress, leave=False)
    for step in bar:
        loss, _ = batch_loss(sampler.sample(cfg.batch_size))
        check_loss(loss, step)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % cfg.log_every == 0 or step == cfg.steps:
            run.log_metrics({"step": step, "loss": loss.item(), **validate()})
            bar.set_postfix(loss=f"{loss.item():.4g}")
    sha = run.save_weights(policy.state_dict())
    summary = {"train_loss": loss.item(), **validate(), "horizon": horizon, "tvp": bool(cfg.tvp),
               "n_train_transitions": int(len(train_steps)), "n_heldout_transitions": int(len(hold_steps))}
    run.write_summary(summary, weights={"model.safetensors": sha})
    return run


def format_gcsl_summary(summary: dict) -> str:
    """One line: train and held-out loss (and accuracy) of a GCSL run."""
    extra = f", held-out loss {summary['val_loss']:.4g}" if "val_loss" in summary else ""
    acc = f", held-out accuracy {summary['val_accuracy']:.3f}" if "val_accuracy" in summary else ""
    return f"{'GCSL-TVP' if summary['tvp'] else 'GCSL'}: train loss {summary['train_loss']:.4g}{extra}{acc} (H = {summary['horizon']})"
