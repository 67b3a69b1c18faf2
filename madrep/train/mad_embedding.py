"""Train a Minimum Action Distance embedding phi_theta from trajectories (thesis §7.1.2-7.1.3, §8.1).

``train_embedding(dataset, out, config)`` writes a run directory (madrep.runs) that
``madrep.load_embedding`` reads back. The objective (which pairs, which loss) is a class of
``objectives.py``; this module owns the network and the optimiser, ``embedding_loop.py`` the steps,
checkpoints and logging.
"""
from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.samplers import check_pairs
from madrep.device import as_tensor, check_amp, describe, resolve_device
from madrep.errors import BadInput
from madrep.models import MADNet, build_mad_net, default_bins
from madrep.models.encoders import FRAME_ENCODERS, ProjectionFeatures
from madrep.runs import RunDir, check_obs_shape, seed_everything, set_threads

from . import distributed
from ._common import resolve_encoder
from .embedding_loop import EmbeddingLoop, Step
from .objectives import OBJECTIVES, DataFacts, PairModel, canonical, resolve_auto
from .stitch import stitch_facts
from .configs import EmbeddingConfig

KIND = "embedding"
FEATURE_TABLE_BYTES = 1 << 30  # the MLP's input features of every observation are kept up to this size (10⁶ frames x 64 components, the pca default: 256 MB)


