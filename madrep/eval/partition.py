"""State partitions: MAD centroid partitions (thesis §7.2) and partition properties (§4.1-4.2).

A partition is anything with ``assign(obs) -> (N,) int`` region ids: a learned compression
function (g(s) = argmax_z f_psi(z|s), §6.1.2) or a set of MAD centroids with g(s, C) (eq. 7.13).
Both are evaluated by the same code on a world with a known state graph:

* number of regions, maximum subMDP size M = max_i |S_i ∪ E_i| (Def. 2),
* exit states E = ∪_i E_i, E_i = {e ∉ S_i : P(e | s, a) > 0 for some s ∈ S_i} (Defs. 1, 4): the
  states *entered* when a transition leaves a region (they belong to the neighbouring region),
* strong connectivity of every induced subMDP (Def. 5): a subMDP terminates on its exits, so
  policies start inside S_i; M_i is strongly connected iff the graph induced on S_i is (every
  exit is then reachable from every internal state, by definition of E_i),
* candidate equivalent subMDPs (Def. 3): regions whose graphs on S_i ∪ E_i (edges from S_i) are
  isomorphic with internal states mapped to internal states and exits to exits; actions and
  rewards are not compared, so these are candidates (K = number of classes),
* agreement with the world's known regions (rooms; for KeyDoor worlds the has-key flag): ARI,
  NMI and the misassigned fraction after optimal matching of regions to rooms.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from madrep.errors import BadInput
from madrep.runs import check_obs_shape


class Metric(Protocol):
    def distance(self, src_obs: np.ndarray, dst_obs: np.ndarray) -> np.ndarray: ...


class Partition(Protocol):
    n_regions: int

    def assign(self, obs: np.ndarray) -> np.ndarray: ...


# ---------------------------------------------------------------------- distances
def distance_matrix(metric: Metric, src: np.ndarray, dst: np.ndarray, rows: int = 256) -> np.ndarray:
    """D[a, b] = metric.distance(src[a], dst[b]), batched (embeds each observation once when it can)."""
    src, dst = np.asarray(src), np.asarray(dst)
    if hasattr(metric, "pairwise"):
        return np.asarray(metric.pairwise(src, dst), dtype=np.float64)
    out = np.empty((len(src), len(dst)))
    for k in range(0, len(src), rows):
        a = src[k : k + rows]
        s = np.repeat(a, len(dst), axis=0)
        d = np.tile(dst, (len(a),) + (1,) * (dst.ndim - 1))
        out[k : k + len(a)] = np.asarray(metric.distance(s, d), dtype=np.float64).reshape(len(a), len(dst))
    return out


class ExactMetric:
    """Exact d_MAD over a StateGraph as a ``distance(src_obs, dst_obs)`` metric (ground truth)."""

    def __init__(self, graph: Any) -> None:
        self.graph = graph
        self.obs_shape = tuple(graph.observations.shape[1:])

    def distance(self, src_obs: np.ndarray, dst_obs: np.ndarray) -> np.ndarray:
        i, j = self.graph.nearest_index(np.asarray(src_obs)), self.graph.nearest_index(np.asarray(dst_obs))
        d = self.graph.distances[np.maximum(i, 0), np.maximum(j, 0)]
        return np.where((i >= 0) & (j >= 0), d, np.inf)

    def pairwise(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        i, j = self.graph.nearest_index(np.asarray(src)), self.graph.nearest_index(np.asarray(dst))
        d = self.graph.distances[np.maximum(i, 0)[:, None], np.maximum(j, 0)[None, :]]
        return np.where((i >= 0)[:, None] & (j >= 0)[None, :], d, np.inf)


# ---------------------------------------------------------------------- MAD centroid partition
def unique_in_order(observations: np.ndarray) -> np.ndarray:
    """Indices of the first occurrence of every distinct observation, in dataset (trajectory) order."""
    flat = np.ascontiguousarray(np.asarray(observations).reshape(len(observations), -1))
    _, first = np.unique(flat, axis=0, return_index=True)
    return np.sort(first)


def mad_centroids(metric: Metric, observations: np.ndarray, threshold: float, chunk: int = 4096) -> np.ndarray:
    """Algorithm 7.1: indices of the centroids C chosen among ``observations`` taken in order.

    State s becomes a centroid iff d_MAD(c, s) > d_t for every centroid c chosen before it (the
    first state always does). Exactly the sequential rule, vectorised: keep the running minimum
    of d(C, s) over all later states; the next centroid is the first state whose minimum exceeds
    d_t, and adding it costs one batched distance call over the states after it. (Algorithm 7.1
    tests s but adds s'; we test and add the same state. The online re-training of d_MAD and the
    unspecified "Refine C" step are not part of this offline version.)
    """
    obs = np.asarray(observations)
    n = len(obs)
    if n == 0:
        raise BadInput("MAD centroid partition: no observations")
    if not threshold >= 0:
        raise BadInput(f"--threshold must be >= 0, got {threshold}")
    latent = hasattr(metric, "embed") and hasattr(metric, "distance_z")
    z = metric.embed(obs) if latent else None  # embed every state once, then distances in latent space

    def from_state(i: int, lo: int, hi: int) -> np.ndarray:
        if latent:
            return np.asarray(metric.distance_z(z[i][None], z[lo:hi]), dtype=np.float64).reshape(-1)
        return distance_matrix(metric, obs[i : i + 1], obs[lo:hi])[0]

    best = np.full(n, np.inf)
    centroids: list[int] = []
    i = 0
    while i < n:
        centroids.append(i)
        if i + 1 >= n:
            break
        d = np.concatenate([from_state(i, k, min(k + chunk, n)) for k in range(i + 1, n, chunk)])
        best[i + 1 :] = np.minimum(best[i + 1 :], d)
        far = np.nonzero(best[i + 1 :] > threshold)[0]
        if len(far) == 0:
            break
        i = i + 1 + int(far[0])
    return np.asarray(centroids, dtype=np.int64)


def nearest_centroid(d_cs: np.ndarray) -> np.ndarray:
    """g(s, C) of eq. 7.13 from D[c, s] = d_MAD(c, s): the first centroid of minimum distance."""
    return np.argmin(d_cs, axis=0).astype(np.int64)


@dataclass
class CentroidPartition:
    """A MAD centroid partition: centroid observations C and the metric that assigns g(s, C)."""

    metric: Metric
    centroids: np.ndarray  # (|C|, *obs_shape)
    threshold: float

    @property
    def n_regions(self) -> int:
        return len(self.centroids)

    def assign(self, obs: np.ndarray) -> np.ndarray:
        return nearest_centroid(distance_matrix(self.metric, self.centroids, np.asarray(obs)))


def centroid_partition(metric: Metric, observations: np.ndarray, threshold: float) -> CentroidPartition:
    """Algorithm 7.1 over the distinct observations of a dataset, in trajectory order.

    Repeats of an observation cannot add a centroid (d_MAD(s, s) = 0 <= d_t), so only first
    occurrences are scanned.
    """
    obs = np.asarray(observations)
    first = unique_in_order(obs)
    idx = mad_centroids(metric, obs[first], threshold)
    return CentroidPartition(metric, obs[first[idx]], float(threshold))


@dataclass
class CompressionPartition:
    """g(s) = argmax_z f_psi(z|s) of a trained compression function as a partition."""

    compression: Any

    @property
    def n_regions(self) -> int:
        return int(self.compression.n_regions)

    def assign(self, obs: np.ndarray) -> np.ndarray:
        return self.compression.region(obs)


# ---------------------------------------------------------------------- properties (§4.2)
def exit_states(adjacency: csr_matrix, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exit sets of Def. 1 / Def. 4: (region, exit state) pairs (i, e) with e ∈ E_i, and E = ∪ E_i."""
    coo = adjacency.tocoo()
    src, dst = coo.row, coo.col
    zs, zd = labels[src], labels[dst]
    cross = (zs >= 0) & (zs != zd)
    pairs = np.unique(np.stack([zs[cross], dst[cross]], axis=1), axis=0) if cross.any() else np.zeros((0, 2), np.int64)
    return pairs, np.unique(pairs[:, 1])


