"""``madrep eval partition``: the properties of a state partition (thesis §4.1-4.2).

A partition (``madrep.algorithms.partition``: a compression function or MAD centroids) is
evaluated on a world with a known state graph:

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
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from madrep.algorithms.partition import CentroidPartition, Partition
from madrep.eval.plots import plot_region_map, plot_region_plane
from madrep.data.samplers import observation_ids
from madrep.envs.regions import doorway_states, reference_regions, world_graph
from madrep.errors import BadInput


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
    run: Any = "the partition",
    run_config: dict[str, Any] | None = None,
    force: bool = False,
) -> dict[str, Any]:
    """Partition properties on ``env_id``'s state graph and/or region statistics over ``dataset``.

    ``run`` (its config.json ``run_config``) is what the partition came from: on an ``env_id`` it was not made on it
    is refused unless ``force`` (:func:`madrep.load.check_env`).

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
            from madrep.eval.env_rule import check_env

            check_env(run, run_config or {}, env_id, graph.observations.shape[1:], obs_shape, force=force)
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


def dataset_region_stats(partition: Partition, dataset: Any) -> dict[str, Any]:
    """Regions over a dataset: regions used, distinct states per region, fraction of region-changing steps."""
    obs = dataset.observations
    inv, first = observation_ids(obs)
    lab_u = partition.assign(obs[first])
    z = lab_u[inv]
    i = dataset.step_obs_index()
    counts = np.bincount(lab_u, minlength=partition.n_regions)
    return {
        "dataset_distinct_states": int(len(first)),
        "dataset_regions_used": int((counts > 0).sum()),
        "dataset_region_change_rate": float((z[i] != z[i + 1]).mean()) if len(i) else 0.0,
        "dataset_max_region_states": int(counts.max()),
    }
