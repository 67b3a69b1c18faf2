"""Train a Minimum Action Distance embedding phi_theta from trajectories (thesis §7.1.2-7.1.3, §8.1).

``train_embedding(dataset, out, config)`` writes a run directory (madrep.runs) that
``madrep.load_embedding`` reads back. The objective (which pairs, which loss) is a class of
``objectives.py``; this module owns the network, the optimiser, checkpoints and logging.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.samplers import check_pairs
from madrep.device import as_tensor, autocast, check_amp, describe, resolve_device, state_dict_cpu
from madrep.errors import BadInput, RunDirError
from madrep.models import MADNet, build_mad_net, default_bins
from madrep.runs import RunDir, check_obs_shape, seed_everything, set_threads

from . import distributed
from .objectives import OBJECTIVES, DataFacts, PairModel, canonical, resolve_auto
from .configs import EmbeddingConfig

KIND = "embedding"
FEATURE_TABLE_BYTES = 256 << 20  # the MLP's input features of every observation are kept up to this size


def observation_stats(obs: np.ndarray, chunk: int = 1 << 20) -> dict[str, np.ndarray]:
    """Per-coordinate low, high, mean, std of the (flattened) observations, in float64, read in
    chunks (a memory-mapped dataset is never copied whole)."""
    flat = obs.reshape(len(obs), -1)
    n, d = flat.shape
    lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
    s1, s2 = np.zeros(d), np.zeros(d)
    for k in range(0, n, chunk):
        x = flat[k : k + chunk].astype(np.float64)
        lo, hi = np.minimum(lo, x.min(0)), np.maximum(hi, x.max(0))
        s1 += x.sum(0)
    mean = s1 / max(n, 1)
    for k in range(0, n, chunk):
        s2 += np.square(flat[k : k + chunk].astype(np.float64) - mean).sum(0)
    return {"low": lo, "high": hi, "mean": mean, "std": np.sqrt(s2 / max(n, 1))}


def architecture(config: EmbeddingConfig, dataset: Dataset, objective: str, forced: dict[str, Any], by_auto: bool,
                 stats: dict[str, np.ndarray], facts: DataFacts) -> dict[str, Any]:
    """The network's rebuildable description (config.json ``arch``)."""
    cls = OBJECTIVES[objective]
    obs_shape = list(dataset.obs_shape)
    image = len(obs_shape) == 3
    head = forced.get("head") or config.head or cls.head_for(config, facts)
    n = int(np.prod(obs_shape))
    bins = config.bins if config.bins >= 0 else (cls.auto_bins if by_auto and cls.auto_bins is not None else default_bins(n))
    return {
        "obs_shape": obs_shape,
        "obs_dtype": str(dataset.observations.dtype),
        "encoder": "cnn" if image else "mlp",
        "dim": config.dim,
        "hidden": list(config.hidden),
        "bins": 0 if image else bins,
        "head": head,
        "head_groups": config.head_groups or cls.default_head_groups,
        "head_alpha": config.head_alpha,
        "live": [] if image else [bool(x) for x in (stats["high"] - stats["low"] > 1e-6)],
        "scale": 1.0 / 255.0 if dataset.observations.dtype == np.uint8 else 1.0,
    }


def cosine_lr(steps: int, decay: bool) -> Callable[[int], float]:
    """LR multiplier: cosine from 1 to 5 % over ``steps`` (constant 1 without ``decay``)."""
    if not decay:
        return lambda s: 1.0
    return lambda s: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(s, steps) / steps))


class _Evaluator:
    """Exact-MAD quality of the current network on a StateGraph (logged every ``eval_every`` steps)."""

    def __init__(self, graph: Any, device: torch.device) -> None:
        self.obs = as_tensor(np.asarray(graph.observations), device)
        self.true = graph.distances

    @torch.no_grad()
    def __call__(self, net: MADNet) -> dict[str, float]:
        from madrep.metrics import mad_metrics

        was = net.training
        net.eval()
        pred = predicted_matrix(net, self.obs)
        net.train(was)
        return mad_metrics(pred, self.true)


