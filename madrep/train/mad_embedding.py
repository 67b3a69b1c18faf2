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
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from madrep.config import check_config, option
from madrep.data.dataset import Dataset
from madrep.data.samplers import check_pairs
from madrep.errors import BadInput, RunDirError
from madrep.models import HEADS, MADNet, build_mad_net, default_bins
from madrep.runs import RunDir, check_obs_shape, seed_everything, set_threads

from .objectives import DataFacts, PairModel, canonical, objective_names, resolve_auto, OBJECTIVES

KIND = "embedding"


@dataclass
class EmbeddingConfig:
    """Options of ``train_embedding``; the objectives and their losses are in ``objectives.py``.

    Defaults chosen by measurement (full table in madrep/train/README_API.md): on random-walk
    datasets of EmptyGridWorld, NineRooms0, CorridorMaze, CliffWalking, OneWayMaze and
    KeyDoorGridWorld the default reaches Pearson >= 0.996 and ratio CV <= 0.066 in 3000 steps,
    with and without jitter 0.3; td-regression gets Pearson 0.07-0.999 (CorridorMaze 0.07), the l1
    head 0.70-0.76 on the asymmetric worlds; the max-mean head with alpha 0.75 and one group fit
    best (NineRooms0 ratio CV 0.056 vs 0.064 for l1 and 0.098 for alpha 0.5 with 8 groups).
    """

    objective: str = option("auto", "auto: 'graph' when observations repeat (or noisy ones form separable groups) and cover "
                            "at least --graph-min-coverage of the (state, action) pairs, else 'td-regression' with raw inputs. "
                            "On continuous states that a stitching graph links (<= 8 coordinates), 'stitch'. "
                            "graph: regression to shortest paths over the dataset's observed transitions; stitch: the same "
                            "over a directed graph that links trajectories of continuous states; qrl: quasimetric RL "
                            "(Lagrangian); td-regression (alias thesis-ch8): eqs. 8.2, 8.3 + PER; td-discounted (alias "
                            "thesis-ch7): eqs. 7.9, 7.10; thesis-ch7-wide: td-discounted with the asymmetric Wide Norm "
                            "(eqs. 7.11, 7.12).", choices=lambda: objective_names())
    head: str = option("", "Distance head: maxmean (asymmetric max-mean quasimetric) | l1 | l2 (symmetric norms) | widenorm "
                       "(asymmetric Wide Norm) | widenorm-sym. '': the objective's own (maxmean; l1 for td-regression and "
                       "td-discounted; thesis-ch7-wide always uses widenorm).", choices=("", *HEADS))
    dim: int = option(64, "Embedding dimension (thesis §8.2.2).", minimum=1)
    head_groups: int = option(0, "maxmean head: the embedding is split into this many max-mean groups, summed (0: the "
                              "objective's own, 2 for graph, 1 otherwise).", minimum=0)
    head_alpha: float = option(0.75, "maxmean / Wide Norm heads: alpha of the max-mean reduction.", minimum=0.0)
    hidden: int = option(128, "Width of the MLP's hidden layers.", minimum=1)
    layers: int = option(2, "Number of hidden layers of the MLP.", minimum=1)
    bins: int = option(-1, "Radial-basis input bins per coordinate (-1: 32 for <= 4-D observations, 8 up to 16-D, none "
                       "above, and none when auto picks td-regression; 0: raw inputs only).", minimum=-1)
    steps: int = option(3000, "Gradient steps.", minimum=1)
    batch: int = option(512, "Pairs per gradient step (thesis §8.2.2).", minimum=1)
    lr: float = option(0.0, "AdamW learning rate, cosine-decayed to 5 % (0: the objective's own, 3e-3 for graph / qrl, "
                       "5e-4 for the td objectives as in §8.2.2).", minimum=0.0)
    weight_decay: float = option(1e-4, "AdamW weight decay.", minimum=0.0)
    lr_decay: bool = option(True, "Cosine decay of the learning rate to 5 % over the run.", cli=False)
    gamma: float = option(0.95, "td-discounted: weight gamma^d_TD of eq. 7.9.", minimum=0.0)
    per_alpha: float = option(0.6, "td-regression: PER priority exponent (§8.2.2).", cli=False)
    per_beta: float = option(0.4, "td-regression: PER importance-weight exponent.", cli=False)
    graph_min_repeat: float = option(0.5, "auto / graph: fraction of observations that must repeat exactly to be graph nodes.", cli=False)
    graph_min_coverage: float = option(0.9, "auto: below this (state, action) coverage, td-regression with raw inputs.", cli=False)
    graph_max_entries: int = option(1 << 24, "graph: most shortest-path distances kept (BFS from sampled sources beyond).", cli=False)
    graph_power: float = option(1.0, "graph: loss (d - t)^2 / t^power.", cli=False)
    qrl_eps: float = option(0.05, "qrl: tolerance eps of the one-step constraint.", cli=False)
    qrl_beta: float = option(0.1, "qrl: softplus sharpness beta.", cli=False)
    qrl_lagrange_lr: float = option(1e-2, "qrl: learning rate of the Lagrange multiplier.", cli=False)
    qrl_tie: float = option(0.0, "qrl: std of a local tie perturbation, in per-coordinate steps (0: off; 0.25 measured no gain).", cli=False)
    stitch_voxel: float = option(2.0, "stitch: voxel size of the graph's nodes, in steps (per-coordinate RMS displacement of one transition).", minimum=0.0)
    stitch_radius: float = option(0.5, "stitch: an observation within this fraction of a move's length of its start also reaches its end.", minimum=0.0)
    stitch_cost: str = option("length", "stitch: edge cost, length (the move's length in steps) or hops (1 per edge).", choices=("length", "hops"))
    stitch_local: float = option(0.5, "stitch: fraction of pairs taken along the source observation's own trajectory.", minimum=0.0)
    stitch_max_nodes: int = option(4000, "stitch: most graph nodes: the voxel grows by 1.25x until there are no more (measured: 4000 beats 8000 and 400k on random-action point-maze data, ties on navigate data).", minimum=1)
    stitch_max_dim: int = option(8, "auto: stitch only for observations of at most this many coordinates.", minimum=1, cli=False)
    stitch_min_steps: int = option(5000, "auto: stitch only on datasets of at least this many transitions (FetchReachXYZ, 100 random episodes = 4508 steps: td-regression 0.977 vs stitch 0.684 against the gripper distance).", minimum=0, cli=False)
    stitch_max_drift: float = option(0.7, "auto: stitch only when the observation predicts less than this fraction of the one-step move (R^2; MountainCar 0.84-0.95, point mazes <= 0.5).", minimum=0.0, cli=False)
    stitch_min_core: float = option(0.5, "auto: stitch only when the graph's largest strongly connected component holds this fraction of the observations.", minimum=0.0, cli=False)
    eval_env: str | None = option(None, "Env id with exact MAD (e.g. madrep/NineRooms0-v0): log pearson, spearman, ratio_cv, "
                                  "mse to metrics.csv during training. Default: none.", cli=False)
    eval_env_kwargs: dict | None = option(None, "Keyword arguments of --eval-env.", cli=False)
    eval_every: int = option(250, "Steps between metric rows in metrics.csv.", minimum=1)
    checkpoint_every: int = option(1000, "Steps between resumable checkpoints.", minimum=1)
    seed: int = option(0, "Seed of initialisation and pair sampling; same seed, same weights.")
    threads: int = option(1, "torch CPU threads (1: fastest for small MLPs).", minimum=1)

    def validate(self) -> None:
        check_config(self)


