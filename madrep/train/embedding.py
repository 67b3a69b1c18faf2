"""Train a Minimum Action Distance embedding phi_theta from trajectories (thesis §7.1.2-7.1.3, §8.1).

``train_embedding(dataset, out, config)`` writes a run directory (madrep.runs) that
``madrep.load_embedding`` reads back.
"""
from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.samplers import (
    GraphPairSampler,
    PairSampler,
    PrioritizedPairSampler,
    TransitionSampler,
    action_coverage,
    aggregate_observations,
    check_pairs,
    repeat_ratio,
    transition_graph,
)
from madrep.errors import BadInput, RunDirError
from madrep.models import HEADS, MADNet, build_mad_net, default_bins
from madrep.runs import RunDir, check_obs_shape, seed_everything, set_threads

from .objectives import loss_graph, loss_thesis_ch7, loss_thesis_ch8, qrl_objective

KIND = "embedding"
OBJECTIVES = ("auto", "graph", "qrl", "thesis-ch8", "thesis-ch7", "thesis-ch7-wide")


@dataclass
class EmbeddingConfig:
    """Options of ``train_embedding``. Objectives (d = d(phi(s_i), phi(s_j)), d_TD = j - i):

    thesis-ch8       L = E_pairs[(d - d_TD)^2 / d_TD^2] + E_pairs[max(0, d - d_TD)^2 / d_TD^2]
                     (eqs. 8.2, 8.3), pairs drawn by PER on the violation (§8.2.2), L1 head.
    thesis-ch7       L = E_pairs[gamma^d_TD (d - d_TD)^2] + E_(s,s')[max(0, d(s, s') - 1)^2]
                     (eqs. 7.9, 7.10) with an Lp norm head (eq. 7.7: learns min(d(s,s'), d(s',s))).
    thesis-ch7-wide  the same with the asymmetric Wide Norm head (eqs. 7.11, 7.12).
    graph            L = E_(u,v)[(d - t)^2 / t] (+ max(0, d_far - d)^2 / d_far where no path),
                     t = shortest path over the dataset's observed transitions (BFS) between the
                     nodes of two observations: nodes are exact observations (hashed) when they
                     repeat, else groups of noisy observations of one state found by density
                     (madrep.data.samplers.aggregate_observations); each node is fed to phi
                     through its own observations, so phi answers for unseen ones.
    qrl              max E_(s,g)[-softplus(offset - d(s, g))] s.t. E_(s,s')[relu(d(s,s') - 1)^2] <= eps^2
                     (Lagrange multiplier), for data whose observations never repeat.
    auto (default)   graph when at least ``graph_min_repeat`` of the observations repeat or the
                     observations form credible groups, and the data tried at least
                     ``graph_min_coverage`` of the (state, action) pairs; thesis-ch8 with raw
                     inputs (no radial-basis bins) when they repeat but coverage is sparse (e.g.
                     100 walks of 50 steps on the 40x40 GridWorld: Pearson 0.998 against 0.46
                     for graph) and when nothing repeats or groups (continuous states: on 100
                     random FetchReach episodes Pearson 0.98 against the gripper distance, qrl 0.79).

    Defaults chosen by measurement (full table in madrep/train/README_API.md): on random-walk
    datasets of EmptyGridWorld, NineRooms0, CorridorMaze, CliffWalking, OneWayMaze and
    KeyDoorGridWorld the default reaches Pearson >= 0.996 and ratio CV <= 0.066 in 3000 steps,
    with and without jitter 0.3; thesis-ch8 gets Pearson 0.07-0.999 (CorridorMaze 0.07), the l1
    head 0.70-0.76 on the asymmetric worlds; the max-mean head with alpha 0.75 and one group fit
    best (NineRooms0 ratio CV 0.056 vs 0.064 for l1 and 0.098 for alpha 0.5 with 8 groups).
    """

    objective: str = "auto"
    head: str = ""  # maxmean | l1 | l2 | widenorm | widenorm-sym; "": maxmean, l1 for thesis-ch8/-ch7, widenorm for -ch7-wide
    dim: int = 64
    head_groups: int = 1  # maxmean: the embedding is split into this many max-mean groups, summed
    head_alpha: float = 0.75  # maxmean / Wide Norm: alpha of the max-mean reduction
    hidden: int = 128
    layers: int = 2
    bins: int = -1  # radial-basis bins per input coordinate; -1: chosen from the observation size
    steps: int = 3000
    batch: int = 512
    lr: float = 0.0  # 0: 3e-3 for graph / qrl, 5e-4 (thesis §8.2.2) for the thesis objectives
    weight_decay: float = 1e-4
    lr_decay: bool = True  # cosine decay of the learning rate to 5 % over the run
    gamma: float = 0.95  # eq. 7.9 weighting
    per_alpha: float = 0.6
    per_beta: float = 0.4
    graph_min_repeat: float = 0.5
    graph_min_coverage: float = 0.9  # auto: below this (state, action) coverage, thesis-ch8 with raw inputs
    graph_max_entries: int = 1 << 24
    graph_power: float = 1.0  # graph loss (d - t)^2 / t^power
    qrl_eps: float = 0.05
    qrl_beta: float = 0.1
    qrl_lagrange_lr: float = 1e-2
    qrl_tie: float = 0.0  # std of a local tie perturbation, in per-coordinate steps (0: off; 0.25 measured no gain)
    eval_every: int = 250
    checkpoint_every: int = 1000
    seed: int = 0
    threads: int = 1

    def validate(self) -> None:
        if self.objective not in OBJECTIVES:
            raise BadInput(f"objective: unknown {self.objective!r} (choose from {', '.join(OBJECTIVES)})")
        if self.head and self.head not in HEADS:
            raise BadInput(f"head: unknown {self.head!r} (choose from {', '.join(HEADS)})")
        for name in ("dim", "hidden", "steps", "batch", "eval_every", "checkpoint_every", "threads"):
            if getattr(self, name) <= 0:
                raise BadInput(f"{name}: must be positive, got {getattr(self, name)}")
        if self.lr < 0 or not math.isfinite(self.lr):
            raise BadInput(f"lr: must be a positive number (or 0 for the objective's default), got {self.lr}")