@torch.no_grad()
def predicted_matrix(net: MADNet, obs: torch.Tensor, rows: int = 64) -> np.ndarray:
    """D[a, b] = d(phi(obs_a), phi(obs_b)) for every ordered pair."""
    z = net.embed(obs.float() if obs.dtype != torch.uint8 else obs)
    out = torch.empty(len(z), len(z))
    for k in range(0, len(z), rows):
        out[k : k + rows] = net.head(z[k : k + rows, None, :], z[None, :, :]).float().cpu()
    return out.double().numpy()


def _check_observations(dataset: Dataset, chunk: int = 1 << 20) -> None:
    check_pairs(dataset)
    obs = dataset.observations
    if np.issubdtype(obs.dtype, np.floating):
        flat = obs.reshape(len(obs), -1)
        for k in range(0, len(flat), chunk):  # in chunks: a memory-mapped dataset is not copied whole
            bad = ~np.isfinite(flat[k : k + chunk]).all(1)
            if bad.any():
                raise BadInput(f"{dataset.source or 'dataset'}: observations are not finite (NaN or inf), first at observation {k + int(np.argmax(bad))}")


# --------------------------------------------------------------------------- training
def train_embedding(
    dataset: Dataset,
    out: str | Path,
    config: EmbeddingConfig | None = None,
    *,
    eval_graph: Any | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    stop_at_step: int | None = None,
) -> RunDir:
    """Learn phi_theta on ``dataset`` and write the run directory ``out``.

    ``eval_graph`` (a StateGraph) or ``config.eval_env`` (+ kwargs, exact MAD by
    ``madrep.envs.exact_mad``) logs pearson / spearman / ratio_cv / mse against exact MAD to
    metrics.csv every ``config.eval_every`` steps. ``stop_at_step`` ends early without a
    summary, as an interruption would (the run can then be resumed).
    """
    t_start = time.perf_counter()
    config = config or EmbeddingConfig()
    config.validate()
    dist = distributed.from_env()
    device = resolve_device(config.device, local_rank=dist.local_rank)
    check_amp(config.amp, device)
    _check_observations(dataset)
    set_threads(config.threads)
    distributed.start(dist, device)
    config = replace(config, world_size=dist.world_size)
    name, forced = (None, {}) if config.objective == "auto" else canonical(config.objective)
    facts = DataFacts(dataset, config.graph_min_repeat)
    by_auto = name is None
    objective_name = resolve_auto(config, facts) if by_auto else name
    stats = observation_stats(dataset.observations)
    arch = architecture(config, dataset, objective_name, forced, by_auto, stats, facts)

    if eval_graph is None and config.eval_env is not None:
        import madrep.envs as envs

        from madrep.envs.truth import continuous_truth, is_continuous_env

        kw = dict(config.eval_env_kwargs or {})
        if is_continuous_env(config.eval_env, kw):  # point mazes, continuous one-way world: truth at cell centres
            eval_graph = continuous_truth(config.eval_env, kw)
            if eval_graph.observations is None:
                raise BadInput(f"--eval-env {config.eval_env}: no cell centres to evaluate at during training; use madrep eval mad --at dataset")
        else:
            eval_graph = envs.exact_mad(config.eval_env, **kw)
    evaluator = None
    if eval_graph is not None:
        check_obs_shape(np.asarray(eval_graph.observations).shape[1:], arch["obs_shape"], "eval env", "the embedding being trained")
        evaluator = _Evaluator(eval_graph, device)

    rng = seed_everything(config.seed)
    objective = OBJECTIVES[objective_name](config, dataset, rng, facts)
    run = distributed.open_run(
        dist, out, kind=KIND, config=asdict(config), dataset=dataset, seed=config.seed, resume=resume, overwrite=overwrite,
        extra={"objective_resolved": objective_name, **facts.record(), "arch": arch,
               "input_stats": {k: v.tolist() for k, v in stats.items()}, "device": describe(device),
               "global_batch": config.batch * dist.world_size},
    )

    net = build_mad_net(arch, {k: torch.as_tensor(v, dtype=torch.float32) for k, v in stats.items()}).to(device)
    if arch["encoder"] == "mlp":
        flat = lambda x: net.encoder.features(x.reshape(len(x), -1).float())  # noqa: E731
        obs = dataset.observations
        if len(obs) * net.encoder.features.out_dim * 4 <= FEATURE_TABLE_BYTES:  # fixed features: once for the dataset
            with torch.no_grad():
                chunk = 1 << 18
                table = torch.cat([flat(as_tensor(obs[k : k + chunk], device)) for k in range(0, len(obs), chunk)])
            model = PairModel(net, table, net.encoder.net, None, device)
        else:  # features of the gathered rows only (memory: the batch, not the dataset)
            model = PairModel(net, obs, net.encoder.net, flat, device)
    else:
        model = PairModel(net, dataset.observations, net.encoder, None, device)
    try:
        info = objective.setup(net)
    except BadInput:  # refused before training: leave no half-made run behind
        if not resume:
            run.discard()
        raise
    distributed.rank_stream(rng, config.seed, dist)
    step_fn = distributed.wrap(_Step(net, objective, model, device, config.amp), dist, device)

    opt = torch.optim.AdamW(net.parameters(), lr=config.lr or objective.default_lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, cosine_lr(config.steps, config.lr_decay))

    start_step, elapsed = 0, 0.0
    if resume:
        if (run.path / "summary.json").exists():
            raise RunDirError(f"{run.path}: run already finished (summary.json exists); nothing to resume")
        ck = run.load_checkpoint()
        if ck is not None:
            try:
                net.load_state_dict(ck["net"])
                opt.load_state_dict(ck["opt"])
                sched.load_state_dict(ck["sched"])
                start_step, elapsed = int(ck["step"]), float(ck["elapsed"])
                mine = _rank_state(ck, dist.rank)  # this rank's streams, if the checkpoint's world had it
                objective.load_state_dict(mine["objective"] if mine else ck["objective"])
                if mine:
                    rng.bit_generator.state = json.loads(mine["rng"])
                    torch.set_rng_state(mine["torch_rng"])
                else:
                    distributed.rank_stream(rng, config.seed, dist, start_step)
            except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as e:
                what = f"missing {e}" if isinstance(e, KeyError) else str(e).splitlines()[0][:120]
                raise RunDirError(f"{run.path / 'checkpoint.pt'}: not a checkpoint of this run ({type(e).__name__}: {what}); "
                                  "rerun with --overwrite") from None
            run.truncate_metrics(start_step)

    def save_checkpoint(step: int) -> None:
        ranks = dist.gather({"objective": _cpu(objective.state_dict()), "rng": json.dumps(rng.bit_generator.state),
                             "torch_rng": torch.get_rng_state()})
        if ranks is None:
            return
        run.save_checkpoint({
            "net": state_dict_cpu(net), "opt": _cpu(opt.state_dict()), "sched": sched.state_dict(), **ranks[0],
            "ranks": ranks[1:], "world_size": dist.world_size,
            "step": step, "elapsed": elapsed + (time.perf_counter() - t0) - eval_time,
        })

    from tqdm import tqdm

    bar = tqdm(total=config.steps, initial=start_step, disable=not progress or not sys.stderr.isatty() or not dist.is_main,
               desc="train-embedding", unit="step")
    t0 = time.perf_counter()
    setup_s = t0 - t_start  # pair samplers, graphs, observation groups
    t_last, step_last = t0, start_step
    eval_time = 0.0  # excluded from time_s / train_time_s
    # the loss sum and the first non-finite step stay on the device: read (a sync on CUDA) only at logging,
    # checkpoints and the end, before anything is evaluated or saved
    loss_sum, loss_n = torch.zeros((), dtype=torch.float64, device=device), 0
    diverged = torch.full((), -1, dtype=torch.int64, device=device)
    diverged_loss = torch.zeros((), device=device)

    def check_finite() -> None:
        if int(diverged) >= 0:
            raise BadInput(f"training diverged: loss is {float(diverged_loss)} at step {int(diverged)} (try a smaller --lr)")

    last_metrics: dict[str, float] = {}
    logged: dict[str, Any] = {}
    b = config.batch
    for step in range(start_step + 1, config.steps + 1):
        loss, logged = step_fn(step)
        first = (diverged < 0) & ~torch.isfinite(loss)
        diverged = torch.where(first, step, diverged)
        diverged_loss = torch.where(first, loss.detach(), diverged_loss)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        loss_sum += loss.detach()  # float64 on the device, as a Python float sum of the float32 losses
        loss_n += 1
        bar.update(1)

        if step % config.eval_every == 0 or step == config.steps:
            check_finite()
            now = time.perf_counter()
            dt = max(now - t_last, 1e-9)
            row: dict[str, Any] = {
                "step": step,
                "time_s": elapsed + (now - t0) - eval_time,
                "loss": dist.mean(float(loss_sum) / max(loss_n, 1), device),
                "steps_per_s": (step - step_last) / dt,
                "pairs_per_s": (step - step_last) * b * objective.pairs_per_step * dist.world_size / dt,
                "lr": sched.get_last_lr()[0],
                **{k: float(v) for k, v in logged.items()},  # the last step's (tensors: read here, not every step)
            }
            if evaluator is not None and dist.is_main:
                te = time.perf_counter()
                last_metrics = evaluator(net)
                eval_time += time.perf_counter() - te
                row.update({k: last_metrics[k] for k in ("pearson", "spearman", "ratio_cv", "mse")})
                bar.set_postfix(pearson=f"{last_metrics['pearson']:.3f}", ratio_cv=f"{last_metrics['ratio_cv']:.3f}")
            run.log_metrics(row)
            loss_sum, loss_n = torch.zeros_like(loss_sum), 0
            t_last, step_last = time.perf_counter(), step
        if step % config.checkpoint_every == 0 and step < config.steps:
            check_finite()
            save_checkpoint(step)
        if stop_at_step is not None and step >= stop_at_step:
            bar.close()
            check_finite()
            return run
    bar.close()
    check_finite()
    elapsed += time.perf_counter() - t0 - eval_time
    objective.finalize(net)  # e.g. stitch: back from scaled training targets to steps
    sha = run.save_weights(state_dict_cpu(net))
    summary: dict[str, Any] = {
        "steps": config.steps,
        "train_time_s": elapsed,  # excludes --eval-env evaluations
        "setup_s": setup_s,
        "objective": objective_name,
        "head": arch["head"],
        "final_loss": float(loss.detach()) if config.steps > start_step else None,
        **info,
    }
    cap = objective.distance_cap()
    if cap is not None:
        summary["distance_cap"] = float(cap)  # load_embedding clamps every distance to it
    if evaluator is not None:
        summary.update({f"eval_{k}": v for k, v in last_metrics.items()})
    summary.update(world_size=dist.world_size, global_batch=b * dist.world_size, device=describe(device))
    run.write_summary(summary, weights={"model.safetensors": sha})
    if dist.is_main:
        (run.path / "checkpoint.pt").unlink(missing_ok=True)
    dist.barrier()
    return run


