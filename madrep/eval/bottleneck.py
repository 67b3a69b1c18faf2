"""Bottleneck states from the Minimum Action Distance (thesis §7.3, eq. 7.15, Fig. 7.2).

centrality(s) = (sum_{s'} d_MAD(s, s'))^-1 over the states of a world (or the distinct
observations of a dataset), from a batched matrix of learned distances.

Directed and unreachable distances. d_MAD is directed (a key, once picked up, cannot be put
back: d_MAD(has-key, no-key) = inf) and a learned estimate is asymmetric too. By default the
matrix is symmetrised with the minimum, d(s, s') := min(d(s, s'), d(s', s)), "how far apart are
s and s' in either direction", which is finite whenever one is reachable from the other; pairs
that stay unreachable (inf) are ignored, and a state that reaches only r of the n - 1 others is
scaled down by r / (n - 1) (the Wasserman-Faust correction networkx uses):

    centrality(s) = (r / (n - 1)) * r / sum_{s' reachable} d(s, s')

With every pair finite this is (n - 1) times eq. 7.15: the same ranking.

Rankings. ``closeness`` (the default) is eq. 7.15: it needs nothing but the learned distance and
is what the thesis uses (Fig. 7.2: highest around the key of KeyDoorGridWorld, which joins the
no-key and has-key halves). ``betweenness`` is the fraction of (sampled) pairs (a, b) with s on a
shortest path, d(a, s) + d(s, b) <= d(a, b) + tol, computed from the same matrix; it singles out
doorways in the four-room task, where closeness peaks in the middle of the map instead.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import spearmanr

from madrep.errors import BadInput
from madrep.runs import check_obs_shape
from madrep.eval.partition import distance_matrix, format_table, plot_region_map, world_graph

RANKINGS = ("closeness", "betweenness")
SYMMETRIZE = ("min", "none")


def symmetrize(d: np.ndarray, how: str = "min") -> np.ndarray:
    """min(d(s, s'), d(s', s)) for ``how="min"``; the directed matrix (outgoing) for ``"none"``."""
    if how == "min":
        return np.minimum(d, d.T)
    if how == "none":
        return d
    raise BadInput(f"--symmetrize must be one of {', '.join(SYMMETRIZE)}, got {how!r}")


def centrality(d: np.ndarray) -> np.ndarray:
    """Eq. 7.15 per row of D[s, s'] (self and unreachable pairs ignored, Wasserman-Faust scaled)."""
    d = np.asarray(d, dtype=np.float64)
    n = len(d)
    ok = np.isfinite(d) & ~np.eye(n, dtype=bool)
    total = np.where(ok, d, 0.0).sum(1)
    r = ok.sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(total > 0, (r / max(n - 1, 1)) * r / total, 0.0)
    return c


def mad_betweenness(d: np.ndarray, rng: np.random.Generator, n_pairs: int = 20000, tol: float = 0.5, chunk: int = 2048) -> np.ndarray:
    """Fraction of sampled pairs (a, b), a != b with finite d(a, b), that s lies on a shortest path of.

    s is on a shortest a -> b path iff d(a, s) + d(s, b) <= d(a, b) + tol (a, b themselves excluded);
    ``tol`` = 0.5 step absorbs the error of a learned distance.
    """
    d = np.asarray(d, dtype=np.float64)
    n = len(d)
    a, b = rng.integers(n, size=n_pairs), rng.integers(n, size=n_pairs)
    keep = (a != b) & np.isfinite(d[a, b])
    a, b = a[keep], b[keep]
    count = np.zeros(n)
    for k in range(0, len(a), chunk):
        aa, bb = a[k : k + chunk], b[k : k + chunk]
        on = d[aa, :] + d[:, bb].T <= d[aa, bb][:, None] + tol  # (P, n)
        on[np.arange(len(aa)), aa] = False
        on[np.arange(len(aa)), bb] = False
        count += on.sum(0)
    return count / max(len(a), 1)


def top_k(scores: np.ndarray, k: int) -> np.ndarray:
    """Indices of the k highest scores (ties by index)."""
    return np.argsort(-np.asarray(scores), kind="stable")[:k]


def overlap_at_k(a: np.ndarray, b: np.ndarray, k: int) -> float:
    """|top-k(a) ∩ top-k(b)| / k."""
    return len(set(top_k(a, k).tolist()) & set(top_k(b, k).tolist())) / max(k, 1)


def rank_scores(d: np.ndarray, ranking: str, rng: np.random.Generator, n_pairs: int) -> np.ndarray:
    if ranking == "closeness":
        return centrality(d)
    if ranking == "betweenness":
        return mad_betweenness(d, rng, n_pairs)
    raise BadInput(f"--ranking must be one of {', '.join(RANKINGS)}, got {ranking!r}")


def graph_centralities(graph: Any) -> dict[str, np.ndarray]:
    """networkx closeness (outgoing distances, Wasserman-Faust) and betweenness on the state graph."""
    import networkx as nx

    g = nx.from_scipy_sparse_array(graph.adjacency, create_using=nx.DiGraph)
    n = graph.n_states
    close = nx.closeness_centrality(g.reverse(copy=True))  # networkx uses incoming distances
    between = nx.betweenness_centrality(g)
    return {"nx_closeness": np.array([close[i] for i in range(n)]), "nx_betweenness": np.array([between[i] for i in range(n)])}


def _compare(a: np.ndarray, b: np.ndarray, k: int) -> tuple[float, float]:
    rho = spearmanr(a, b).statistic
    return float(rho) if np.isfinite(rho) else 0.0, overlap_at_k(a, b, k)


def evaluate_bottlenecks(
    metric: Any,
    *,
    env_id: str | None = None,
    dataset: Any | None = None,
    obs_shape: tuple[int, ...] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    top: int = 10,
    ranking: str = "closeness",
    how: str = "min",
    n_pairs: int = 20000,
    max_states: int = 2000,
    seed: int = 0,
    plot: str | os.PathLike | None = None,
) -> tuple[dict[str, Any], list[tuple[Any, float]]]:
    """Rank states by ``ranking`` of the learned distance; compare with exact MAD and networkx on a world.

    Returns the flat report and the top-k (state or observation, score) list.
    """
    if ranking not in RANKINGS:
        raise BadInput(f"--ranking must be one of {', '.join(RANKINGS)}, got {ranking!r}")
    if top < 1:
        raise BadInput(f"--top-k must be >= 1, got {top}")
    rng = np.random.default_rng(seed)
    report: dict[str, Any] = {"ranking": ranking, "symmetrize": how, "top_k": top}
    if env_id is not None:
        mode = "image" if obs_shape is not None and len(obs_shape) == 3 else "vector"
        env, graph = world_graph(env_id, obs_mode=mode, **(env_kwargs or {}))
        if obs_shape is not None:
            check_obs_shape(graph.observations.shape[1:], obs_shape, f"--env {env_id}", "the embedding")
        obs = graph.observations
        learned = symmetrize(distance_matrix(metric, obs, obs), how)
        exact = symmetrize(graph.distances, how)
        scores = rank_scores(learned, ranking, rng, n_pairs)
        ref = {
            "learned_closeness": centrality(learned),
            "exact_closeness": centrality(exact),
            "learned_betweenness": mad_betweenness(learned, np.random.default_rng(seed), n_pairs),
            "exact_betweenness": mad_betweenness(exact, np.random.default_rng(seed), n_pairs),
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
    flat = np.ascontiguousarray(obs.reshape(len(obs), -1))
    _, first = np.unique(flat, axis=0, return_index=True)
    first = np.sort(first)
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
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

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
    rows = [(k, v) for k, v in report.items()]
    w = max(len(str(s)) for s, _ in tops) if tops else 5
    lines = [format_table(rows), "", f"{'rank':>4}  {'state'.ljust(w)}  score"]
    for i, (s, v) in enumerate(tops, 1):
        lines.append(f"{i:>4}  {str(s).ljust(w)}  {v:.5g}")
    return "\n".join(lines)
