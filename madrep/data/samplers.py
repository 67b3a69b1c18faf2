"""Vectorised samplers over a flat :class:`~madrep.data.Dataset` (no models here).

All samplers work on observation indices (``obs_offsets``), so a pair never crosses an episode
boundary. Pairs are drawn on the fly in batches; memory is O(transitions), never O(pairs).

Termination and truncation: every episode stores T + 1 observations, and every one of them is a
state the agent was in, so pairs (s_i, s_j), 0 <= i < j <= T, are valid upper bounds
d_MAD(s_i, s_j) <= j - i (eq. 7.5) whether the episode terminated or was truncated. What differs
is the successor: a terminal observation has none (it is absorbing: the transition graph gives it
no outgoing edge), and the last observation of a truncated episode has no *observed* one.
Transitions are only (s_t, s_{t+1}) for the T recorded steps, never from the last observation of
one episode to the first of the next.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from madrep.data.dataset import Dataset
from madrep.errors import BadInput
from madrep.stitch_defaults import GRAPH_MAX_ENTRIES


def _pair_counts(lengths: np.ndarray) -> np.ndarray:
    """Number of ordered pairs i < j among the T + 1 observations of each episode."""
    n = lengths.astype(np.int64) + 1
    return n * (n - 1) // 2


def check_pairs(dataset: Dataset) -> None:
    """Refuse datasets that carry no trajectory information beyond single steps."""
    lengths = dataset.episode_lengths
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions (every episode has 0 steps); nothing to learn distances from")
    if lengths.max() < 2:
        raise BadInput(
            f"{dataset.source or 'dataset'}: every episode has a single step, so no pair is more than 1 step apart; "
            "trajectory distances need episodes of at least 2 steps"
        )


@dataclass
class PairBatch:
    """Observation indices of pairs (s_i, s_j) and their trajectory distance d_TD = j - i (eq. 7.4)."""

    i: np.ndarray
    j: np.ndarray
    d_td: np.ndarray
    anchor: np.ndarray | None = None  # step index that chose the pair (prioritised sampling)
    weight: np.ndarray | None = None  # importance weight (prioritised sampling)


class PairSampler:
    """Uniform over all within-episode pairs i < j (each episode weighted by its number of pairs)."""

    def __init__(self, dataset: Dataset, rng: np.random.Generator) -> None:
        check_pairs(dataset)
        self.rng = rng
        self.lengths = dataset.episode_lengths.astype(np.int64)
        self.obs_start = dataset.obs_offsets[:-1].astype(np.int64)
        self.cum = np.cumsum(_pair_counts(self.lengths)).astype(np.float64)

    def sample(self, batch: int) -> PairBatch:
        u = self.rng.random(batch) * self.cum[-1]
        e = np.searchsorted(self.cum, u, side="right")
        n = self.lengths[e] + 1
        a = (self.rng.random(batch) * n).astype(np.int64)
        b = (self.rng.random(batch) * (n - 1)).astype(np.int64)
        b = b + (b >= a)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        base = self.obs_start[e]
        return PairBatch(i=base + lo, j=base + hi, d_td=(hi - lo).astype(np.float64))


class PrioritizedPairSampler:
    """Pairs prioritised by how much they violate the upper bound (thesis §8.2.2, PER).

    The thesis fills a PER memory with every pair of every trajectory, O(pairs). Here a priority
    p_t lives on each *anchor* step t (O(transitions)): a pair is drawn by choosing t with
    probability P(t) = p_t^a / sum p^a and its partner uniformly among the later observations of
    the episode; p_t is set to the last observed violation of a pair anchored at t (plus eps).
    Importance weights w = (N P(t))^-b / max w correct the bias, as in Schaul et al. (2015).
    """

    def __init__(self, dataset: Dataset, rng: np.random.Generator, alpha: float = 0.6, beta: float = 0.4, eps: float = 1e-2) -> None:
        check_pairs(dataset)
        self.rng, self.alpha, self.beta, self.eps = rng, float(alpha), float(beta), float(eps)
        self.step_obs = dataset.step_obs_index().astype(np.int64)
        ep = dataset.step_episode()
        self.obs_end = (dataset.obs_offsets[1:] - 1)[ep].astype(np.int64)  # last observation of the episode
        self.priority = np.ones(dataset.n_steps, dtype=np.float64)
        self._cum: np.ndarray | None = None

    def sample(self, batch: int) -> PairBatch:
        if self._cum is None:
            self._cum = np.cumsum(self.priority**self.alpha)
        total = self._cum[-1]
        t = np.searchsorted(self._cum, self.rng.random(batch) * total, side="right")
        t = np.minimum(t, len(self.priority) - 1)
        i = self.step_obs[t]
        span = self.obs_end[t] - i  # >= 1: every step has a successor observation
        j = i + 1 + (self.rng.random(batch) * span).astype(np.int64)
        prob = self.priority[t] ** self.alpha / total
        w = (len(self.priority) * prob) ** (-self.beta)
        return PairBatch(i=i, j=j, d_td=(j - i).astype(np.float64), anchor=t, weight=w / w.max())

    def update(self, anchor: np.ndarray, violation: np.ndarray) -> None:
        """Set the priority of each anchor to its pair's violation (duplicates: the last wins)."""
        self.priority[anchor] = np.abs(violation) + self.eps
        self._cum = None


