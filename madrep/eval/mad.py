"""``madrep eval mad``: a MAD embedding against exact MAD over every pair of states.

Metrics (Steccanella et al. 2025): Pearson and Spearman correlation, ratio CV (std/mean of
predicted/true over pairs with 0 < true < inf), MSE, mean and max absolute error; the rate of
held-out trajectory pairs whose prediction exceeds the trajectory-distance upper bound (eq. 7.5);
and an asymmetry score mean|d(a,b) - d(b,a)| / mean d for prediction and truth.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from madrep.config import check_config
from madrep.eval.mad_config import MadEvalConfig
from madrep.metrics import asymmetry, mad_metrics
from madrep.runs import check_obs_shape


def holdout_pairs(dataset: Any, n_pairs: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Observations (src, dst) and d_TD of ``n_pairs`` within-episode pairs of ``dataset``."""
    from madrep.data.samplers import PairSampler

    pb = PairSampler(dataset, np.random.default_rng(seed)).sample(n_pairs)
    return dataset.observations[pb.i], dataset.observations[pb.j], pb.d_td


def random_walk_dataset(env_id: str, env_kwargs: dict[str, Any], n_episodes: int, seed: int) -> Any:
    """A fresh random-walk dataset of the env (held out from training: a different seed stream)."""
    import madrep.envs as envs
    from madrep.envs.grid_walks import grid_random_walks

    env = envs.make(env_id, **env_kwargs).unwrapped
    return grid_random_walks(env, n_episodes, seed=seed)


def evaluate_mad(
    run_dir: str | os.PathLike,
    env_id: str,
    env_kwargs: dict[str, Any] | None = None,
    config: MadEvalConfig | None = None,
    *,
    dataset: Any | None = None,
    plots: str | os.PathLike | None = None,
) -> dict[str, Any]:
    """Metrics of the embedding in ``run_dir`` against exact MAD of ``env_id`` (flat dict).

    Upper-bound violations are counted on pairs of ``dataset`` (a Dataset) or, by default, of a
    fresh random-walk rollout of the env seeded with ``seed``; a violation is a prediction above
    d_TD + 1e-3.
    """
    from madrep.eval.env_rule import check_env
    from madrep.load import load_embedding

    cfg = config or MadEvalConfig()
    check_config(cfg)
    n_holdout_pairs, n_holdout_episodes, seed, reference = cfg.pairs, cfg.holdout_episodes, cfg.seed, cfg.reference
    emb = load_embedding(run_dir, cfg.device)
    env_kwargs = dict(env_kwargs or {})
    from madrep.envs.world import resolve_world
    from madrep.eval.mad_continuous import evaluate_continuous

    world = resolve_world(env_id, env_kwargs)
    if world.continuous:  # point mazes, MountainCar, continuous one-way world
        check_env(run_dir, emb.config, env_id, None, emb.obs_shape, force=cfg.force)  # shapes: Embedding.embed checks them
        out = evaluate_continuous(emb, world, cfg, dataset=dataset)
        out["run_dir"] = str(run_dir)
        if dataset is not None:
            check_obs_shape(dataset.obs_shape, emb.obs_shape, "--dataset", f"the embedding {run_dir}")
            src, dst, d_td = holdout_pairs(dataset, n_holdout_pairs, seed)
            p = emb.distance(src, dst)
            out["upper_bound_violation_rate"] = float(np.mean(p > d_td + 1e-3))
            out["n_holdout_pairs"] = int(len(d_td))
            out["holdout"] = str(getattr(dataset, "source", "") or "dataset")
        out["objective"] = emb.config.get("objective_resolved")
        out["head"] = emb.head
        return out
    if reference != "none":
        from madrep.errors import BadInput

        raise BadInput(f"--reference {reference}: the graph reference is for continuous worlds; {env_id} has exact MAD already")
    graph = world.truth()  # the exact MAD StateGraph
    obs = np.asarray(graph.observations)
    check_env(run_dir, emb.config, env_id, obs.shape[1:], emb.obs_shape, force=cfg.force)
    pred = emb.pairwise(obs)
    true = graph.distances
    out: dict[str, Any] = {"env_id": env_id, "run_dir": str(run_dir), "n_states": int(graph.n_states)}
    out.update(mad_metrics(pred, true))
    finite = np.isfinite(true)
    out["asymmetry_pred"] = asymmetry(pred, finite)
    out["asymmetry_true"] = asymmetry(true, finite)

    if dataset is None:
        dataset = random_walk_dataset(env_id, env_kwargs, n_holdout_episodes, seed)
        out["holdout"] = f"random walks ({n_holdout_episodes} episodes, seed {seed})"
    else:
        out["holdout"] = str(getattr(dataset, "source", "") or "dataset")
    check_obs_shape(dataset.obs_shape, emb.obs_shape, f"holdout dataset {out['holdout']}", f"the embedding {run_dir}")
    src, dst, d_td = holdout_pairs(dataset, n_holdout_pairs, seed)
    p = emb.distance(src, dst)
    out["upper_bound_violation_rate"] = float(np.mean(p > d_td + 1e-3))
    out["mean_upper_bound_excess"] = float(np.mean(np.maximum(p - d_td, 0.0)))
    out["n_holdout_pairs"] = int(len(d_td))
    out["objective"] = emb.config.get("objective_resolved")
    out["head"] = emb.head
    if plots is not None:
        from .plots import mad_plots

        out["plots"] = [str(p) for p in mad_plots(Path(plots), graph, pred, emb.embed(obs), title=f"{Path(run_dir).name} on {env_id}")]
    return out


REPORT_ORDER = ("pearson", "spearman", "ratio_cv", "euclidean_pearson", "euclidean_ratio_cv", "reference_pearson", "reference_ratio_cv", "mse", "mean_abs_error", "max_abs_error", "upper_bound_violation_rate",
                "mean_upper_bound_excess", "asymmetry_pred", "asymmetry_true", "n_pairs", "n_states", "n_holdout_pairs",
                "objective", "head", "env_id", "holdout")


def report_rows(metrics: dict[str, Any]) -> list[tuple[str, Any]]:
    keys = [k for k in REPORT_ORDER if k in metrics] + [k for k in metrics if k not in REPORT_ORDER and k not in ("plots", "run_dir")]
    return [(k, metrics[k]) for k in keys]
