"""A directed stitching graph over continuous observations, and shortest paths on it (no models here).

Where no observation repeats, the dataset's own transition graph is a set of disjoint chains: the
trajectories never meet. This module links them:

1. **Nodes.** Observations are scaled by the per-coordinate one-step displacement (one unit = one
   typical action; :class:`Coords`) and, in at most ``VOXEL_MAX_DIM`` coordinates, binned into voxels
   of ``voxel`` units (a fraction of a step): observations of one voxel are one node. This also bounds
   the graph: its size is the covered volume, not the number of transitions (the voxel grows when
   there are more than ``max_nodes`` nodes). In more coordinates (views of a state: a smooth lift,
   distractors, pixels; issue 27) a voxel grid fragments the low-dimensional set the data lie on, so
   the nodes are ``max_nodes`` **landmarks** instead: observations drawn uniformly, each observation
   joining its nearest landmark (a k-d tree; observations of more than ``PROJECT_ABOVE`` coordinates,
   such as frames, are first projected on their top principal components).
   **Barriers.** Where refused moves (an observation repeated exactly after a step) certify a thin
   one-way barrier (``madrep.data.refusals``: a door seen from behind, whose two sides are a step apart
   in space and far apart in actions), voxels are also split by the side of the barrier, observations
   between its two certified ends are nodes of their own, and stitching edges (3.) join only nodes of
   one side. Without refused moves nothing changes.
2. **Trajectory edges** u -> v for every observed step s_j -> s_{j+1} that changes node.
3. **Stitching edges** u' -> v for every trajectory edge u -> v and every node u' whose centre is
   within ``stitch`` x |c_v - c_u| of c_u: an observation near s_j reaches s_j's successor in about
   one step. The radius is *relative to the step itself*, so the stitched move s_i -> s_{j+1} always
   points the way the observed one did (its component along c_v - c_u is at least
   (1 - stitch) |c_v - c_u| > 0): edges stay directed, and one-way dynamics stay one-way (a
   symmetric neighbourhood graph would let a path walk back through a one-way gate).

Edge costs are 1 (``cost="hops"``) or the move's length divided by the 90th percentile of the
observed one-step move lengths (``cost="length"``: a geodesic through the data in units of a fast
step, so that a path along a trajectory rarely costs more than its number of steps, the upper bound
d_MAD <= d_TD). Between landmarks (a view of the state) that unit is local (:func:`local_units`): a
smooth view stretches some regions more than others, and a fast step there is longer. Shortest
paths are BFS (unit costs) or Dijkstra from K sampled source nodes, forwards (d(source -> v)) and backwards on the reversed graph (d(v -> source)), with K x V <= ``max_entries`` so memory stays
O(transitions + max_entries).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import shortest_path

from madrep.data.coords import KDTREE_MAX_DIM, VOXEL_MAX_DIM, Coords, knn
from madrep.data.dataset import Dataset
from madrep.data.refusals import barrier_codes, code_keys
from madrep.data.samplers import GraphPairSampler, transition_scale
from madrep.stitch_defaults import (GRAPH_MAX_ENTRIES, STITCH_COST, STITCH_DIRECTIONAL, STITCH_MAX_NODES, STITCH_NODES,
                                    STITCH_RADIUS, STITCH_UNIT_NEIGHBOURS, STITCH_VOXEL)


def step_scale(dataset: Dataset) -> np.ndarray:
    """Per-coordinate RMS displacement of one transition (``transition_scale``; coordinates that never move: 1)."""
    s = transition_scale(dataset)
    return np.where(s > 1e-12, s, 1.0)


def landmark_nodes(x: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Node id of every (scaled) observation: its nearest of ``n`` observations drawn uniformly (the landmarks);
    returns (node_of_obs, node centres = mean of each node's observations). Landmarks no observation joins
    (duplicates) are dropped."""
    marks = x[np.sort(rng.choice(len(x), min(n, len(x)), replace=False))]
    near = knn(marks, x, 1)[1][:, 0]
    _, node = np.unique(near, return_inverse=True)
    node = node.ravel().astype(np.int64)
    v = int(node.max()) + 1
    counts = np.bincount(node, minlength=v).astype(np.float64)
    centres = np.stack([np.bincount(node, weights=x[:, c], minlength=v) for c in range(x.shape[1])], 1) / counts[:, None]
    return node, centres


