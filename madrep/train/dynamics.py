"""``madrep train-dynamics``: the latent transition model ρ_ζ(φ(s), a) ≈ φ(s') with φ frozen (§8.1.1, §8.2.3).

The embedding φ is taken from a MAD embedding run and never trained here; every observation of the
dataset is embedded once, then ρ_ζ is fitted on (φ(s_t), a_t, φ(s_{t+1})) of the training episodes
(eq. 8.7). Held-out episodes give the one- and multi-step prediction errors of ``summary.json``.
The run records the embedding run's path and weights sha256, so a planner can refuse a dynamics run
that was trained on another embedding.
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
from madrep.device import autocast, check_amp, describe, resolve_device, state_dict_cpu
from madrep.errors import BadInput
from madrep.load import Embedding, load_embedding
from madrep.models.dynamics import TransitionModel, transition_loss
from madrep.runs import CHECKPOINT, RunDir, check_obs_shape, seed_everything, set_threads
from madrep.tables import format_table

from . import distributed
from ._common import TrainLoop, gradient_step
from .configs import DynamicsConfig

KIND = "dynamics"


# ---------------------------------------------------------------------------- errors
@torch.no_grad()
def multistep_errors(model: TransitionModel, embedding: Embedding, Z: torch.Tensor, A: torch.Tensor, dataset: Dataset,
                     steps: np.ndarray, horizons: tuple[int, ...]) -> dict[str, float]:
    """k-step latent prediction errors along held-out trajectories, for every k in ``horizons``.

    From every step s_t with t + k <= T_e, unroll ρ_ζ with the recorded actions a_t..a_{t+k−1} and
    compare with φ(s_{t+k}): ``mse_k`` (squared L2, the units of eq. 8.7), ``dist_k`` (the head's
    d(ẑ, z), in estimated actions) and ``copy_mse_k`` (error of predicting no change, for scale).
    """
    out: dict[str, float] = {}
    if len(steps) == 0:
        return out
    ep = dataset.step_episode()[steps]
    t = steps - dataset.step_offsets[ep]
    remaining = dataset.episode_lengths[ep] - t  # steps left in the episode from s_t
    dev = Z.device
    obs_i = torch.as_tensor(steps + ep, device=dev)
    for k in horizons:
        ok = remaining >= k
        if not ok.any():
            continue
        s_i = torch.as_tensor(steps[ok], device=dev)
        o_i = obs_i[torch.as_tensor(ok, device=dev)]
        z = Z[o_i]
        for j in range(k):
            z = model(z, A[s_i + j])
        target = Z[o_i + k]
        out[f"mse_{k}"] = float((z - target).square().sum(-1).mean())
        out[f"dist_{k}"] = float(embedding.distance_t(z, target).mean())
        out[f"copy_mse_{k}"] = float((Z[o_i] - target).square().sum(-1).mean())
    return out


# ---------------------------------------------------------------------------- training
def train_dynamics(dataset: Dataset, out: str | os.PathLike, config: DynamicsConfig, *, resume: bool = False,
                   overwrite: bool = False, progress: bool = True) -> RunDir:
    """Fit rho_zeta on a dataset over the frozen embedding ``config.embedding`` (eq. 8.7); write the run directory.
    With ``resume``, continue an unfinished run at ``out`` from its checkpoint (:class:`madrep.train._common.TrainLoop`)."""
    cfg = config
    check_config(cfg)
    if not cfg.embedding:
        raise BadInput("embedding: a train-embedding run directory is required (--embedding RUN)")
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
    dist = distributed.from_env()
    device = resolve_device(cfg.device, local_rank=dist.local_rank)
    check_amp(cfg.amp, device)
    set_threads(cfg.threads)
    distributed.start(dist, device)
    cfg = replace(cfg, world_size=dist.world_size)
    embedding = load_embedding(cfg.embedding, device=device)
    spec = action_spec(dataset)
    rng = seed_everything(cfg.seed)
    check_obs_shape(dataset.obs_shape, embedding.obs_shape, dataset.source or "dataset", f"embedding {cfg.embedding}")
    Z = embedding.embed_t(dataset.observations)  # (N + E, D) latents, on the device: phi is frozen
    A = torch.as_tensor(action_array(dataset)).to(device)
    train_eps, hold_eps = split_episodes(dataset.n_episodes, cfg.holdout, rng)
    train_steps, hold_steps = episode_steps(dataset, train_eps), episode_steps(dataset, hold_eps)
    obs_idx = torch.as_tensor(dataset.step_obs_index()).to(device)
    z_train = Z[obs_idx[torch.as_tensor(train_steps)]]
    model = TransitionModel(
        Z.shape[1], spec.dim, spec.discrete, cfg.hidden, cfg.activation,
        z_mean=z_train.mean(0), z_std=z_train.std(0).clamp_min(1e-3),
        a_low=None if spec.discrete else torch.tensor(spec.low), a_high=None if spec.discrete else torch.tensor(spec.high),
    ).to(device)
    run = distributed.open_run(dist, out, kind=KIND, config=asdict(cfg), dataset=dataset, seed=cfg.seed,
                               resume=resume, overwrite=overwrite, extra={"embedding": embedding.identity, "action_spec": spec.to_dict(),
                                                           "latent_dim": int(Z.shape[1]), "obs_shape": list(dataset.obs_shape),
                                                           "arch": {"hidden": list(cfg.hidden),
                                                                    "activation": cfg.activation},
                                                           "device": describe(device), "global_batch": cfg.batch_size * dist.world_size})
    ddp = distributed.wrap(model, dist, device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    train_steps_t = torch.as_tensor(train_steps)
    gen = torch.Generator().manual_seed(distributed.rank_seed(cfg.seed, dist))  # each rank its own stream
    parts = {"model": model, "opt": opt, "gen": gen}
    loop = TrainLoop(run, cfg.steps, cfg.checkpoint_every, resume=resume, dist=dist, device=device)
    start = loop.restore(parts, reseed=lambda step: gen.manual_seed(distributed.rank_seed(cfg.seed + step, dist)))
    from tqdm import tqdm

    bar = tqdm(total=cfg.steps, initial=start, desc="train-dynamics", disable=not progress or not dist.is_main, leave=False)
    with loop:
        for step in loop.steps(start + 1, cfg.steps, lambda: parts):
            i = train_steps_t[torch.randint(len(train_steps_t), (cfg.batch_size,), generator=gen)].to(device)
            o = obs_idx[i]
            with autocast(device, cfg.amp):
                loss = transition_loss(ddp(Z[o], A[i]).float(), Z[o + 1])
            gradient_step(opt, loss, step, bar)
            if step % cfg.log_every == 0 or step == cfg.steps:
                model.eval()
                val = multistep_errors(model, embedding, Z, A, dataset, hold_steps, (1,))
                model.train()
                run.log_metrics({"step": step, "loss": loss.item(), "val_mse_1": val.get("mse_1", float("nan"))})
                bar.set_postfix(loss=f"{loss.item():.4g}")
    bar.close()
    model.eval()
    errors = multistep_errors(model, embedding, Z, A, dataset, hold_steps if len(hold_steps) else train_steps, tuple(cfg.eval_horizons))
    sha = run.save_weights(state_dict_cpu(model))
    summary = {
        "world_size": dist.world_size, "device": describe(device),
        "train_loss": loss.item(),
        **{f"val_{k}": v for k, v in errors.items()},
        "n_train_transitions": int(len(train_steps)),
        "n_heldout_transitions": int(len(hold_steps)),
        "heldout_is_train": bool(len(hold_steps) == 0),
        "latent_dim": int(Z.shape[1]),
    }
    run.write_summary(summary, weights={"model.safetensors": sha})
    if dist.is_main:
        (run.path / CHECKPOINT).unlink(missing_ok=True)
    dist.barrier()
    return run


def format_dynamics_summary(summary: dict[str, Any]) -> str:
    """Aligned table of the k-step latent prediction errors (every k the summary holds)."""
    horizons = sorted(int(key[len("val_mse_"):]) for key in summary if key.startswith("val_mse_"))
    rows = [(k, summary[f"val_mse_{k}"], summary[f"val_copy_mse_{k}"], summary[f"val_dist_{k}"]) for k in horizons]
    table = format_table(rows, ("k", "mse", "copy_mse", "dist"), align="rrrr", rule=False)
    where = "train transitions (no held-out episodes)" if summary.get("heldout_is_train") else f"{summary['n_heldout_transitions']} held-out transitions"
    return f"latent prediction error on {where} (train loss {summary['train_loss']:.4g}):\n" + table
