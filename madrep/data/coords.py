"""What "near" means for a stitching graph: the coordinates it is built in (:class:`Coords`), principal
axes of wide observations and exact k nearest neighbours (``madrep.data.neighbours`` builds the graph).
No models here."""
from __future__ import annotations

import numpy as np

from madrep.data.dataset import Dataset
from madrep.projection import project_rows

VOXEL_MAX_DIM = 8  # voxel nodes up to this many coordinates, landmarks above
PROJECT_ABOVE = 64  # observations of more coordinates are projected on their top principal components
PROJECT_DIM = 128  # (pixels-32 walks in PointMaze_Medium, reference Pearson: 0.45 with 32 components, 0.92 with 128)


def principal_axes(x: np.ndarray, k: int, seed: int = 0, power: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mean (D,), axes (D, k), standard deviations (k,)) of the top ``k`` principal components of the rows of ``x``.

    A randomised SVD (Halko et al. 2011: a Gaussian sketch of k + 16 columns, ``power`` power iterations)
    when k is well below the matrix's sides, so that a sample of frames (4000 x 12288) takes about a
    second rather than a full SVD's minute; exact otherwise.
    """
    x = np.asarray(x, np.float64)
    mean = x.mean(0)
    c = x - mean
    k = min(k, *c.shape)
    if k + 16 < min(c.shape) // 2:
        q = c @ np.random.default_rng(seed).normal(size=(c.shape[1], k + 16))
        for _ in range(power):
            q, _ = np.linalg.qr(q)
            q, _ = np.linalg.qr(c @ (c.T @ q))
        q, _ = np.linalg.qr(q)
        _, sv, vt = np.linalg.svd(q.T @ c, full_matrices=False)
    else:
        _, sv, vt = np.linalg.svd(c, full_matrices=False)
    return mean, np.ascontiguousarray(vt[:k].T), sv[:k] / np.sqrt(max(len(x) - 1, 1))


COVER_FRACTION = 0.25  # covering_axes adds this many of the worst-represented observations per uniform one


def covering_axes(obs: np.ndarray, pick: np.ndarray, k: int, weight: np.ndarray | float = 1.0,
                  seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`principal_axes` of the rows ``obs[pick] * weight``, refitted once with ``COVER_FRACTION`` x len(pick) more:
    the observations of ``obs`` that the first fit represents worst (the largest residual |y - mean|^2 - |(y - mean) A|^2).

    A uniform sample of frames misses the states the data visit rarely; in a projection fitted without them those
    frames all look like the mean frame, so far-apart states become neighbours (measured: OGBench
    pointmaze-medium-navigate, 10^6 frames of pixels-64, 2000 uniform frames: the stitching graph's reference
    Pearson 0.58, a node holding positions 16 units apart). One pass over ``obs`` in chunks (:func:`project_rows`)."""
    flat = obs.reshape(len(obs), -1)
    w = np.broadcast_to(np.asarray(weight, np.float64), (flat.shape[1],))
    rows = lambda idx: flat[np.sort(idx)].astype(np.float64) * w  # noqa: E731
    mean, axes, std = principal_axes(rows(pick), k, seed)
    if len(pick) >= len(flat):
        return mean, axes, std
    wa = (axes * w[:, None]).astype(np.float32)
    m32, shift = mean.astype(np.float32), (mean @ axes).astype(np.float32)
    step = max(1, (32 << 20) // (4 * flat.shape[1]))
    resid = np.empty(len(flat), np.float32)
    for lo in range(0, len(flat), step):
        a = np.asarray(flat[lo : lo + step])
        y = a.astype(np.float32) * w.astype(np.float32) - m32
        resid[lo : lo + len(a)] = np.einsum("ij,ij->i", y, y) - np.square(project_rows(a, wa) - shift).sum(1)
    extra = max(1, int(COVER_FRACTION * len(pick)))
    worst = np.argpartition(resid, len(resid) - extra)[len(resid) - extra :]
    return principal_axes(rows(np.union1d(pick, worst)), k, seed)


PERSISTENCE_MIN = 0.5  # coordinates whose lag-1 autocorrelation is lower are exogenous noise (no weight)


class Coords:
    """The coordinates a stitching graph is built in (what "near" means), computed in chunks so that a
    dataset of frames is never held as floats:

    - **Exogenous noise gets no weight.** A coordinate whose lag-1 autocorrelation
      rho = 1 - E[(x_{t+1} - x_t)^2] / (2 Var x) is below ``PERSISTENCE_MIN`` does not persist from one
      step to the next (i.i.d. distractors: rho = 0; positions and smooth views of them: rho > 0.99), so
      no action can move it and it must not change the distance (issue 27). Ignored when it would leave
      no coordinate.
    - **Step units.** In at most ``VOXEL_MAX_DIM`` coordinates each is divided by its own one-step RMS
      displacement (:func:`step_scale`). In more (a smooth lift of the state, mixtures) one isotropic
      unit, the RMS step over the kept coordinates: per-coordinate units distort a rotated view
      (reference Pearson / ratio CV on a 29-D lift of PointMaze_Medium: 0.9951 / 0.080 isotropic,
      0.9932 / 0.094 per coordinate).
    - **Frames.** Above ``PROJECT_ABOVE`` coordinates the (step-unit) observations are projected on the
      top ``PROJECT_DIM`` principal components of a sample of ``sample`` of them, refitted with the quarter as
      many that the first fit represents worst (:func:`covering_axes`).
    """

    def __init__(self, dataset: Dataset, seed: int = 0, sample: int = 2000) -> None:
        obs = dataset.observations
        dim = int(np.prod(obs.shape[1:]))
        self.proj: np.ndarray | None = None
        self.mean: np.ndarray | None = None
        so = dataset.step_obs_index()
        self.dropped = 0
        if len(so) == 0:
            self.weight = np.ones(dim)
            return
        rng = np.random.default_rng([seed, 0xC0])
        # every step for vectors (the units of step_scale exactly), a sample of ``sample`` for frames
        pick = so if dim <= PROJECT_ABOVE or len(so) <= sample else so[np.sort(rng.choice(len(so), sample, replace=False))]
        a = obs[pick].reshape(len(pick), -1).astype(np.float64)
        delta = obs[pick + 1].reshape(len(pick), -1).astype(np.float64) - a
        step2 = np.mean(delta**2, axis=0)
        var = np.var(a, axis=0)
        rho = np.where(var > 1e-24, 1.0 - step2 / (2.0 * np.maximum(var, 1e-24)), 1.0)
        keep = rho >= PERSISTENCE_MIN
        if not keep.any():
            keep[:] = True
        self.dropped = int((~keep).sum())
        if dim <= VOXEL_MAX_DIM:
            unit = np.sqrt(step2)
            unit = np.where(unit > 1e-12, unit, 1.0)
        else:
            unit = np.full(dim, max(float(np.sqrt(step2[keep].mean())), 1e-12))
        self.weight = np.where(keep, 1.0 / unit, 0.0)
        if dim > PROJECT_ABOVE:
            mean, axes, _ = covering_axes(obs, pick, PROJECT_DIM, self.weight)
            self.proj = (axes * self.weight[:, None]).astype(np.float32)  # (dim, k), the weights folded in
            self.mean = (mean @ axes).astype(np.float32)

    @property
    def scale(self) -> np.ndarray:
        """Per-coordinate unit (inf: no weight)."""
        return np.where(self.weight > 0, 1.0 / np.where(self.weight > 0, self.weight, 1.0), np.inf)

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """(N, k) float64 graph coordinates of observations (N, *obs_shape) (frames: :func:`project_rows`)."""
        obs = np.asarray(obs)
        flat = obs.reshape(len(obs), -1)
        if self.proj is None:
            return flat.astype(np.float64) * self.weight
        return project_rows(flat, self.proj).astype(np.float64) - self.mean

    def of(self, dataset: Dataset) -> np.ndarray:
        """The coordinates of every observation of ``dataset``, computed once per dataset (the drift test and the
        stitching graph both read them: one pass over a million frames, not two)."""
        memo = getattr(self, "_memo", None)
        if memo is None or memo[0] is not dataset.observations:
            memo = self._memo = (dataset.observations, self(dataset.observations))
        return memo[1]

    def forget(self) -> None:
        """Drop what :meth:`of` keeps (a million frames' coordinates: 1 GB) once its last reader is done."""
        self._memo = None

    @classmethod
    def fixed(cls, scale: np.ndarray) -> "Coords":
        """Coordinates divided by a given per-coordinate ``scale``."""
        c = cls.__new__(cls)
        c.weight, c.proj, c.mean, c.dropped = 1.0 / np.asarray(scale, np.float64), None, None, 0
        return c


KDTREE_MAX_DIM = 16  # k-d trees up to this many coordinates; exact search by matrix products above


def knn(data: np.ndarray, queries: np.ndarray, k: int, chunk_bytes: int = 64 << 20) -> tuple[np.ndarray, np.ndarray]:
    """(distances, indices) (Q, k) of the ``k`` nearest rows of ``data`` to each query, nearest first.

    A k-d tree in at most ``KDTREE_MAX_DIM`` coordinates; above, where a tree visits nearly every point,
    exact search by matrix products, |q - d|^2 = |q|^2 - 2 q.d + |d|^2, over chunks of queries (BLAS:
    200k queries against 4000 landmarks in 128 coordinates in seconds)."""
    data, queries = np.asarray(data, np.float64), np.asarray(queries, np.float64)
    k = min(k, len(data))
    if data.shape[1] <= KDTREE_MAX_DIM:
        from scipy.spatial import cKDTree

        d, i = cKDTree(data).query(queries, k=k)
        return d.reshape(len(queries), k), i.reshape(len(queries), k).astype(np.int64)
    d32, n2 = data.astype(np.float32), np.einsum("ij,ij->i", data, data).astype(np.float32)
    step = max(1, chunk_bytes // (4 * len(data)))
    out_d, out_i = np.empty((len(queries), k)), np.empty((len(queries), k), np.int64)
    for lo in range(0, len(queries), step):
        q = queries[lo : lo + step].astype(np.float32)
        d2 = n2[None, :] - 2.0 * (q @ d32.T) + np.einsum("ij,ij->i", q, q)[:, None]
        if k == 1:
            part = np.argmin(d2, axis=1)[:, None]
        else:
            part = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < len(data) else np.tile(np.arange(len(data)), (len(q), 1))
        dk = np.take_along_axis(d2, part, 1)
        order = np.argsort(dk, axis=1)
        out_i[lo : lo + step] = np.take_along_axis(part, order, 1)
        out_d[lo : lo + step] = np.sqrt(np.maximum(np.take_along_axis(dk, order, 1), 0.0))
    return out_d, out_i