class _Step(torch.nn.Module):
    """One step's loss as a module call, so that DistributedDataParallel sees the forward that precedes
    each backward (the objective samples its pairs and runs phi and d inside)."""

    def __init__(self, net: MADNet, objective: Any, model: PairModel, device: torch.device, amp: bool) -> None:
        super().__init__()
        self.net, self.objective, self.model, self.device, self.amp = net, objective, model, device, amp

    def forward(self, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        with autocast(self.device, self.amp):
            loss, logged = self.objective.loss(self.model, self.objective.config.batch, step)
        return loss.float(), logged


def _cpu(state: Any) -> Any:
    """A (nested) state dict with every tensor on the CPU (checkpoints load on any device)."""
    if torch.is_tensor(state):
        return state.detach().cpu()
    if isinstance(state, dict):
        return {k: _cpu(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(_cpu(v) for v in state)
    return state


def _rank_state(ck: dict[str, Any], rank: int) -> dict[str, Any] | None:
    """Rank ``rank``'s sampler streams in a checkpoint (rank 0: the top level; older checkpoints: rank 0 only)."""
    if rank == 0:
        return {"objective": ck["objective"], "rng": ck["rng"], "torch_rng": ck["torch_rng"]}
    others = ck.get("ranks") or []
    return others[rank - 1] if rank - 1 < len(others) else None