def config_from_dict(d: dict[str, Any]) -> EmbeddingConfig:
    names = {f.name for f in fields(EmbeddingConfig)}
    return EmbeddingConfig(**{k: v for k, v in d.items() if k in names})


# --------------------------------------------------------------------------- helpers
def observation_stats(obs: np.ndarray) -> dict[str, np.ndarray]:
    """Per-coordinate low, high, mean, std of the (flattened) observations."""
    flat = obs.reshape(len(obs), -1).astype(np.float64)
    return {"low": flat.min(0), "high": flat.max(0), "mean": flat.mean(0), "std": flat.std(0)}


def resolve_objective(config: EmbeddingConfig, dataset: Dataset) -> tuple[str, float, tuple[np.ndarray, dict] | None]:
    """The objective actually used ('auto' resolved), the dataset's repeat ratio and, for the graph
    objective on data without exact repeats, the grouping of observations into states."""
    rr = repeat_ratio(dataset)
    groups = None
    if config.objective in ("auto", "graph") and rr < config.graph_min_repeat:
        groups = aggregate_observations(dataset, transition_scale(dataset))
    if config.objective == "graph" and rr < config.graph_min_repeat and groups is None:
        raise BadInput(f"{dataset.source or 'dataset'}: objective 'graph' needs observations that repeat or form separable groups "
                       f"(repeat ratio {rr:.3f}, no credible grouping); use --objective qrl")
    if config.objective != "auto":
        return config.objective, rr, groups
    if rr < config.graph_min_repeat and groups is None:
        return "thesis-ch8", rr, groups  # continuous states: no graph to search; qrl measured worse
    coverage = action_coverage(dataset, None if groups is None else groups[0])
    if coverage is not None and coverage < config.graph_min_coverage:
        # observed paths are long detours on sparse data; regress to d_TD with a smooth encoder instead
        return "thesis-ch8", rr, groups
    return "graph", rr, groups


def architecture(config: EmbeddingConfig, dataset: Dataset, objective: str, stats: dict[str, np.ndarray]) -> dict[str, Any]:
    obs_shape = list(dataset.obs_shape)
    image = len(obs_shape) == 3
    head = config.head or {"thesis-ch8": "l1", "thesis-ch7": "l1"}.get(objective, "maxmean")
    if objective == "thesis-ch7-wide":
        head = "widenorm"  # eqs. 7.11, 7.12
    n = int(np.prod(obs_shape))
    # auto on sparse or continuous data (thesis-ch8): raw inputs, so that phi generalises to unvisited states
    sparse_auto = config.objective == "auto" and objective == "thesis-ch8"
    bins = (0 if sparse_auto else default_bins(n)) if config.bins < 0 else config.bins
    arch = {
        "obs_shape": obs_shape,
        "obs_dtype": str(dataset.observations.dtype),
        "encoder": "cnn" if image else "mlp",
        "dim": config.dim,
        "hidden": config.hidden,
        "layers": config.layers,
        "bins": 0 if image else bins,
        "head": head,
        "head_groups": config.head_groups,
        "head_alpha": config.head_alpha,
        "live": [bool(x) for x in (stats["high"] - stats["low"] > 1e-6)],
        "scale": 1.0 / 255.0 if dataset.observations.dtype == np.uint8 else 1.0,
    }
    if image:
        arch["live"] = []
    return arch