def observation_stats(obs: np.ndarray, chunk_bytes: int = 256 << 20, rows: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per-coordinate low, high, mean, std of the (flattened) observations (of ``rows`` only, when given), in
    float64, read in chunks of ``chunk_bytes`` (a memory-mapped dataset or a stack of frames is never copied whole)."""
    flat = obs.reshape(len(obs), -1)
    n, d = (len(flat) if rows is None else len(rows)), flat.shape[1]
    chunk = max(1, chunk_bytes // (8 * max(d, 1)))
    part = (lambda k: flat[k : k + chunk]) if rows is None else (lambda k: flat[rows[k : k + chunk]])  # noqa: E731
    lo, hi = np.full(d, np.inf), np.full(d, -np.inf)
    s1, s2 = np.zeros(d), np.zeros(d)
    for k in range(0, n, chunk):
        x = part(k).astype(np.float64)
        lo, hi = np.minimum(lo, x.min(0)), np.maximum(hi, x.max(0))
        s1 += x.sum(0)
    mean = s1 / max(n, 1)
    for k in range(0, n, chunk):
        s2 += np.square(part(k).astype(np.float64) - mean).sum(0)
    return {"low": lo, "high": hi, "mean": mean, "std": np.sqrt(s2 / max(n, 1))}


def embedding_encoder(config: EmbeddingConfig, dataset: Dataset) -> str:
    """``--encoder`` (:func:`madrep.train._common.resolve_encoder`): ``auto`` is ``pca`` for frames (measured on
    PointMaze views: docs/results/views.md), else ``mlp``; ``--augment`` checked against it."""
    return resolve_encoder(config.encoder, config.augment, dataset.obs_shape, "embedding", dataset.source or "dataset")


def frame_components(dataset: Dataset, k: int, seed: int, sample: int = 2000) -> dict[str, np.ndarray]:
    """The ``pca`` encoder's fixed projection: mean and top ``k`` principal axes of ``sample`` observations drawn
    uniformly and a quarter as many that fit represents worst (pixels scaled to [0, 1]; :func:`madrep.data.coords.covering_axes`:
    rare states stay visible), and one common scale for every component, the RMS of their standard deviations.

    The components keep their relative sizes (no whitening): the MLP then reads mostly the broad ones, and the fine
    ones, which vary fastest with the state, do not dominate its input. Measured through pixels-64 on 200 episodes of
    OGBench's pointmaze-medium-navigate (docs/results/views.md): the same learned MAD, Plan-Dist 0.63 whitened, 0.71
    with one scale, 0.77 with one scale and 64 components."""
    from madrep.data.coords import covering_axes

    obs = dataset.observations
    pick = np.sort(np.random.default_rng([seed, 0xFA]).choice(len(obs), min(sample, len(obs)), replace=False))
    mean, axes, std = covering_axes(obs, pick, k, 1.0 / 255.0 if obs.dtype == np.uint8 else 1.0)
    return {"mean": mean, "axes": axes, "std": np.full_like(std, float(np.sqrt(np.mean(np.square(std)))))}


def architecture(config: EmbeddingConfig, dataset: Dataset, objective: str, forced: dict[str, Any], by_auto: bool,
                 stats: dict[str, np.ndarray], facts: DataFacts) -> dict[str, Any]:
    """The network's rebuildable description (config.json ``arch``)."""
    cls = OBJECTIVES[objective]
    obs_shape = list(dataset.obs_shape)
    image = len(obs_shape) == 3
    encoder = embedding_encoder(config, dataset)
    head = forced.get("head") or config.head or cls.head_for(config, facts)
    n = int(np.prod(obs_shape))
    bins = config.bins if config.bins >= 0 else (cls.auto_bins if by_auto and cls.auto_bins is not None else default_bins(n))
    return {
        "obs_shape": obs_shape,
        "obs_dtype": str(dataset.observations.dtype),
        "encoder": encoder,
        **({"pca_dim": int(stats["axes"].shape[1])} if encoder == "pca" else {}),
        "dim": config.dim,
        "hidden": list(config.hidden),
        "bins": 0 if image or encoder == "pca" else bins,
        "head": head,
        "head_groups": config.head_groups or cls.default_head_groups,
        "head_alpha": config.head_alpha,
        "live": [bool(x) for x in (stats["high"] - stats["low"] > 1e-6)] if encoder == "mlp" else [],
        "scale": 1.0 / 255.0 if dataset.observations.dtype == np.uint8 else 1.0,
        **({"augment": config.augment} if encoder in FRAME_ENCODERS else {}),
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
    config, dist, device = _start(config or EmbeddingConfig(), dataset)
    plan = _prepare_data(config, dataset)
    config = replace(config, steps=config.steps or auto_steps(dataset, _landmark_graph(plan, config)))
    evaluator = _evaluator(eval_graph, config, plan.arch, device)
    rng = seed_everything(config.seed)
    objective = OBJECTIVES[plan.objective](config, dataset, rng, plan.facts)
    run = distributed.open_run(
        dist, out, kind=KIND, config=asdict(config), dataset=dataset, seed=config.seed, resume=resume, overwrite=overwrite,
        extra={"objective_resolved": plan.objective, **plan.facts.record(), "arch": plan.arch,
               "input_stats": {k: v.tolist() for k, v in plan.stats.items() if k != "axes" and np.size(v) <= 4096}, "device": describe(device),
               "global_batch": config.batch * dist.world_size},
    )
    net, model = _build_model(plan, dataset, device)
    info = _setup_objective(objective, net, run, resume)
    distributed.rank_stream(rng, config.seed, dist)
    step_fn = distributed.wrap(Step(net, objective, model, device, config.amp), dist, device)
    opt = torch.optim.AdamW(net.parameters(), lr=config.lr or objective.default_lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, cosine_lr(config.steps, config.lr_decay))
    loop = EmbeddingLoop(config, dist, device, run, net, objective, rng, opt, sched, evaluator)
    if resume:
        loop.resume()
    if not loop.train(step_fn, progress, stop_at_step):
        return run  # stopped at stop_at_step: no summary, resumable
    loop.finalise(plan.objective, plan.arch["head"], info, setup_s=loop.t0 - t_start)
    return run


def _start(config: EmbeddingConfig, dataset: Dataset) -> tuple[EmbeddingConfig, Any, torch.device]:
    """Check the options and the observations; set threads, the device and the process group."""
    config.validate()
    dist = distributed.from_env()
    device = resolve_device(config.device, local_rank=dist.local_rank)
    check_amp(config.amp, device)
    _check_observations(dataset)
    set_threads(config.threads)
    distributed.start(dist, device)
    return replace(config, world_size=dist.world_size), dist, device


AUTO_STEPS, AUTO_STEPS_LANDMARKS, AUTO_STEPS_LARGE = 3000, 6000, 8000
LANDMARK_DATASET, LARGE_DATASET = 100_000, 500_000


def auto_steps(dataset: Dataset, landmarks: bool = False) -> int:
    """``--steps auto``: 3000 gradient steps; 6000 from 100 000 transitions on where the stitching graph's nodes are
    landmarks (above 8 coordinates, and frames), whose raw inputs fit slower than the radial-basis bins of a few
    coordinates (PointMaze_Large's 29-D lift, 200 000 transitions, seeds 0 / 1 / 2: ratio CV 0.079 / 0.079 / 0.080 at
    3000, 0.076 / 0.075 / 0.079 at 6000; FetchReach's 10-D state from 300 random episodes, 13 299 transitions, follows
    its coarser graph's too-long far distances closer with every step: Pearson against the gripper distance 0.956 /
    0.922 / 0.888 / 0.846 at 1500 / 3000 / 4500 / 6000); 8000 on datasets of at least 500 000 transitions (OGBench's
    1M-step navigate data: at 3000 steps the learned distance kept shallow local minima that trapped Plan-Dist)."""
    if dataset.n_steps >= LARGE_DATASET:
        return AUTO_STEPS_LARGE
    return AUTO_STEPS_LANDMARKS if landmarks and dataset.n_steps >= LANDMARK_DATASET else AUTO_STEPS


def _landmark_graph(plan: "_Plan", config: EmbeddingConfig) -> bool:
    """Whether the objective is stitch on a graph whose nodes are landmarks (built once: the objective reuses it)."""
    return plan.objective == "stitch" and stitch_facts(plan.facts, config).info["nodes"] == "landmarks"


@dataclass
class _Plan:
    """What the data decide before training: the objective, the dataset facts, the input statistics and the
    network's description."""

    objective: str
    facts: DataFacts
    stats: dict[str, np.ndarray]
    arch: dict[str, Any]


def _prepare_data(config: EmbeddingConfig, dataset: Dataset) -> _Plan:
    """Resolve ``--objective`` (``auto``: :func:`resolve_auto` on the dataset's facts) and describe the network."""
    name, forced = (None, {}) if config.objective == "auto" else canonical(config.objective)
    facts = DataFacts(dataset, config.graph_min_repeat)
    by_auto = name is None
    objective = resolve_auto(config, facts) if by_auto else name
    encoder = embedding_encoder(config, dataset)
    # per-coordinate statistics feed the MLP's input standardisation only (a pass over every frame otherwise)
    stats = observation_stats(dataset.observations) if encoder == "mlp" else {}
    if encoder == "pca":
        stats = frame_components(dataset, config.pca_dim, config.seed)
    return _Plan(objective, facts, stats, architecture(config, dataset, objective, forced, by_auto, stats, facts))


def _evaluator(eval_graph: Any | None, config: EmbeddingConfig, arch: dict[str, Any], device: torch.device) -> _Evaluator | None:
    """The exact-MAD evaluator of ``eval_graph`` or of ``config.eval_env`` (None without either)."""
    if eval_graph is None and config.eval_env is not None:
        from madrep.envs.world import resolve_world

        eval_graph = resolve_world(config.eval_env, config.eval_env_kwargs).truth()  # continuous worlds: at cell centres
        if eval_graph.observations is None:
            raise BadInput(f"--eval-env {config.eval_env}: no cell centres to evaluate at during training; use madrep eval mad --at dataset")
    if eval_graph is None:
        return None
    check_obs_shape(np.asarray(eval_graph.observations).shape[1:], arch["obs_shape"], "eval env", "the embedding being trained")
    return _Evaluator(eval_graph, device)


def _build_model(plan: _Plan, dataset: Dataset, device: torch.device) -> tuple[MADNet, PairModel]:
    """The MADNet of ``plan.arch`` and the :class:`PairModel` the objective calls: the MLP's input features of
    every observation are computed once when they fit ``FEATURE_TABLE_BYTES``, else per gathered batch."""
    net = build_mad_net(plan.arch, {k: torch.as_tensor(v, dtype=torch.float32) for k, v in plan.stats.items()}).to(device)
    if plan.arch["encoder"] in FRAME_ENCODERS:
        return net, PairModel(net, dataset.observations, net.encoder, None, device)
    flat = lambda x: net.encoder.features(x.reshape(len(x), -1).float())  # noqa: E731
    obs = dataset.observations
    if len(obs) * net.encoder.features.out_dim * 4 <= FEATURE_TABLE_BYTES:  # fixed features: once for the dataset
        with torch.no_grad():
            if isinstance(net.encoder.features, ProjectionFeatures) and not torch.is_tensor(obs):  # frames: sparse differences
                table = net.encoder.features.table(obs).to(device)
            else:
                chunk = max(1, min(1 << 18, (64 << 20) // max(int(np.prod(obs.shape[1:])) * 4, 1)))  # 64 MB of floats at a time
                table = torch.cat([flat(as_tensor(obs[k : k + chunk], device)) for k in range(0, len(obs), chunk)])
        return net, PairModel(net, table, net.encoder.net, None, device)
    return net, PairModel(net, obs, net.encoder.net, flat, device)  # features of the gathered rows only (memory: the batch)


def _setup_objective(objective: Any, net: MADNet, run: Any, resume: bool) -> dict[str, Any]:
    """``objective.setup(net)``; a refusal before training leaves no half-made run behind."""
    try:
        return objective.setup(net)
    except BadInput:
        if not resume:
            run.discard()
        raise