class TransitionSampler:
    """Uniform one-step transitions (s_t, s_{t+1}) with their termination flag."""

    def __init__(self, dataset: Dataset, rng: np.random.Generator) -> None:
        if dataset.n_steps == 0:
            raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
        self.rng = rng
        self.step_obs = dataset.step_obs_index().astype(np.int64)
        self.terminated = dataset.terminations.astype(bool)

    def sample(self, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        t = self.rng.integers(len(self.step_obs), size=batch)
        i = self.step_obs[t]
        return i, i + 1, self.terminated[t]


def transition_scale(dataset: Dataset, chunk_bytes: int = 256 << 20) -> np.ndarray:
    """Per-coordinate RMS displacement of one transition (the input-space size of one action), summed in chunks of
    ``chunk_bytes`` of float64 (a stack of frames is never converted whole)."""
    o = dataset.observations.reshape(len(dataset.observations), -1)
    so = dataset.step_obs_index()
    if not len(so):
        return np.ones(o.shape[1])
    step = max(1, chunk_bytes // (16 * max(o.shape[1], 1)))
    total = np.zeros(o.shape[1])
    for lo in range(0, len(so), step):
        idx = so[lo : lo + step]
        total += np.sum((o[idx + 1].astype(np.float64) - o[idx].astype(np.float64)) ** 2, axis=0)
    return np.sqrt(total / len(so))


def observation_ids(observations: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hash observations by exact bytes: (node id of every observation, first index of every node).

    Nodes are numbered in the byte-wise (memcmp) order of their observations (rows wider than 64 bytes,
    frames: in the order of their 64-bit hashes, :func:`_hashed_ids`). Rows of at most 8
    bytes (two float32 coordinates) are compared as big-endian uint64 keys, which sort the same
    way, and numbered by one sort of the keys (``np.unique`` with ``return_inverse``), the first index
    of each node by ``np.minimum.at``. 1M rows of 2 float32 with ~2 % repeats (best of 3): 0.11 s,
    against 0.39 s for the byte-string path (:func:`_byte_ids`) and 1.15 s for the former fast
    path (numpy's hash-based ``unique`` of the keys, then a binary search: slow when most keys are distinct).
    """
    flat = np.ascontiguousarray(observations.reshape(len(observations), -1))
    width = flat.dtype.itemsize * flat.shape[1]
    if 0 < width <= 8:
        padded = np.zeros((len(flat), 8), np.uint8)
        padded[:, :width] = flat.view(np.uint8).reshape(len(flat), width)
        rows = padded.view(">u8").ravel().astype(np.uint64)
        del padded
        keys, inverse = np.unique(rows, return_inverse=True)  # sort-based (hash-based only without inverse)
        inverse = inverse.astype(np.int64).reshape(-1)
        first = np.full(len(keys), len(rows), np.int64)
        np.minimum.at(first, inverse, np.arange(len(rows), dtype=np.int64))
        return inverse, first
    if width > 64:  # frames: hash the rows, then check every row against its group's first row
        return _hashed_ids(flat)
    return _byte_ids(flat)


def _hashed_ids(flat: np.ndarray, chunk_bytes: int = 64 << 20) -> tuple[np.ndarray, np.ndarray]:
    """:func:`observation_ids` of wide rows (frames) without sorting the rows themselves: a 64-bit hash of each
    row (a random odd multiplier per byte, summed modulo 2^64, in chunks), ``np.unique`` of the hashes, then
    every row compared with the first row of its hash group; any collision falls back to :func:`_byte_ids`,
    so the ids are exact. Memory: the chunk, not a sorted copy of every frame."""
    b = flat.view(np.uint8).reshape(len(flat), -1)
    mult = np.random.default_rng(0x1D5).integers(1, 2**63, size=b.shape[1], dtype=np.uint64) | np.uint64(1)
    step = max(1, chunk_bytes // (8 * b.shape[1]))
    h = np.empty(len(b), np.uint64)
    with np.errstate(over="ignore"):
        for lo in range(0, len(b), step):
            h[lo : lo + step] = (b[lo : lo + step].astype(np.uint64) * mult).sum(1, dtype=np.uint64)
    _, first, inverse = np.unique(h, return_index=True, return_inverse=True)
    inverse = inverse.astype(np.int64).reshape(-1)
    rows = max(1, chunk_bytes // max(b.shape[1], 1))
    for lo in range(0, len(b), rows):
        if not np.array_equal(b[lo : lo + rows], b[first[inverse[lo : lo + rows]]]):
            return _byte_ids(flat)
    return inverse, first.astype(np.int64)


def _byte_ids(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`observation_ids` of contiguous 2-d rows of any width, each row one byte string."""
    rows = flat.view(np.dtype((np.void, flat.dtype.itemsize * flat.shape[1]))).ravel()
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    return inverse.astype(np.int64).reshape(-1), first.astype(np.int64)


def aggregate_observations(
    dataset: Dataset, scale: np.ndarray, factors: tuple[float, ...] = (1.5, 2, 3, 4, 6, 8, 12, 16, 24, 32, 48, 64),
    max_dim: int = 8, min_moving: float = 0.3, neighbours: int = 8, max_spread: float = 0.6, max_groups: float = 0.25,
) -> tuple[np.ndarray, dict] | None:
    """Group noisy observations of one state (no exact repeats) by density connectivity.

    Observations are scaled by ``scale`` (the typical displacement of one transition per coordinate)
    and each is linked to those of its ``neighbours`` nearest neighbours closer than eps; the
    connected components are the groups. eps is chosen among
    ``factors`` x the median nearest-neighbour distance: the smallest whose neighbours on both
    sides change the number of groups by less than 3 % (else the most stable one) (observations of one state form dense blobs separated by gaps wider than the noise). Returns
    (group id of every observation, info) or None when no grouping is credible: more than
    ``max_groups`` as many groups as observations (fewer than 4 observations a state on average;
    OGBench's pointmaze-medium-stitch data, continuous, gave 418 705 groups of 1 001 000 with
    ``max_groups`` 0.5, and the graph objective then scored Pearson 0.939 against 0.993 for stitch), fewer than ``min_moving`` of the transitions leave their group
    or a root-mean-square distance of members to their group's centre above ``max_spread`` steps
    (then a group spans several states), or observations of more than ``max_dim`` coordinates.
    """
    from scipy.spatial import cKDTree
    from scipy.sparse.csgraph import connected_components

    if int(np.prod(dataset.obs_shape)) > max_dim or len(dataset.observations) < 4:
        return None
    x = dataset.observations.reshape(len(dataset.observations), -1).astype(np.float64)
    x = x / np.where(scale > 1e-12, scale, 1.0)
    k = min(neighbours, len(x) - 1)
    dist, nbr = cKDTree(x).query(x, k=k + 1)
    dist, nbr = dist[:, 1:], nbr[:, 1:]
    base = float(np.median(dist[:, 0]))
    if not base > 0:
        return None
    so = dataset.step_obs_index()
    rows = np.repeat(np.arange(len(x)), k)
    tried = []
    for f in factors:
        keep = dist.ravel() < base * f
        adj = csr_matrix((np.ones(int(keep.sum())), (rows[keep], nbr.ravel()[keep])), shape=(len(x), len(x)))
        n, labels = connected_components(adj, directed=False)
        moving = float(np.mean(labels[so] != labels[so + 1]))
        tried.append((f, n, labels, moving))
        if n == 1:
            break
    if len(tried) < 3:
        return None
    counts = np.log([t[1] for t in tried])
    change = np.abs(counts[2:] - counts[:-2])
    stable = np.nonzero(change < 0.03)[0]
    k = int(stable[0] if len(stable) else np.argmin(change)) + 1
    f, n, labels, moving = tried[k]
    sizes = np.bincount(labels, minlength=n).astype(np.float64)
    centre = np.stack([np.bincount(labels, weights=x[:, c], minlength=n) for c in range(x.shape[1])], 1) / sizes[:, None]
    spread = float(np.sqrt(np.mean(np.sum((x - centre[labels]) ** 2, axis=1))))
    info = {"eps": base * f, "eps_factor": f, "n_groups": int(n), "moving_fraction": moving, "spread": spread,
            "groups_by_factor": {str(t[0]): int(t[1]) for t in tried}}
    if n > max_groups * len(x) or moving < min_moving or spread > max_spread:
        return None
    return labels.astype(np.int64), info


@dataclass
class TransitionGraph:
    """The dataset's own transition graph: one node per distinct observation, one edge per observed step.

    ``distances[k, v]`` is the shortest observed path from node ``sources[k]`` to node ``v``
    (BFS, inf where no observed path): an upper bound on d_MAD that is exact wherever the data
    cover every transition of a shortest path.
    """

    node_of_obs: np.ndarray  # (N + E,) node id of every observation
    node_obs: np.ndarray  # (V,) index of one observation of every node
    sources: np.ndarray  # (K,) node ids whose rows of distances are known
    distances: np.ndarray  # (K, V) float32
    members: np.ndarray  # (N + E,) observation indices sorted by node
    member_start: np.ndarray  # (V + 1,) node v's observations are members[member_start[v]:member_start[v + 1]]

    @property
    def n_nodes(self) -> int:
        return len(self.node_obs)


def repeat_ratio(dataset: Dataset) -> float:
    """Fraction of observations that repeat an earlier one exactly (0 for jittered/continuous data)."""
    ids, first = observation_ids(dataset.observations)
    return 1.0 - len(first) / max(len(ids), 1)


def action_coverage(dataset: Dataset, node_of_obs: np.ndarray | None = None) -> float | None:
    """Fraction of (visited state, action) pairs the data contain, for discrete actions (else None).

    States are distinct observations, or the groups ``node_of_obs``. Shortest paths over observed
    transitions are exact MAD only where every action was tried from the states on the way; random
    walks of a few hundred episodes on the thesis grids give 1.0, a sparse 100-walk dataset of the
    40x40 GridWorld 0.58.
    """
    if not dataset.discrete_actions or dataset.n_steps == 0:
        return None
    node = observation_ids(dataset.observations)[0] if node_of_obs is None else np.asarray(node_of_obs)
    src = node[dataset.step_obs_index()].astype(np.int64)
    actions = dataset.actions.reshape(len(dataset.actions)).astype(np.int64)
    n_actions = int(actions.max()) + 1
    return len(np.unique(src * n_actions + actions)) / (len(np.unique(src)) * n_actions)


def transition_graph(dataset: Dataset, rng: np.random.Generator, max_entries: int = GRAPH_MAX_ENTRIES, node_of_obs: np.ndarray | None = None) -> TransitionGraph:
    """Build the observed transition graph and its shortest paths (at most ``max_entries`` distances).

    Nodes are distinct observations (exact bytes) unless ``node_of_obs`` gives another grouping
    (e.g. :func:`aggregate_observations`). With V nodes, all V^2 distances are computed when
    V^2 <= max_entries, otherwise BFS runs from max_entries // V random source nodes (memory
    stays bounded).
    """
    if node_of_obs is None:
        node_of_obs, node_obs = observation_ids(dataset.observations)
    else:
        _, node_obs = np.unique(node_of_obs, return_index=True)
    v = len(node_obs)
    members = np.argsort(node_of_obs, kind="stable")
    member_start = np.concatenate([[0], np.cumsum(np.bincount(node_of_obs, minlength=v))]).astype(np.int64)
    step_obs = dataset.step_obs_index()
    src, dst = node_of_obs[step_obs], node_of_obs[step_obs + 1]
    keep = src != dst
    adj = csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(v, v))
    adj.data[:] = 1.0
    k = min(v, max(1, max_entries // max(v, 1)))
    sources = np.arange(v) if k == v else np.sort(rng.choice(v, size=k, replace=False))
    dist = shortest_path(adj, method="D", directed=True, unweighted=True, indices=sources).astype(np.float32)
    return TransitionGraph(node_of_obs=node_of_obs, node_obs=node_obs, sources=sources, distances=dist, members=members, member_start=member_start)


class GraphPairSampler:
    """Uniform pairs (u, v) of graph nodes (u among the BFS sources) with their graph distance;
    each node is represented by a uniformly drawn one of its observations."""

    def __init__(self, graph: TransitionGraph, rng: np.random.Generator) -> None:
        self.graph, self.rng = graph, rng

    def _member(self, nodes: np.ndarray) -> np.ndarray:
        g = self.graph
        lo, hi = g.member_start[nodes], g.member_start[nodes + 1]
        return g.members[lo + (self.rng.random(len(nodes)) * (hi - lo)).astype(np.int64)]

    def sample(self, batch: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Observation indices (i, j) and the graph distance from i to j (inf: no observed path)."""
        g = self.graph
        k = self.rng.integers(len(g.sources), size=batch)
        v = self.rng.integers(g.n_nodes, size=batch)
        return self._member(g.sources[k]), self._member(v), g.distances[k, v].astype(np.float64)


def split_episodes(n_episodes: int, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Episode ids for training and held-out evaluation (at least one of each when there are two episodes)."""
    perm = rng.permutation(n_episodes)
    n_hold = int(round(holdout * n_episodes))
    if holdout > 0 and n_episodes >= 2:
        n_hold = min(max(n_hold, 1), n_episodes - 1)
    else:
        n_hold = 0
    return np.sort(perm[n_hold:]), np.sort(perm[:n_hold])


def episode_steps(dataset: Dataset, episodes: np.ndarray) -> np.ndarray:
    """Step indices of the given episodes (vectorised)."""
    mask = np.zeros(dataset.n_episodes, dtype=bool)
    mask[episodes] = True
    return np.nonzero(mask[dataset.step_episode()])[0]
