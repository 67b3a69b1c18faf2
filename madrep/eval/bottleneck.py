"""``madrep eval bottleneck``: bottleneck states by MAD centrality (thesis §7.3, eq. 7.15, Fig. 7.2) of a
learned embedding, compared on grid worlds with exact-MAD centrality and networkx closeness /
betweenness (Spearman, overlap@k). The scores are ``madrep.algorithms.centrality``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from madrep.algorithms.centrality import RANKINGS, SYMMETRIZE, centrality, mad_betweenness, rank_scores, symmetrize
from madrep.config import check_config, device_option, force_option, option
from madrep.algorithms.partition import distance_matrix
from madrep.data.samplers import observation_ids
from madrep.envs.regions import world_graph
from madrep.errors import BadInput
from madrep.eval.plots import plot_region_map
from madrep.tables import format_table

def top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k highest scores (ties by index)."""
    return np.argsort(-np.asarray(scores), kind="stable")[:k]


def overlap_at_k(a: np.ndarray, b: np.ndarray, k: int) -> float:
    """|top-k(a) ∩ top-k(b)| / k."""
    return len(set(top_k(a, k).tolist()) & set(top_k(b, k).tolist())) / max(k, 1)


def graph_centralities(graph: Any) -> dict[str, np.ndarray]:
    """networkx closeness (outgoing distances, Wasserman-Faust) and betweenness on the state graph."""
    import networkx as nx

    g = nx.from_scipy_sparse_array(graph.adjacency, create_using=nx.DiGraph)
    n = graph.n_states
    close = nx.closeness_centrality(g.reverse(copy=True))  # networkx uses incoming distances
    between = nx.betweenness_centrality(g)
    return {"nx_closeness": np.array([close[i] for i in range(n)]), "nx_betweenness": np.array([between[i] for i in range(n)])}


def _compare(a: np.ndarray, b: np.ndarray, k: int) -> tuple[float, float]:
    from scipy.stats import spearmanr  # 0.3 s to import: only when comparing

    rho = spearmanr(a, b).statistic
    return float(rho) if np.isfinite(rho) else 0.0, overlap_at_k(a, b, k)


@dataclass
class BottleneckConfig:
    """Options of ``evaluate_bottlenecks``: which score (eq. 7.15 closeness or betweenness), over what."""

    top: int = option(10, "Number of top states to list and to compare rankings on (overlap@k).", flag="--top-k", minimum=1)
    ranking: str = option("closeness", "closeness: eq. 7.15, (sum_s' d_MAD(s, s'))^-1, the thesis' measure and computable from "
                          "learned distances alone; it peaks around KeyDoorGridWorld's key (Fig. 7.2) but in the middle of the "
                          "four-room map. betweenness: fraction of sampled pairs with s on a shortest path by the same "
                          "distances; it singles out the four-room doorways.", choices=RANKINGS)
    symmetrize: str = option("min", "min: d(s, s') := min(d(s, s'), d(s', s)), finite when either direction is reachable; none: "
                             "outgoing distances as in eq. 7.15. Unreachable (inf) pairs are ignored with the Wasserman-Faust "
                             "scaling.", choices=SYMMETRIZE)
    pairs: int = option(20000, "Sampled (a, b) pairs for betweenness.", minimum=1)
    max_states: int = option(2000, "Without --env: at most this many distinct dataset states (a seeded random subset).", minimum=2)
    seed: int = option(0, "Seed of the pair sample and the state subset.")
    device: str = device_option()
    force: bool = force_option()