LOCAL_UNIT_PERCENTILE = 99  # a node's fast step: this percentile of the lengths of the steps that start in it
LOCAL_UNIT_MIN_STEPS = 20  # nodes with fewer steps take their neighbours' unit
LOCAL_UNIT_POWER = 0.5  # the unit is (local fast step / the median node's) ** this: half of the local step's variation
ALONG_COS, ALONG_PERCENTILE, ALONG_MIN_STEPS, ALONG_NEIGHBOURS = 0.8, 99, 10, 64  # directional_lengths' steps along an edge


def local_units(lengths: np.ndarray, start_node: np.ndarray, centres: np.ndarray, neighbours: int) -> np.ndarray:
    """(V,) unit of length at every node, relative to the median node: the fast step (``LOCAL_UNIT_PERCENTILE`` of the
    lengths of the steps starting in a node with at least ``LOCAL_UNIT_MIN_STEPS``) averaged over the node's
    ``neighbours`` nearest nodes and itself, to the power ``LOCAL_UNIT_POWER``.

    A smooth view of the state (a lift to 29 coordinates, frames through their principal components)
    stretches one region more than another, so one global unit makes the stretched regions look far.
    But a fast step is the view's stretch times the actor's speed, and the data cannot tell them apart;
    the average over many nodes follows the stretch, which varies slowly, and the power keeps half of
    the variation, so that where the actor is what varies (slower near walls) the unit errs by half.
    The stitching graph's own reference at cell centres, ratio CV with one unit / the full local unit /
    its square root (200k navigate steps): PointMaze_Large 29-D lift 0.082 / 0.062 / 0.070, frames
    0.069 / 0.046 / 0.050; PointMaze_Medium 29-D lift 0.078 / 0.082 / 0.079, frames 0.073 / 0.103 / 0.080.
    """
    v = len(centres)
    order = np.lexsort((lengths, start_node))
    count = np.bincount(start_node, minlength=v)
    start = np.concatenate([[0], np.cumsum(count)])[:-1]
    at = np.minimum(start + np.floor(LOCAL_UNIT_PERCENTILE / 100 * np.maximum(count - 1, 0)).astype(np.int64), len(order) - 1)
    fast = np.where(count >= LOCAL_UNIT_MIN_STEPS, lengths[order][at], np.nan)
    _, near = knn(centres, centres, min(neighbours + 1, v))
    pooled = fast[near]
    seen = np.isfinite(pooled)
    unit = np.where(seen.any(1), np.where(seen, pooled, 0.0).sum(1) / np.maximum(seen.sum(1), 1), np.nan)
    mid = np.nanmedian(unit) if np.isfinite(unit).any() else 1.0
    return np.where(np.isfinite(unit), unit / mid, 1.0) ** LOCAL_UNIT_POWER


def directional_lengths(moves: np.ndarray, start_node: np.ndarray, centres: np.ndarray, s: np.ndarray,
                        d: np.ndarray) -> np.ndarray:
    """(E,) length of each edge s -> d in fast steps along its own direction; NaN where too few steps point that way.
    ``moves``: (T, k) displacement of every step, ``start_node``: (T,) the node it starts in.

    The fast step along an edge is the ``ALONG_PERCENTILE`` of |step . u| over the steps whose direction is within
    |cos| > ``ALONG_COS`` of the edge's u, among the steps that start in the edge's source node and its
    ``ALONG_NEIGHBOURS`` nearest nodes (at least ``ALONG_MIN_STEPS`` of them). A view can stretch one direction
    more than another (a lift's Jacobian), which one unit per node cannot undo. Measured on the stitching graph at
    PointMaze_Large's cell centres, 29-D lift: ratio CV 0.041 against 0.070 with the isotropic local unit.
    """
    v = len(centres)
    length = np.linalg.norm(moves, axis=1)
    ok = length > 0
    unit, length, start = moves[ok] / length[ok, None], length[ok], start_node[ok]
    delta = centres[d] - centres[s]
    dl = np.maximum(np.linalg.norm(delta, axis=1), 1e-12)
    du = delta / dl[:, None]
    by_node, first = np.argsort(start, kind="stable"), np.concatenate([[0], np.cumsum(np.bincount(start, minlength=v))])
    by_edge, efirst = np.argsort(s, kind="stable"), np.concatenate([[0], np.cumsum(np.bincount(s, minlength=v))])
    near = knn(centres, centres, min(ALONG_NEIGHBOURS + 1, v))[1]
    fast = np.full(len(s), np.nan)
    for n in np.flatnonzero(np.diff(efirst)):  # per source node, one product: its edges against the steps around it
        es = by_edge[efirst[n] : efirst[n + 1]]
        idx = np.concatenate([by_node[first[m] : first[m + 1]] for m in near[n]])
        if not len(idx):
            continue
        cos = np.abs(unit[idx] @ du[es].T)
        count = (cos > ALONG_COS).sum(0)
        along = np.where(cos > ALONG_COS, length[idx, None] * cos, -np.inf)
        rank = count - 1 - np.floor(ALONG_PERCENTILE / 100 * np.maximum(count - 1, 0)).astype(np.int64)  # from the top
        top = int(rank.max()) + 1  # the percentile is near the top: select those rows, sort only them
        if top < len(idx):
            along = np.partition(along, len(idx) - top, axis=0)[len(idx) - top :]
        along = np.sort(along, axis=0)[::-1]
        fast[es] = np.where(count >= ALONG_MIN_STEPS, along[np.clip(rank, 0, len(along) - 1), np.arange(len(es))], np.nan)
    return dl / fast


