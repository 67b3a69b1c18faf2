"""MAD centroid partitions (thesis §7.2, Algorithm 7.1, g(s, C) of eq. 7.13) and partitions from compression functions.

A partition is anything with ``assign(obs) -> (N,) int`` region ids: a learned compression
function (g(s) = argmax_z f_psi(z|s), §6.1.2) or a set of MAD centroids with g(s, C) (eq. 7.13).
A metric is anything with ``distance(src_obs, dst_obs)`` (a loaded embedding, or exact MAD).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Protocol

import numpy as np

from madrep.centroids import nearest_centroid
from madrep.data.samplers import observation_ids
from madrep.errors import BadInput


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
    return np.sort(observation_ids(np.asarray(observations))[1])


def mad_centroids(metric: Metric, observations: np.ndarray, threshold: float, chunk: int = 4096, *,
                  scan: dict[str, Any] | None = None, after: Callable[[dict[str, Any]], None] | None = None) -> np.ndarray:
    """Algorithm 7.1: indices of the centroids C chosen among ``observations`` taken in order.

    State s becomes a centroid iff d_MAD(c, s) > d_t for every centroid c chosen before it (the
    first state always does). Exactly the sequential rule, vectorised: keep the running minimum
    of d(C, s) over all later states; the next centroid is the first state whose minimum exceeds
    d_t, and adding it costs one batched distance call over the states after it. (Algorithm 7.1
    tests s but adds s'; we test and add the same state. The online re-training of d_MAD and the
    unspecified "Refine C" step are not part of this offline version.)

    ``after(scan)`` is called after each centroid with the scan's state ``{"i", "best", "centroids"}``
    (the next state to test, the running minimum, the centroids so far); passing such a state as
    ``scan`` continues the scan from it, with the same result (``train-partition --resume``).
    """
    obs = np.asarray(observations)
    n = len(obs)
    if n == 0:
        raise BadInput("MAD centroid partition: no observations")
    if not threshold >= 0:
        raise BadInput(f"--distance-threshold must be >= 0, got {threshold}")
    latent = hasattr(metric, "embed") and hasattr(metric, "distance_z")
    z = metric.embed(obs) if latent else None  # embed every state once, then distances in latent space

    def from_state(i: int, lo: int, hi: int) -> np.ndarray:
        if latent:
            return np.asarray(metric.distance_z(z[i][None], z[lo:hi]), dtype=np.float64).reshape(-1)
        return distance_matrix(metric, obs[i : i + 1], obs[lo:hi])[0]

    best = np.full(n, np.inf) if scan is None else np.array(scan["best"], dtype=np.float64)
    centroids: list[int] = [] if scan is None else [int(c) for c in scan["centroids"]]
    i = 0 if scan is None else int(scan["i"])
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
        if after is not None:
            after({"i": i, "best": best, "centroids": centroids})
    return np.asarray(centroids, dtype=np.int64)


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


def centroid_partition(metric: Metric, observations: np.ndarray, threshold: float, **resume: Any) -> CentroidPartition:
    """Algorithm 7.1 over the distinct observations of a dataset, in trajectory order.

    Repeats of an observation cannot add a centroid (d_MAD(s, s) = 0 <= d_t), so only first
    occurrences are scanned. ``resume``: ``scan`` / ``after`` of :func:`mad_centroids`.
    """
    obs = np.asarray(observations)
    first = unique_in_order(obs)
    idx = mad_centroids(metric, obs[first], threshold, **resume)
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