def max_submdp_size(labels: np.ndarray, exit_pairs: np.ndarray, n_regions: int) -> tuple[int, np.ndarray]:
    """Def. 2: M = max_i |S_i ∪ E_i| and the size of every subMDP (S_i and E_i are disjoint)."""
    internal = np.bincount(labels[labels >= 0], minlength=n_regions)
    exits = np.bincount(exit_pairs[:, 0], minlength=n_regions) if len(exit_pairs) else np.zeros(n_regions, np.int64)
    sizes = internal + exits
    return int(sizes.max()) if len(sizes) else 0, sizes


def strongly_connected_regions(adjacency: csr_matrix, labels: np.ndarray, n_regions: int) -> np.ndarray:
    """Def. 5 per region: whether the graph induced on S_i has a single strong component."""
    coo = adjacency.tocoo()
    keep = (labels[coo.row] == labels[coo.col]) & (labels[coo.row] >= 0)
    n = adjacency.shape[0]
    inner = csr_matrix((np.ones(int(keep.sum())), (coo.row[keep], coo.col[keep])), shape=(n, n))
    _, comp = connected_components(inner, directed=True, connection="strong")
    live = labels >= 0
    pairs = np.unique(np.stack([labels[live], comp[live]], axis=1), axis=0)
    n_comp = np.bincount(pairs[:, 0], minlength=n_regions)
    return n_comp == 1


