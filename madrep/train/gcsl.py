"""``madrep train-gcsl``: offline GCSL and GCSL-TVP with hindsight relabelling (thesis eq. 2.39, §8.2.4).

Every sub-trajectory of the dataset is a successful demonstration of reaching its last state: a
sample is (s_t, a_t, g = s_{t+k}, h = k) with 1 <= k <= min(H, T_e − t) inside one episode. The
policy π_θ(a | s, g) (GCSL) or π_θ(a | s, g, h) (GCSL-TVP) is fitted by maximum likelihood.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.errors import BadInput, RunDirError
from madrep.models.policy import CONTINUOUS_LOSSES, GCSLConfig, GCSLPolicy, gcsl_loss
from madrep.runs import RunDir, seed_everything, set_threads
from madrep.train.dynamics import ActionSpec, action_spec, action_tensor, episode_steps, split_episodes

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


def train_gcsl(dataset: Dataset, out: str | os.PathLike, config: GCSLConfig | None = None, *, seed: int = 0,
               threads: int | None = 1, overwrite: bool = False, progress: bool = True,
               log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit a GCSL (or, with ``config.tvp``, GCSL-TVP) policy offline; write the run; return its summary."""
    cfg = config or GCSLConfig()
    if cfg.steps < 1 or cfg.batch_size < 1:
        raise BadInput(f"steps and batch_size must be >= 1 (got {cfg.steps}, {cfg.batch_size})")
    if cfg.continuous_loss not in CONTINUOUS_LOSSES:
        raise BadInput(f"continuous_loss must be one of {', '.join(CONTINUOUS_LOSSES)}, got {cfg.continuous_loss!r}")
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
    horizon = int(cfg.horizon) if cfg.horizon else int(dataset.episode_lengths.max())
    if horizon < 1:
        raise BadInput(f"--horizon must be >= 1, got {cfg.horizon}")
    set_threads(threads)
    rng = seed_everything(seed)
    spec = action_spec(dataset)
    train_eps, hold_eps = split_episodes(dataset.n_episodes, cfg.holdout, rng)
    train_steps, hold_steps = episode_steps(dataset, train_eps), episode_steps(dataset, hold_eps)
    obs = torch.as_tensor(dataset.observations.reshape(len(dataset.observations), -1).astype(np.float32))
    A = action_tensor(dataset)
    train_obs = obs[torch.as_tensor(train_steps + dataset.step_episode()[train_steps])]
    policy = GCSLPolicy(
        obs.shape[1], spec.dim, spec.discrete, tuple(cfg.hidden), cfg.tvp, horizon,
        obs_mean=train_obs.mean(0), obs_std=train_obs.std(0).clamp_min(1e-3),
        a_low=None if spec.discrete else torch.tensor(spec.low), a_high=None if spec.discrete else torch.tensor(spec.high),
    )
    run = RunDir.create(out, kind=KIND, config={**cfg.to_dict(), "horizon": horizon, "threads": threads}, dataset=dataset,
                        seed=seed, overwrite=overwrite,
                        extra={"action_spec": spec.to_dict(), "obs_shape": list(dataset.obs_shape), "tvp": bool(cfg.tvp),
                               "arch": {"hidden": list(cfg.hidden), "obs_dim": int(obs.shape[1]), "horizon": horizon}})
    sampler = HindsightSampler(dataset, train_steps, horizon, rng)
    val_sampler = HindsightSampler(dataset, hold_steps, horizon, np.random.default_rng([seed, 7])) if len(hold_steps) else None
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
    if log is not None:
        extra = f", held-out loss {summary['val_loss']:.4g}" if "val_loss" in summary else ""
        acc = f", held-out accuracy {summary['val_accuracy']:.3f}" if "val_accuracy" in summary else ""
        log(f"{'GCSL-TVP' if cfg.tvp else 'GCSL'}: train loss {summary['train_loss']:.4g}{extra}{acc} (H = {horizon})")
    return summary


@dataclass
class GCSLRun:
    """A loaded GCSL / GCSL-TVP policy with its action space."""

    path: Path
    policy: GCSLPolicy
    action_spec: ActionSpec
    obs_shape: tuple[int, ...]
    tvp: bool
    horizon: int
    config: dict[str, Any]

    @torch.no_grad()
    def act(self, obs: np.ndarray, goal: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """Greedy actions for batches of observations, goals and (TVP) remaining horizons."""
        s = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
        g = torch.as_tensor(np.asarray(goal, dtype=np.float32).reshape(len(goal), -1))
        ht = None
        if self.tvp:
            hh = np.ones(len(obs)) * self.horizon if h is None else np.asarray(h, dtype=np.float64)
            ht = torch.as_tensor(np.clip(hh, 1, self.horizon).astype(np.float32))
        return self.policy.act(s, g, ht).numpy()


def load_gcsl(run_dir: str | os.PathLike) -> GCSLRun:
    """Load a finished ``train-gcsl`` run (weights checked against their sha256; no code executed)."""
    run = RunDir.open(run_dir, KIND)
    cfg = run.read_config()
    try:
        spec = ActionSpec.from_dict(cfg["action_spec"])
        arch = cfg["arch"]
        policy = GCSLPolicy(int(arch["obs_dim"]), spec.dim, spec.discrete, tuple(arch["hidden"]), bool(cfg["tvp"]), int(arch["horizon"]))
    except (KeyError, TypeError, ValueError) as e:
        raise RunDirError(f"{run.path / 'config.json'}: malformed gcsl config ({e})") from None
    run.load_into(policy)
    policy.eval().requires_grad_(False)
    return GCSLRun(run.path, policy, spec, tuple(cfg.get("obs_shape") or ()), bool(cfg["tvp"]), int(arch["horizon"]), cfg)