def evaluate_bottlenecks(
    metric: Any,
    config: BottleneckConfig | None = None,
    *,
    env_id: str | None = None,
    dataset: Any | None = None,
    obs_shape: tuple[int, ...] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    plot: str | os.PathLike | None = None,
) -> tuple[dict[str, Any], list[tuple[Any, float]]]:
    """Rank states by ``config.ranking`` of the learned distance; compare with exact MAD and networkx on a world.

    Returns the flat report and the top-k (state or observation, score) list.
    """
    cfg = config or BottleneckConfig()
    check_config(cfg)
    top, ranking, how, n_pairs, max_states = cfg.top, cfg.ranking, cfg.symmetrize, cfg.pairs, cfg.max_states
    rng = np.random.default_rng(cfg.seed)
    report: dict[str, Any] = {"ranking": ranking, "symmetrize": how, "top_k": top}
    if env_id is not None:
        mode = "image" if obs_shape is not None and len(obs_shape) == 3 else "vector"
        env, graph = world_graph(env_id, obs_mode=mode, **(env_kwargs or {}))
        if obs_shape is not None:
            from madrep.eval.env_rule import check_env

            check_env(getattr(metric, "path", "the embedding"), getattr(metric, "config", {}), env_id, graph.observations.shape[1:],
                      obs_shape, force=cfg.force)
        obs = graph.observations
        learned = symmetrize(distance_matrix(metric, obs, obs), how)
        exact = symmetrize(graph.distances, how)
        scores = rank_scores(learned, ranking, rng, n_pairs)
        ref = {
            "learned_closeness": centrality(learned),
            "exact_closeness": centrality(exact),
            "learned_betweenness": mad_betweenness(learned, np.random.default_rng(cfg.seed), n_pairs),
            "exact_betweenness": mad_betweenness(exact, np.random.default_rng(cfg.seed), n_pairs),
            **graph_centralities(graph),
        }
        k = min(top, graph.n_states)
        report.update({"env_id": env_id, "n_states": int(graph.n_states)})
        for name in ("exact_closeness", "exact_betweenness", "nx_closeness", "nx_betweenness"):
            rho, ov = _compare(scores, ref[name], k)
            report[f"spearman_vs_{name}"], report[f"overlap_vs_{name}"] = rho, ov
        rho, ov = _compare(ref["exact_closeness"], ref["nx_betweenness"], k)
        report["spearman_exact_closeness_vs_nx_betweenness"], report["overlap_exact_closeness_vs_nx_betweenness"] = rho, ov
        idx = top_k(scores, k)
        items = env.item_kinds.tolist()
        if len(env.items):
            key = np.asarray(env.items[0])
            report["mean_top_k_distance_to_first_item"] = float(np.abs(graph.states[idx, :2] - key).sum(1).mean())
            report["mean_distance_to_first_item"] = float(np.abs(graph.states[:, :2] - key).sum(1).mean())
            report["first_item"] = items[0]
        tops = [(tuple(int(v) for v in graph.states[i]), float(scores[i])) for i in idx]
        if plot is not None:
            plot_region_map(env, graph, scores, plot, title=f"MAD {ranking} on {env_id}", categorical=False, marks=idx)
            report["plot"] = str(plot)
        return report, tops
    if dataset is None:
        raise BadInput("give --env (a grid world) or --dataset (score its distinct observations)")
    obs = dataset.observations
    first = np.sort(observation_ids(obs)[1])
    if len(first) < 2:
        raise BadInput(f"{dataset.source or 'dataset'}: has a single distinct state; centrality needs at least two")
    if len(first) > max_states:
        first = np.sort(rng.choice(first, size=max_states, replace=False))
    states = obs[first]
    learned = symmetrize(distance_matrix(metric, states, states), how)
    scores = rank_scores(learned, ranking, rng, n_pairs)
    k = min(top, len(states))
    idx = top_k(scores, k)
    report.update({"n_states": int(len(states)), "dataset": str(dataset.source or "")})
    tops = [(np.round(states[i].reshape(-1)[:8], 3).tolist(), float(scores[i])) for i in idx]
    if plot is not None and states.ndim == 2 and states.shape[1] >= 2:
        _scatter(states, scores, idx, plot, f"MAD {ranking} over dataset states")
        report["plot"] = str(plot)
    return report, tops


def _scatter(states: np.ndarray, scores: np.ndarray, idx: np.ndarray, path: str | os.PathLike, title: str) -> Path:
    from madrep.eval.plots import pyplot

    plt = pyplot()

    from madrep.eval.plots import save_png

    fig, ax = plt.subplots(figsize=(5, 4.2))
    sc = ax.scatter(states[:, 0], states[:, 1], c=scores, s=8, cmap="viridis")
    ax.scatter(states[idx, 0], states[idx, 1], marker="x", c="red", s=40)
    fig.colorbar(sc, ax=ax)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("obs[0]")
    ax.set_ylabel("obs[1]")
    fig.tight_layout()
    path = save_png(fig, path)
    return Path(path)


def format_bottlenecks(report: dict[str, Any], tops: list[tuple[Any, float]]) -> str:
    """The report as an aligned table, then the top-k states."""
    ranks = format_table([(i, str(s), f"{v:.5g}") for i, (s, v) in enumerate(tops, 1)], ("rank", "state", "score"), align="rll", rule=False)
    return format_table(list(report.items()), align="ll") + "\n\n" + ranks