def voxel_nodes(x: np.ndarray, voxel: float, side: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Node id of every (scaled) observation: its voxel floor(x / voxel), and its ``side`` (N,) of a barrier when
    given (``madrep.data.refusals``); returns (node_of_obs, node centres)."""
    keys = np.floor(x / voxel).astype(np.int64)
    keys -= keys.min(0)
    if side is not None:
        keys = np.concatenate([keys, side[:, None]], 1)
    _, node = np.unique(keys, axis=0, return_inverse=True)
    node = node.ravel().astype(np.int64)
    v = int(node.max()) + 1
    counts = np.bincount(node, minlength=v).astype(np.float64)
    centres = np.stack([np.bincount(node, weights=x[:, c], minlength=v) for c in range(x.shape[1])], 1) / counts[:, None]
    return node, centres


def stitched_edges(src: np.ndarray, dst: np.ndarray, centres: np.ndarray, stitch: float, neighbours: int = 16,
                   chunk: int = 1 << 21, side: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Stitching edges u' -> v for each trajectory edge u -> v and each u' with |c_u' - c_u| <= stitch |c_v - c_u|
    (and, given ``side`` (V,) of every node, on u's side of every barrier: ``side[u'] == side[u]``).

    Candidates u' are the ``neighbours`` nearest node centres of u (a k-d tree), so the edge count is
    at most (neighbours + 1) x the trajectory edges. Returns the new (src, dst), self-loops dropped.
    """
    if stitch <= 0 or len(src) == 0:
        return src[:0], dst[:0]
    k = min(neighbours + 1, len(centres))
    nd, nb = knn(centres, centres, k)
    nd, nb = nd.reshape(len(centres), k)[:, 1:], nb.reshape(len(centres), k)[:, 1:]
    length = np.linalg.norm(centres[dst] - centres[src], axis=1)
    out_s, out_d = [], []
    step = max(1, chunk // max(k - 1, 1))
    for lo in range(0, len(src), step):  # chunks bound the (edges x neighbours) candidate array
        s, d, L = src[lo : lo + step], dst[lo : lo + step], length[lo : lo + step]
        ok = nd[s] <= stitch * L[:, None]
        if side is not None:
            ok &= side[nb[s]] == side[s][:, None]
        cs, cd = nb[s][ok], np.broadcast_to(d[:, None], ok.shape)[ok]
        keep = cs != cd
        out_s.append(cs[keep])
        out_d.append(cd[keep])
    return np.concatenate(out_s).astype(np.int64), np.concatenate(out_d).astype(np.int64)


@dataclass
class StitchGraph:
    """Directed stitching graph over the observations of a dataset and BFS distances from/to K sources.

    ``dist_from[k, v]`` = shortest path from node ``sources[k]`` to v, ``dist_to[k, v]`` from v to
    ``sources[k]`` (inf: no path). Node v's observations are ``members[member_start[v]:member_start[v+1]]``.
    """

    node_of_obs: np.ndarray
    centres: np.ndarray  # (V, D) scaled node centres
    scale: np.ndarray  # (D,) per-coordinate step used to scale observations
    voxel: float
    adjacency: csr_matrix
    sources: np.ndarray
    dist_from: np.ndarray  # (K, V) float32
    dist_to: np.ndarray  # (K, V) float32
    members: np.ndarray
    member_start: np.ndarray
    info: dict
    core: np.ndarray | None = None  # (V,) bool: nodes of the largest strongly connected component
    unweighted: bool = True  # unit edge costs (hops) or move lengths
    coords: "Coords | None" = None  # observations -> graph coordinates (None: divide by ``scale``)

    @property
    def n_nodes(self) -> int:
        return len(self.centres)

    def nearest_node(self, obs: np.ndarray) -> np.ndarray:
        """Node nearest to each observation (scaled units) among the largest strongly connected
        component's nodes when it holds most observations (fringe nodes, e.g. visited once along a
        wall, have no way in or out), else among all nodes."""
        obs = np.asarray(obs)
        x = self.coords(obs) if self.coords is not None else obs.reshape(len(obs), -1).astype(np.float64) / self.scale
        pool = np.arange(self.n_nodes) if self.core is None else np.nonzero(self.core)[0]
        return pool[knn(self.centres[pool], x, 1)[1][:, 0]].astype(np.int64)

    def distances_between(self, src_obs: np.ndarray, dst_obs: np.ndarray) -> np.ndarray:
        """Graph distance matrix D[a, b] from the node of src_obs[a] to that of dst_obs[b] (BFS from the
        distinct source nodes; the non-parametric reference of ``madrep eval mad --reference graph``)."""
        a, b = self.nearest_node(src_obs), self.nearest_node(dst_obs)
        ua, inv = np.unique(a, return_inverse=True)
        d = shortest_path(self.adjacency, method="D", directed=True, unweighted=self.unweighted, indices=ua)
        return d[inv.ravel()][:, b]

    def pair_distances(self, src_obs: np.ndarray, dst_obs: np.ndarray) -> np.ndarray:
        """Graph distance of each pair (src_obs[i], dst_obs[i]) (BFS from the distinct source nodes, in chunks)."""
        a, b = self.nearest_node(src_obs), self.nearest_node(dst_obs)
        ua, inv = np.unique(a, return_inverse=True)
        inv = inv.ravel()
        out = np.empty(len(a))
        rows = max(1, (1 << 24) // max(self.n_nodes, 1))
        for lo in range(0, len(ua), rows):
            d = shortest_path(self.adjacency, method="D", directed=True, unweighted=self.unweighted, indices=ua[lo : lo + rows])
            sel = (inv >= lo) & (inv < lo + rows)
            out[sel] = d[inv[sel] - lo, b[sel]]
        return out


def stitch_graph(dataset: Dataset, rng: np.random.Generator, *, voxel: float = STITCH_VOXEL, stitch: float = STITCH_RADIUS,
                 neighbours: int = 16, max_nodes: int = STITCH_MAX_NODES, max_entries: int = GRAPH_MAX_ENTRIES,
                 scale: np.ndarray | None = None, cost: str = STITCH_COST, nodes: str = STITCH_NODES, coords: Coords | None = None,
                 barriers: bool = True, unit_neighbours: int = STITCH_UNIT_NEIGHBOURS, directional: bool = STITCH_DIRECTIONAL) -> StitchGraph:
    """Build the directed stitching graph of ``dataset`` (module docstring) and BFS from/to sampled sources.

    ``voxel`` and ``stitch`` are in units of one step (per-coordinate RMS displacement); the voxel
    is multiplied by 1.25 until there are at most ``max_nodes`` nodes. Above ``VOXEL_MAX_DIM``
    coordinates (or with ``nodes="landmarks"``) the nodes are ``max_nodes`` landmarks instead
    (module docstring), and an edge's length is measured in the local unit of the nodes it joins
    (:func:`local_units` over ``unit_neighbours`` nodes; 0: one global unit), or with ``directional`` in the fast
    step along the edge (:func:`directional_lengths`). K = max_entries // (2 V)
    source nodes are drawn uniformly (without replacement) with ``rng``.
    """
    if coords is None:
        coords = Coords(dataset) if scale is None else Coords.fixed(scale)
    x = coords.of(dataset)
    scale = coords.scale
    if nodes == "auto":
        nodes = "voxel" if x.shape[1] <= VOXEL_MAX_DIM else "landmarks"
    obs_side = None
    if nodes == "landmarks":
        node, centres = landmark_nodes(x, max_nodes, rng)
        voxel = float("nan")
    else:
        codes = barrier_codes(dataset, x) if barriers else None
        obs_side = None
        if codes is not None:  # a node per side of each certified barrier, a node per ambiguous observation
            key, ambiguous = code_keys(codes)
            obs_side = np.where(ambiguous, int(key.max()) + 1 + np.arange(len(x)), key)
        while True:
            node, centres = voxel_nodes(x, voxel, obs_side)
            if len(centres) - (0 if codes is None else int(ambiguous.sum())) <= max_nodes:
                break
            voxel *= 1.25
    v = len(centres)
    so = dataset.step_obs_index()
    s, d = node[so], node[so + 1]
    keep = s != d
    s, d = s[keep], d[keep]
    key = np.unique(s * v + d)
    s, d = key // v, key % v
    node_side = None
    if nodes != "landmarks" and obs_side is not None:
        node_side = np.zeros(v, np.int64)
        node_side[node] = obs_side
    ss, sd = stitched_edges(s, d, centres, stitch, neighbours, side=node_side)
    key = np.unique(np.concatenate([s, ss]) * v + np.concatenate([d, sd]))
    all_s, all_d = key // v, key % v
    local = int(unit_neighbours) if nodes == "landmarks" and cost == "length" and len(so) else 0  # nodes a local unit averages over
    along_edges = bool(directional and nodes == "landmarks" and cost == "length")  # edges in the fast step along them
    if cost == "length":  # edge cost = length of the move, in units of a fast observed step (a geodesic through the data)
        step = np.linalg.norm(x[so + 1] - x[so], axis=1)
        fast = float(np.percentile(step, 90)) if len(so) else 1.0
        w = np.maximum(np.linalg.norm(centres[all_d] - centres[all_s], axis=1), 1e-3) / max(fast, 1e-9)
        if local > 0:
            unit = local_units(step, node[so], centres, local)
            w = w / (0.5 * (unit[all_s] + unit[all_d]))
        if along_edges:  # along each edge's own direction; the isotropic unit where too few steps
            along = directional_lengths(x[so + 1] - x[so], node[so], centres, all_s, all_d)
            seen = np.isfinite(along)
            w = np.where(seen, along, w * (np.median(along[seen] / w[seen]) if seen.any() else 1.0))
    else:
        w = np.ones(len(all_s))
    adj = coo_matrix((w, (all_s, all_d)), shape=(v, v)).tocsr()
    if cost != "length":
        adj.data[:] = 1.0
    k = int(min(v, max(1, max_entries // max(2 * v, 1))))
    counts = np.bincount(node, minlength=v).astype(np.float64)
    # sources drawn in proportion to their observations (sparse fringe nodes near walls rarely)
    sources = np.sort(rng.choice(v, size=k, replace=False, p=counts / counts.sum())) if k < v else np.arange(v)
    # (the pair sampler then draws each source in proportion to its observations)
    dist_from = shortest_path(adj, method="D", directed=True, unweighted=cost != "length", indices=sources).astype(np.float32)
    dist_to = shortest_path(adj.T.tocsr(), method="D", directed=True, unweighted=cost != "length", indices=sources).astype(np.float32)
    members = np.argsort(node, kind="stable")
    member_start = np.concatenate([[0], np.cumsum(np.bincount(node, minlength=v))]).astype(np.int64)
    from scipy.sparse.csgraph import connected_components

    n_scc, label = connected_components(adj, directed=True, connection="strong")
    core = label == np.argmax(np.bincount(label, weights=counts))
    finite = np.isfinite(dist_from)
    info = {"core_fraction_obs": float(counts[core].sum() / counts.sum()), "n_nodes": v, "nodes": nodes, "coords": int(x.shape[1]), "noise_coordinates": coords.dropped,
            "voxel": float(voxel) if nodes == "voxel" else None, "stitch": float(stitch), "unit_neighbours": local,
            "directional": along_edges, "n_trajectory_edges": int(len(s)),
            "n_edges": int(adj.nnz), "barrier_sides": int(0 if node_side is None else len(np.unique(node_side))), "n_sources": int(k), "reachable_fraction": float(finite.mean()),
            "max_distance": float(dist_from[finite].max()) if finite.any() else 0.0}
    return StitchGraph(node_of_obs=node, centres=centres, scale=scale, voxel=float(voxel), adjacency=adj, sources=sources,
                       dist_from=dist_from, dist_to=dist_to, members=members, member_start=member_start, info=info,
                       core=core if info["core_fraction_obs"] >= 0.5 else None,
                       unweighted=cost != "length", coords=coords)


class StitchPairSampler:
    """Pairs of observations with their graph distance: one end in a source node, so that the
    distance is a row of ``dist_from`` (source first) or ``dist_to`` (source second), half each.

    A fraction ``local`` of the pairs take the other end on the source observation's own trajectory,
    Delta steps later (forwards) or earlier (backwards) with Delta log-uniform in [1, episode
    length]: uniform pairs are mostly far apart, and the ratio of prediction to truth is judged at
    every scale, so short pairs are drawn as often as long ones. The other pairs take a uniformly
    drawn observation (nodes count by how often the data visit them: rarely visited fringe nodes,
    e.g. along walls, do not dominate). Sources are drawn in proportion to their observations.
    """

    def __init__(self, graph: StitchGraph, rng: np.random.Generator, obs_episode: np.ndarray | None = None,
                 obs_offsets: np.ndarray | None = None, local: float = 0.5) -> None:
        self.graph, self.rng, self.local = graph, rng, float(local if obs_episode is not None else 0.0)
        size = np.diff(graph.member_start)[graph.sources].astype(np.float64)
        self.cum = np.cumsum(size / size.sum())
        if obs_episode is not None:
            self.ep_lo, self.ep_hi = obs_offsets[:-1][obs_episode], obs_offsets[1:][obs_episode] - 1  # per observation
            self.log_max = np.log(max(float(np.max(np.diff(obs_offsets))), 2.0))

    _member = GraphPairSampler._member  # one observation of each node, drawn uniformly

    def sample(self, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observation indices (i, j) and the graph distance from i to j (inf: no path)."""
        g = self.graph
        k = np.minimum(np.searchsorted(self.cum, self.rng.random(batch), side="right"), len(g.sources) - 1)
        u = self._member(g.sources[k])
        fwd = self.rng.random(batch) < 0.5
        o = self.rng.integers(len(g.node_of_obs), size=batch)
        if self.local > 0:
            near = self.rng.random(batch) < self.local
            delta = np.exp(self.rng.random(batch) * self.log_max).astype(np.int64)
            along = np.where(fwd, np.minimum(u + delta, self.ep_hi[u]), np.maximum(u - delta, self.ep_lo[u]))
            o = np.where(near, along, o)
        v = g.node_of_obs[o]
        t = np.where(fwd, g.dist_from[k, v], g.dist_to[k, v])
        return np.where(fwd, u, o), np.where(fwd, o, u), t.astype(np.float64)


def drift_fraction(dataset: Dataset, neighbours: int = 8, n: int = 20000, seed: int = 0, coords: Coords | None = None) -> float:
    """How much of the one-step move the observation alone predicts: R^2 of Delta s against the mean
    Delta s of the ``neighbours`` nearest observations (scaled by the step), on ``n`` sampled steps.

    Stitching assumes the move out of s_j is mostly chosen by the action, so that an observation
    near s_j can make it too. Where the observation is the full state of smooth dynamics and the
    move is mostly drift (MountainCar: position += velocity; 0.84 on the DDQN dataset, 0.95 on
    random starts) a stitch of a fraction of a move teleports further than one action can go;
    point mazes (velocity hidden) measure 0.07-0.50, the continuous one-way world about 0.
    """
    x = (coords or Coords(dataset, seed=seed)).of(dataset)
    so = dataset.step_obs_index()
    if len(so) < neighbours + 2:
        return 0.0
    dx, xs = x[so + 1] - x[so], x[so]
    if x.shape[1] > KDTREE_MAX_DIM:  # exact search by matrix products: fewer queries
        n = min(n, 2000)
    q = np.random.default_rng(seed).choice(len(so), min(n, len(so)), replace=False)
    _, nb = knn(xs, xs[q], neighbours + 1)
    res = dx[q] - dx[nb[:, 1:]].mean(1)
    tot = ((dx[q] - dx[q].mean(0)) ** 2).sum()
    return float(1.0 - (res**2).sum() / tot) if tot > 0 else 0.0