def equivalence_classes(adjacency: csr_matrix, labels: np.ndarray, exit_pairs: np.ndarray, n_regions: int) -> np.ndarray:
    """Def. 3 candidates: class id of every used region (-1 if unused) by exit-labelled graph isomorphism.

    Regions are grouped by a Weisfeiler-Lehman hash first, then checked pairwise with networkx's
    isomorphism test inside each group (cheap for the few regions of a partition).
    """
    import warnings

    import networkx as nx
    from networkx.algorithms.isomorphism import categorical_node_match

    coo = adjacency.tocoo()
    graphs: dict[int, Any] = {}
    for z in np.unique(labels[labels >= 0]):
        inside = labels[coo.row] == z
        g = nx.DiGraph()
        internal = np.nonzero(labels == z)[0]
        exits = exit_pairs[exit_pairs[:, 0] == z, 1] if len(exit_pairs) else np.zeros(0, np.int64)
        g.add_nodes_from(internal.tolist(), exit=0)
        g.add_nodes_from(exits.tolist(), exit=1)
        g.add_edges_from(zip(coo.row[inside].tolist(), coo.col[inside].tolist()))
        graphs[int(z)] = g
    classes = np.full(n_regions, -1, dtype=np.int64)
    reps: list[tuple[str, int]] = []
    match = categorical_node_match("exit", 0)
    for z, g in graphs.items():
        with warnings.catch_warnings():  # networkx 3.5 notes that directed hashes changed
            warnings.simplefilter("ignore")
            h = nx.weisfeiler_lehman_graph_hash(g, node_attr="exit", iterations=3)
        for k, (rh, rz) in enumerate(reps):
            if rh == h and nx.is_isomorphic(g, graphs[rz], node_match=match):
                classes[z] = k
                break
        else:
            classes[z] = len(reps)
            reps.append((h, z))
    return classes


def matched_error(reference: np.ndarray, labels: np.ndarray) -> float:
    """Fraction of states whose region differs from its room after the best one-to-one matching.

    Regions and rooms are matched by maximum overlap (scipy ``linear_sum_assignment``); states of
    unmatched regions count as errors.
    """
    ref_ids, r = np.unique(reference, return_inverse=True)
    lab_ids, l = np.unique(labels, return_inverse=True)
    overlap = np.zeros((len(lab_ids), len(ref_ids)), dtype=np.int64)
    np.add.at(overlap, (l, r), 1)
    rows, cols = linear_sum_assignment(-overlap)
    return float(1.0 - overlap[rows, cols].sum() / len(reference))