def observation_stats(obs: np.ndarray) -> dict[str, np.ndarray]:
    """Per-coordinate low, high, mean, std of the (flattened) observations."""
    flat = obs.reshape(len(obs), -1).astype(np.float64)
    return {"low": flat.min(0), "high": flat.max(0), "mean": flat.mean(0), "std": flat.std(0)}


def architecture(config: EmbeddingConfig, dataset: Dataset, objective: str, forced: dict[str, Any], by_auto: bool,
                 stats: dict[str, np.ndarray], facts: DataFacts | None = None) -> dict[str, Any]:
    """The network's rebuildable description (config.json ``arch``)."""
    cls = OBJECTIVES[objective]
    obs_shape = list(dataset.obs_shape)
    image = len(obs_shape) == 3
    head = forced.get("head") or config.head or (cls.head_for(config, facts) if facts is not None else cls.default_head)
    n = int(np.prod(obs_shape))
    bins = config.bins if config.bins >= 0 else (cls.auto_bins if by_auto and cls.auto_bins is not None else default_bins(n))
    return {
        "obs_shape": obs_shape,
        "obs_dtype": str(dataset.observations.dtype),
        "encoder": "cnn" if image else "mlp",
        "dim": config.dim,
        "hidden": config.hidden,
        "layers": config.layers,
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

    def __init__(self, graph: Any) -> None:
        self.obs = torch.as_tensor(np.asarray(graph.observations))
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
        out[k : k + rows] = net.head(z[k : k + rows, None, :], z[None, :, :])
    return out.double().numpy()


def _check_observations(dataset: Dataset) -> None:
    check_pairs(dataset)
    obs = dataset.observations
    if np.issubdtype(obs.dtype, np.floating) and not np.isfinite(obs).all():
        bad = int(np.argmax(~np.isfinite(obs.reshape(len(obs), -1)).any(1)))
        raise BadInput(f"{dataset.source or 'dataset'}: observations are not finite (NaN or inf), first at observation {bad}")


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
    _check_observations(dataset)
    set_threads(config.threads)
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
        evaluator = _Evaluator(eval_graph)

    rng = seed_everything(config.seed)
    objective = OBJECTIVES[objective_name](config, dataset, rng, facts)
    run = RunDir.create(
        out, kind=KIND, config=asdict(config), dataset=dataset, seed=config.seed, resume=resume, overwrite=overwrite,
        extra={"objective_resolved": objective_name, **facts.record(), "arch": arch,
               "input_stats": {k: v.tolist() for k, v in stats.items()}},
    )

    net = build_mad_net(arch, {k: torch.as_tensor(v, dtype=torch.float32) for k, v in stats.items()})
    obs_t = torch.as_tensor(dataset.observations)
    if obs_t.dtype != torch.uint8:
        obs_t = obs_t.float()
    if arch["encoder"] == "mlp":  # the input features are fixed: compute them once for the whole dataset
        with torch.no_grad():
            model = PairModel(net, net.encoder.features(obs_t.reshape(len(obs_t), -1)), net.encoder.net)
    else:
        model = PairModel(net, obs_t, net.encoder)
    info = objective.setup(net)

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
                objective.load_state_dict(ck["objective"])
                rng.bit_generator.state = json.loads(ck["rng"])
                torch.set_rng_state(ck["torch_rng"])
                start_step, elapsed = int(ck["step"]), float(ck["elapsed"])
            except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, IndexError) as e:
                what = f"missing {e}" if isinstance(e, KeyError) else str(e).splitlines()[0][:120]
                raise RunDirError(f"{run.path / 'checkpoint.pt'}: not a checkpoint of this run ({type(e).__name__}: {what}); "
                                  "rerun with --overwrite") from None
            run.truncate_metrics(start_step)

    def save_checkpoint(step: int) -> None:
        run.save_checkpoint({
            "net": net.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(), "objective": objective.state_dict(),
            "rng": json.dumps(rng.bit_generator.state), "torch_rng": torch.get_rng_state(),
            "step": step, "elapsed": elapsed + (time.perf_counter() - t0) - eval_time,
        })

    from tqdm import tqdm

    bar = tqdm(total=config.steps, initial=start_step, disable=not progress or not sys.stderr.isatty(), desc="train-embedding", unit="step")
    t0 = time.perf_counter()
    setup_s = t0 - t_start  # pair samplers, graphs, observation groups
    t_last, step_last = t0, start_step
    eval_time = 0.0  # excluded from time_s / train_time_s
    loss_sum, loss_n = 0.0, 0
    last_metrics: dict[str, float] = {}
    logged: dict[str, float] = {}
    b = config.batch
    for step in range(start_step + 1, config.steps + 1):
        loss, logged = objective.loss(model, b, step)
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
                "pairs_per_s": (step - step_last) * b * objective.pairs_per_step / dt,
                "lr": sched.get_last_lr()[0],
                **logged,
            }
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
            return run
    bar.close()
    elapsed += time.perf_counter() - t0 - eval_time
    objective.finalize(net)  # e.g. stitch: back from scaled training targets to steps
    sha = run.save_weights(net.state_dict())
    summary: dict[str, Any] = {
        "steps": config.steps,
        "train_time_s": elapsed,  # excludes --eval-env evaluations
        "setup_s": setup_s,
        "objective": objective_name,
        "head": arch["head"],
        "final_loss": float(loss.detach()) if config.steps > start_step else None,
        **info,
    }
    if evaluator is not None:
        summary.update({f"eval_{k}": v for k, v in last_metrics.items()})
    run.write_summary(summary, weights={"model.safetensors": sha})
    (run.path / "checkpoint.pt").unlink(missing_ok=True)
    return run