def transition_scale(dataset: Dataset) -> np.ndarray:
    """Per-coordinate RMS displacement of one transition (the input-space size of one action)."""
    o = dataset.observations.reshape(len(dataset.observations), -1)
    so = dataset.step_obs_index()
    delta = o[so + 1].astype(np.float64) - o[so].astype(np.float64)
    return np.sqrt(np.mean(delta**2, axis=0)) if len(so) else np.ones(o.shape[1])


def _stats_tensors(stats: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in stats.items()}


def _rng_state(rng: np.random.Generator) -> str:
    return json.dumps(rng.bit_generator.state)


def _set_rng_state(rng: np.random.Generator, s: str) -> None:
    rng.bit_generator.state = json.loads(s)


class _Evaluator:
    """Exact-MAD quality of the current network on a StateGraph (logged every ``eval_every`` steps)."""

    def __init__(self, graph: Any) -> None:
        self.obs = torch.as_tensor(np.asarray(graph.observations))
        self.true = graph.distances

    @torch.no_grad()
    def __call__(self, net: MADNet) -> dict[str, float]:
        from madrep.eval.metrics import mad_metrics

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
        out[k : k + rows] = net.head(z[k : k + rows, None, :], z[None, :, :])
    return out.double().numpy()


# --------------------------------------------------------------------------- training
def train_embedding(
    dataset: Dataset,
    out: str | Path,
    config: EmbeddingConfig | None = None,
    *,
    eval_graph: Any | None = None,
    eval_env: str | None = None,
    eval_env_kwargs: dict[str, Any] | None = None,
    resume: bool = False,
    overwrite: bool = False,
    quiet: bool = False,
    stop_at_step: int | None = None,
) -> Path:
    """Learn phi_theta on ``dataset`` and write the run directory ``out``; return its path.

    ``eval_graph`` (a StateGraph) or ``eval_env`` (+ kwargs, exact MAD by
    ``madrep.envs.exact_mad``) logs pearson / spearman / ratio_cv / mse against exact MAD to
    metrics.csv every ``config.eval_every`` steps. ``stop_at_step`` ends early without a
    summary, as an interruption would (the run can then be resumed).
    """
    t_start = time.perf_counter()
    config = config or EmbeddingConfig()
    config.validate()
    check_pairs(dataset)
    if np.issubdtype(dataset.observations.dtype, np.floating) and not np.isfinite(dataset.observations).all():
        bad = int(np.argmax(~np.isfinite(dataset.observations.reshape(len(dataset.observations), -1)).any(1)))
        raise BadInput(f"{dataset.source or 'dataset'}: observations are not finite (NaN or inf), first at observation {bad}")
    set_threads(config.threads)
    objective, rr, groups = resolve_objective(config, dataset)
    stats = observation_stats(dataset.observations)
    arch = architecture(config, dataset, objective, stats)

    if eval_graph is None and eval_env is not None:
        from madrep.eval.mad import exact_graph

        eval_graph = exact_graph(eval_env, eval_env_kwargs or {})
    evaluator = None
    if eval_graph is not None:
        check_obs_shape(np.asarray(eval_graph.observations).shape[1:], arch["obs_shape"], "eval env", "the embedding being trained")
        evaluator = _Evaluator(eval_graph)

    run = RunDir.create(
        out, kind=KIND, config=asdict(config), dataset=dataset, seed=config.seed, resume=resume, overwrite=overwrite,
        extra={
            "objective_resolved": objective,
            "repeat_ratio": rr,
            "observation_groups": None if groups is None else {k: v for k, v in groups[1].items()},
            "arch": arch,
            "input_stats": {k: v.tolist() for k, v in stats.items()},
            "eval_env": eval_env,
            "eval_env_kwargs": eval_env_kwargs,
        },
    )

    rng = seed_everything(config.seed)
    net = build_mad_net(arch, _stats_tensors(stats))
    obs_t = torch.as_tensor(dataset.observations)
    if obs_t.dtype != torch.uint8:
        obs_t = obs_t.float()
    if arch["encoder"] == "mlp":  # the input features are fixed: compute them once for the whole dataset
        with torch.no_grad():
            inputs = net.encoder.features(obs_t.reshape(len(obs_t), -1))
        encode = net.encoder.net
    else:
        inputs, encode = obs_t, net.encoder

    def dist(i: np.ndarray, j: np.ndarray) -> torch.Tensor:
        z = encode(inputs[np.concatenate([i, j])])
        return net.head(z[: len(i)], z[len(i) :])

    lr = config.lr or (5e-4 if objective.startswith("thesis") else 3e-3)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, (lambda s: 0.05 + 0.95 * 0.5 * (1 + math.cos(math.pi * min(s, config.steps) / config.steps))) if config.lr_decay else (lambda s: 1.0)
    )
    lagrange = torch.zeros((), requires_grad=True)
    lam_opt = torch.optim.Adam([lagrange], lr=config.qrl_lagrange_lr)

    pairs = trans = graph_pairs = None
    if objective == "thesis-ch8":
        pairs = PrioritizedPairSampler(dataset, rng, alpha=config.per_alpha, beta=config.per_beta)
    elif objective in ("thesis-ch7", "thesis-ch7-wide"):
        pairs, trans = PairSampler(dataset, rng), TransitionSampler(dataset, rng)
    elif objective == "qrl":
        trans = TransitionSampler(dataset, rng)
    else:
        graph = transition_graph(dataset, rng, max_entries=config.graph_max_entries, node_of_obs=None if groups is None else groups[0])
        graph_pairs = GraphPairSampler(graph, rng)
        finite = graph.distances[np.isfinite(graph.distances)]
        d_far = float(finite.max() + 1.0) if len(finite) else 1.0
        if arch_symmetric(net) and len(graph.sources) == graph.n_nodes:
            # eq. 7.7: a symmetric head learns min(d(u, v), d(v, u))
            graph.distances = np.minimum(graph.distances, graph.distances.T)
    step_scale = torch.as_tensor(transition_scale(dataset), dtype=torch.float32)
    max_len = float(dataset.episode_lengths.max())
    qrl_offset = 2.0 * max_len + 10.0

    start_step, elapsed = 0, 0.0
    if resume:
        if (run.path / "summary.json").exists():
            raise RunDirError(f"{run.path}: run already finished (summary.json exists); nothing to resume")
        ck = run.load_checkpoint()
        if ck is not None:
            net.load_state_dict(ck["net"])
            opt.load_state_dict(ck["opt"])
            sched.load_state_dict(ck["sched"])
            lam_opt.load_state_dict(ck["lam_opt"])
            with torch.no_grad():
                lagrange.copy_(ck["lagrange"])
            _set_rng_state(rng, ck["rng"])
            torch.set_rng_state(ck["torch_rng"])
            if isinstance(pairs, PrioritizedPairSampler):
                pairs.priority = ck["priority"].numpy().astype(np.float64)
                pairs._cum = None
            start_step, elapsed = int(ck["step"]), float(ck["elapsed"])
            run.truncate_metrics(start_step)

    def save_checkpoint(step: int) -> None:
        state = {
            "net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(), "lam_opt": lam_opt.state_dict(),
            "lagrange": lagrange.detach().clone(), "rng": _rng_state(rng), "torch_rng": torch.get_rng_state(),
            "step": step, "elapsed": elapsed + (time.perf_counter() - t0) - eval_time,
        }
        if isinstance(pairs, PrioritizedPairSampler):
            state["priority"] = torch.as_tensor(pairs.priority)
        run.save_checkpoint(state)

    from tqdm import tqdm

    bar = tqdm(total=config.steps, initial=start_step, disable=quiet or not sys.stderr.isatty(), desc="train-embedding", unit="step")
    n_pairs_step = config.batch
    t0 = time.perf_counter()
    setup_s = t0 - t_start  # pair samplers, transition graph, observation groups
    t_last, step_last = t0, start_step
    eval_time = 0.0  # excluded from time_s / train_time_s
    loss_sum, loss_n = 0.0, 0
    last_metrics: dict[str, float] = {}
    b = config.batch
    step = start_step
    for step in range(start_step + 1, config.steps + 1):
        if objective == "thesis-ch8":
            pb = pairs.sample(b)
            d = dist(pb.i, pb.j)
            loss, viol = loss_thesis_ch8(d, torch.as_tensor(pb.d_td, dtype=torch.float32), torch.as_tensor(pb.weight, dtype=torch.float32))
            pairs.update(pb.anchor, viol.numpy())
        elif objective in ("thesis-ch7", "thesis-ch7-wide"):
            pb = pairs.sample(b)
            si, sj, _ = trans.sample(b)
            d = dist(np.concatenate([pb.i, si]), np.concatenate([pb.j, sj]))
            loss = loss_thesis_ch7(d[:b], torch.as_tensor(pb.d_td, dtype=torch.float32), d[b:], config.gamma)
            n_pairs_step = 2 * b
        elif objective == "qrl":
            si, sj, _ = trans.sample(b)
            g = rng.integers(len(obs_t), size=b)
            z = encode(inputs[np.concatenate([si, sj, g])])
            zs, zn, zg = z[:b], z[b : 2 * b], z[2 * b :]
            d_rand = net.head(zs, zg)
            d_step = net.head(zs, zn)
            d_tie = tie_bound = None
            if config.qrl_tie > 0 and arch["encoder"] == "mlp":
                x = obs_t[si].reshape(b, -1)
                delta = torch.randn(x.shape) * (config.qrl_tie * step_scale)
                zt = encode(net.encoder.features(x + delta))
                d_tie = torch.cat([net.head(zs, zt), net.head(zt, zs)])
                tie_bound = (delta / step_scale.clamp_min(1e-9)).abs().sum(-1).repeat(2)
            loss, lam_loss, _ = qrl_objective(d_rand, d_step, lagrange, config.qrl_eps, qrl_offset, config.qrl_beta, d_tie, tie_bound)
            lam_opt.zero_grad(set_to_none=True)
            lam_loss.backward()
            lam_opt.step()
            n_pairs_step = 2 * b
        else:
            i, j, t = graph_pairs.sample(b)
            d = dist(i, j)
            loss = loss_graph(d, torch.as_tensor(t, dtype=torch.float32), d_far, config.graph_power)
        if not torch.isfinite(loss):
            raise BadInput(f"training diverged: loss is {loss.item()} at step {step} (try a smaller --lr)")
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        sched.step()
        loss_sum += float(loss.detach())
        loss_n += 1
        bar.update(1)

        if step % config.eval_every == 0 or step == config.steps:
            now = time.perf_counter()
            dt = max(now - t_last, 1e-9)
            row: dict[str, Any] = {
                "step": step,
                "time_s": elapsed + (now - t0) - eval_time,
                "loss": loss_sum / max(loss_n, 1),
                "steps_per_s": (step - step_last) / dt,
                "pairs_per_s": (step - step_last) * n_pairs_step / dt,
                "lr": sched.get_last_lr()[0],
            }
            if objective == "qrl":
                row["lagrange"] = float(torch.nn.functional.softplus(lagrange.detach()))
            if evaluator is not None:
                te = time.perf_counter()
                last_metrics = evaluator(net)
                eval_time += time.perf_counter() - te
                row.update({k: last_metrics[k] for k in ("pearson", "spearman", "ratio_cv", "mse")})
                bar.set_postfix(pearson=f"{last_metrics['pearson']:.3f}", ratio_cv=f"{last_metrics['ratio_cv']:.3f}")
            run.log_metrics(row)
            loss_sum, loss_n = 0.0, 0
            t_last, step_last = time.perf_counter(), step
        if step % config.checkpoint_every == 0 and step < config.steps:
            save_checkpoint(step)
        if stop_at_step is not None and step >= stop_at_step:
            bar.close()
            return run.path
    bar.close()
    elapsed += time.perf_counter() - t0 - eval_time
    sha = run.save_weights(net.state_dict())
    summary: dict[str, Any] = {
        "steps": config.steps,
        "train_time_s": elapsed,  # excludes --eval-env evaluations
        "setup_s": setup_s,
        "objective": objective,
        "head": arch["head"],
        "final_loss": float(loss.detach()) if config.steps > start_step else None,
    }
    if evaluator is not None:
        summary.update({f"eval_{k}": v for k, v in last_metrics.items()})
    run.write_summary(summary, weights={"model.safetensors": sha})
    (run.path / "checkpoint.pt").unlink(missing_ok=True)
    return run.path


def arch_symmetric(net: MADNet) -> bool:
    return bool(getattr(net.head, "symmetric", False))