def partition_properties(graph: Any, labels: np.ndarray, reference: np.ndarray | None = None,
                         doorways: np.ndarray | None = None) -> dict[str, Any]:
    """Every property of §4.2 (and agreement with ``reference`` rooms) of region ``labels`` over a StateGraph.

    Terminal states belong to no region (Def. 1 partitions the non-terminal states) but can be exits.
    A doorway cell belongs to either of the rooms it joins, so with a ``doorways`` mask the
    agreement is also reported over the other states (``ari_rooms``, ``matched_error_rooms``).
    """
    from sklearn.metrics import adjusted_rand_score, normalized_mutual_info_score

    labels = np.asarray(labels, dtype=np.int64).copy()
    labels[graph.terminal] = -1
    used = np.unique(labels[labels >= 0])
    remap = np.full(int(labels.max()) + 1 if len(used) else 1, -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    z = np.where(labels >= 0, remap[np.maximum(labels, 0)], -1)
    L = len(used)
    pairs, exits = exit_states(graph.adjacency, z)
    m, sizes = max_submdp_size(z, pairs, L)
    strong = strongly_connected_regions(graph.adjacency, z, L)
    classes = equivalence_classes(graph.adjacency, z, pairs, L)
    internal = np.bincount(z[z >= 0], minlength=L)
    out: dict[str, Any] = {
        "n_states": int((z >= 0).sum()),
        "n_regions": int(L),
        "max_submdp_size": m,
        "min_region_size": int(internal.min()) if L else 0,
        "max_region_size": int(internal.max()) if L else 0,
        "n_exit_states": int(len(exits)),
        "all_strongly_connected": bool(strong.all()),
        "n_strongly_connected": int(strong.sum()),
        "n_equivalence_classes": int(len(np.unique(classes[classes >= 0]))),
    }
    if reference is not None:
        live = z >= 0
        ref = np.asarray(reference)[live]
        out["n_reference_regions"] = int(len(np.unique(ref)))
        out["ari"] = float(adjusted_rand_score(ref, z[live]))
        out["nmi"] = float(normalized_mutual_info_score(ref, z[live]))
        out["matched_error"] = matched_error(ref, z[live])
        if doorways is not None:
            keep = live & ~np.asarray(doorways, dtype=bool)
            ref_k = np.asarray(reference)[keep]
            out["n_doorway_states"] = int((live & doorways).sum())
            out["ari_rooms"] = float(adjusted_rand_score(ref_k, z[keep]))
            out["matched_error_rooms"] = matched_error(ref_k, z[keep])
    out["_detail"] = {"labels": z, "exits": exits, "sizes": sizes, "strong": strong, "classes": classes}
    return out


# ---------------------------------------------------------------------- worlds and plots
def world_graph(env_id: str, obs_mode: str = "vector", **kwargs: Any) -> tuple[Any, Any]:
    """(GridWorld, StateGraph) of a madrep grid world, observations in ``obs_mode``."""
    from madrep.envs import grid_state_graph, is_discrete_world, make

    if not is_discrete_world(env_id):
        raise BadInput(f"--env {env_id}: partition properties need a grid world with a known state graph")
    env = make(env_id, obs_mode=obs_mode, **kwargs).unwrapped
    return env, grid_state_graph(env)


def reference_regions(env: Any, graph: Any) -> np.ndarray | None:
    """Known rooms of the world (has-key flag for inventory worlds), or None when it has none."""
    if getattr(env.grid_spec, "regions", None) is None:
        return None
    return env.room_labels(graph.states)


def doorway_states(env: Any, graph: Any) -> np.ndarray:
    """Doorway cells (walls on both sides along one axis, as in ``madrep.envs.grid.room_map``)."""
    wall = np.pad(env.wall, 1, constant_values=True)
    x, y = graph.states[:, 0] + 1, graph.states[:, 1] + 1
    return (wall[y, x - 1] & wall[y, x + 1]) | (wall[y - 1, x] & wall[y + 1, x])


def plot_region_map(env: Any, graph: Any, values: np.ndarray, path: str | os.PathLike, *, title: str = "",
                    categorical: bool = True, marks: np.ndarray | None = None, cmap: str | None = None) -> Path:
    """Values per state drawn on the grid, one panel per inventory value (Fig. 6.1, 6.2, 7.2).

    ``marks`` (state indices) are drawn as white crosses (centroids, top-k states).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from madrep.eval.plots import save_png

    inv = graph.states[:, 2]
    layers = np.unique(inv)
    fig, axes = plt.subplots(1, len(layers), figsize=(4.2 * len(layers), 4.2), squeeze=False)
    n_colors = int(values.max()) + 1 if categorical and len(values) else 0
    cm = plt.get_cmap(cmap or ("tab20" if n_colors > 10 else "tab10") if categorical else (cmap or "viridis"))
    for ax, k in zip(axes[0], layers):
        img = np.full((env.height, env.width), np.nan)
        sel = inv == k
        img[graph.states[sel, 1], graph.states[sel, 0]] = np.mod(values[sel], 20) if categorical else values[sel]
        vmax = (20 if n_colors > 10 else 10) - 0.5 if categorical else np.nanmax(values)
        im = ax.imshow(np.ma.masked_invalid(img), cmap=cm, vmin=-0.5 if categorical else np.nanmin(values), vmax=vmax,
                       interpolation="nearest")
        walls = np.where(env.wall, 1.0, np.nan)
        ax.imshow(np.ma.masked_invalid(walls), cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
        if marks is not None and len(marks):
            mk = marks[inv[marks] == k]
            ax.scatter(graph.states[mk, 0], graph.states[mk, 1], marker="x", c="white", s=40, linewidths=2)
        for (ix, iy), kind in zip(env.items, env.item_kinds):
            ax.text(ix, iy, kind, ha="center", va="center", color="black", fontsize=9, weight="bold")
        if len(layers) > 1:
            ax.set_title(f"inventory = {int(k)}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        if not categorical:
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = save_png(fig, path)
    return path


def format_table(rows: list[tuple[str, Any]]) -> str:
    """Two aligned columns: name, value."""
    w = max(len(k) for k, _ in rows)
    out = []
    for k, v in rows:
        s = f"{v:.4f}" if isinstance(v, float) else str(v)
        out.append(f"{k.ljust(w)}  {s}")
    return "\n".join(out)


# ---------------------------------------------------------------------- the `eval partition` command
def evaluate_partition(
    partition: Partition,
    *,
    env_id: str | None = None,
    dataset: Any | None = None,
    obs_shape: tuple[int, ...] | None = None,
    env_kwargs: dict[str, Any] | None = None,
    plot: str | os.PathLike | None = None,
    title: str = "",
) -> dict[str, Any]:
    """Partition properties on ``env_id``'s state graph and/or region statistics over ``dataset``.

    Returns a flat dict of figures (the ``--report`` JSON).
    """
    report: dict[str, Any] = {"kind": type(partition).__name__, "n_regions_model": int(partition.n_regions)}
    if isinstance(partition, CentroidPartition):
        report["threshold"] = partition.threshold
    if env_id is None and dataset is None:
        raise BadInput("give --env (a grid world with a known state graph) or --dataset to evaluate a partition on")
    if env_id is not None:
        mode = "image" if obs_shape is not None and len(obs_shape) == 3 else "vector"
        env, graph = world_graph(env_id, obs_mode=mode, **(env_kwargs or {}))
        if obs_shape is not None:
            check_obs_shape(graph.observations.shape[1:], obs_shape, f"--env {env_id}", "the partition")
        labels = partition.assign(graph.observations)
        ref = reference_regions(env, graph)
        doors = doorway_states(env, graph) if ref is not None and env.grid_spec.regions == "rooms" else None
        props = partition_properties(graph, labels, ref, doors)
        detail = props.pop("_detail")
        report.update({"env_id": env_id, **props})
        if plot is not None:
            marks = None
            if isinstance(partition, CentroidPartition):
                marks = graph.nearest_index(partition.centroids)
                marks = marks[marks >= 0]
            plot_region_map(env, graph, np.where(detail["labels"] >= 0, detail["labels"], np.nan), plot,
                            title=title or f"{report['kind']} on {env_id}", marks=marks)
            report["plot"] = str(plot)
    if dataset is not None:
        report.update(dataset_region_stats(partition, dataset))
        if plot is not None and env_id is None:
            if dataset.observations.ndim != 2 or dataset.observations.shape[1] != 2:
                raise BadInput(f"--plot without --env draws 2-D vector observations (e.g. MountainCar position, velocity); "
                               f"{dataset.source or 'dataset'} has observations of shape {dataset.obs_shape}")
            plot_region_plane(partition, dataset.observations, plot, title=title or f"{report['kind']} over the dataset's states")
            report["plot"] = str(plot)
    return report


def plot_region_plane(partition: Partition, observations: np.ndarray, path: str | os.PathLike, *, title: str = "",
                      resolution: int = 200, axes: tuple[str, str] = ("position", "velocity")) -> Path:
    """Regions of 2-D vector observations over the box the data spans, data points on top (Fig. 6.7)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from madrep.eval.plots import save_png

    obs = np.asarray(observations, dtype=np.float32)
    lo, hi = obs.min(0), obs.max(0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution))
    grid = np.stack([gx.ravel(), gy.ravel()], 1).astype(obs.dtype)
    z = partition.assign(grid).reshape(resolution, resolution)
    k = max(int(partition.n_regions), int(z.max()) + 1)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.imshow(z, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), aspect="auto", cmap="tab20" if k > 10 else "tab10",
              vmin=-0.5, vmax=(20 if k > 10 else 10) - 0.5, interpolation="nearest")
    sub = obs[np.linspace(0, len(obs) - 1, min(len(obs), 3000)).astype(int)]
    ax.scatter(sub[:, 0], sub[:, 1], s=1, c="black", alpha=0.3)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = save_png(fig, path)
    return path


def dataset_region_stats(partition: Partition, dataset: Any) -> dict[str, Any]:
    """Regions over a dataset: regions used, distinct states per region, fraction of region-changing steps."""
    obs = dataset.observations
    flat = np.ascontiguousarray(obs.reshape(len(obs), -1))
    _, first, inv = np.unique(flat, axis=0, return_index=True, return_inverse=True)
    lab_u = partition.assign(obs[first])
    z = lab_u[inv.reshape(-1)]
    i = dataset.step_obs_index()
    counts = np.bincount(lab_u, minlength=partition.n_regions)
    return {
        "dataset_distinct_states": int(len(first)),
        "dataset_regions_used": int((counts > 0).sum()),
        "dataset_region_change_rate": float((z[i] != z[i + 1]).mean()) if len(i) else 0.0,
        "dataset_max_region_states": int(counts.max()),
    }
