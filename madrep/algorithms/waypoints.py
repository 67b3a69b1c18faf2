"""Waypoints for Plan-Dist: a graph over dataset landmarks whose edges are *short* learned distances.

A MAD embedding is most accurate over short distances; over long ones a few-percent error can make a
dead-end pocket look closer to the goal at its closed end than at its exit, a local minimum that a
horizon-H planner never climbs out of. Search on a graph of landmarks (as in SoRB, Eysenbach et al.
2019) uses only the short distances:

    landmarks  W = {w_1..w_K}: farthest-point samples of the dataset's embeddings
    edges      w_i -> w_j with weight d(w_i, w_j) where d(w_i, w_j) <= r          (directed, as d is)
    to goal    D(w, g) = min over paths w -> ... -> w' of sum of edge weights + d(w', g), with d(w', g) <= r
    from s     D(s, g) = min_{w : d(s, w) <= r} d(s, w) + D(w, g)

The planner then aims at the subgoal: g itself when d(s, g) <= r, else the farthest landmark on the
shortest path from s whose learned distance from s is still <= r (so that it never aims at the point it
stands on). Dijkstra runs once per goal (scipy's sparse graph routines); a decision costs K distances.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from madrep.errors import BadInput
from madrep.load import Embedding


def farthest_points(z: torch.Tensor, k: int, seed: int = 0) -> torch.Tensor:
    """Indices of k farthest-point samples of the rows of z (Euclidean in latent space), from a seeded start."""
    n = len(z)
    k = min(k, n)
    first = int(torch.randint(n, (1,), generator=torch.Generator().manual_seed(int(seed))))
    idx = torch.empty(k, dtype=torch.long)
    idx[0] = first
    near = (z - z[first]).square().sum(1)
    for i in range(1, k):  # k sequential steps, each one vectorised over all n rows
        idx[i] = int(near.argmax())
        near = torch.minimum(near, (z - z[idx[i]]).square().sum(1))
    return idx


@dataclass
class WaypointGraph:
    """Landmarks (K, dim) of one embedding, their directed short-edge graph and per-goal distances."""

    embedding: Embedding
    landmarks: torch.Tensor  # (K, dim) latents
    radius: float
    points: np.ndarray | None = None  # (K, *obs_shape): the landmarks' observations, when known
    edges: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False)  # (i, j, d(w_i -> w_j)) with d <= r
    _goals: dict[bytes, tuple[np.ndarray, np.ndarray, torch.Tensor]] = field(default_factory=dict, init=False)

    def __post_init__(self) -> None:
        K = len(self.landmarks)
        rows = [self.embedding.distance_t(self.landmarks[i:i + 64, None], self.landmarks[None]).cpu().numpy()
                for i in range(0, K, 64)]  # 64 rows at a time: the (rows, K, dim) difference stays ~30 MB at K = 2000
        d = np.concatenate(rows).astype(np.float64)  # (K, K): d(w_i -> w_j)
        np.fill_diagonal(d, np.inf)
        keep = d <= self.radius
        i, j = np.nonzero(keep)
        self.edges = (i, j, np.maximum(d[i, j], 1e-6))

    @classmethod
    def from_observations(cls, embedding: Embedding, observations: np.ndarray, k: int, radius: float,
                          seed: int = 0, pool: int = 50_000) -> "WaypointGraph":
        """K farthest-point landmarks from (at most ``pool`` seeded random) dataset observations."""
        if k < 2:
            raise BadInput(f"--waypoints {k}: need at least 2 landmarks (0 turns waypoints off)")
        rng = np.random.default_rng([seed, 11])
        n = len(observations)
        pick = np.sort(rng.choice(n, size=min(pool, n), replace=False))
        obs = np.asarray(observations[pick])
        z = embedding.embed_t(obs)
        far = farthest_points(z.cpu(), k, seed)
        return cls(embedding, z[far.to(z.device)], float(radius), obs[far.numpy()])

    def to_goal(self, z_goal: torch.Tensor) -> tuple[np.ndarray, np.ndarray, torch.Tensor]:
        """(D(w, g) for every landmark, next hop toward g (-1: g itself or none), z_goal), cached per goal."""
        key = z_goal.cpu().numpy().tobytes()
        hit = self._goals.get(key)
        if hit is None:
            K = len(self.landmarks)
            to_g = self.embedding.distance_t(self.landmarks, z_goal[None]).cpu().numpy().astype(np.float64)
            ok = np.nonzero(to_g <= self.radius)[0]
            i, j, w = self.edges
            # reversed graph (edge j -> i for w_i -> w_j), node K the goal: one Dijkstra from g gives D(., g)
            rev = csr_matrix((np.concatenate([w, np.maximum(to_g[ok], 1e-6)]),
                              (np.concatenate([j, np.full(len(ok), K)]), np.concatenate([i, ok]))), shape=(K + 1, K + 1))
            dist, pred = dijkstra(rev, directed=True, indices=K, return_predecessors=True)
            nxt = np.where(pred[:K] >= 0, pred[:K], -1)
            nxt[nxt == K] = -1  # the next hop is the goal itself
            hit = self._goals[key] = (dist[:K], nxt, z_goal)
            if len(self._goals) > 256:
                self._goals.pop(next(iter(self._goals)))
        return hit

    def subgoals(self, z: torch.Tensor, z_goal: torch.Tensor, hops: int = 16) -> torch.Tensor:
        return self.subgoal_index(z, z_goal, hops)[0]

    def subgoal_index(self, z: torch.Tensor, z_goal: torch.Tensor, hops: int = 16) -> tuple[torch.Tensor, np.ndarray]:
        """The latent each of B states should aim at: g when d(s, g) <= r or no landmark path is known,
        else the farthest landmark on its shortest path that is still within r of s; and which landmark
        (-1: the goal itself)."""
        B, K = len(z), len(self.landmarks)
        per_goal = [self.to_goal(z_goal[b]) for b in range(B)]  # one cached Dijkstra per distinct goal
        D = np.stack([p[0] for p in per_goal])  # (B, K)
        nxt = np.stack([p[1] for p in per_goal])
        d_sw = self.embedding.distance_t(z[:, None], self.landmarks[None]).cpu().numpy()  # (B, K)
        d_sg = self.embedding.distance_t(z, z_goal).cpu().numpy()
        near = d_sw <= self.radius
        total = np.where(near, d_sw + D, np.inf)
        w = total.argmin(1)
        rows = np.arange(B)
        use = np.isfinite(total[rows, w]) & (d_sg > self.radius)
        for _ in range(hops):  # walk on while the next landmark is still within r of s
            n = nxt[rows, w]
            step = (n >= 0) & near[rows, np.maximum(n, 0)]
            if not step.any():
                break
            w = np.where(step, n, w)
        out = z_goal.clone()
        sel = torch.as_tensor(np.nonzero(use)[0], device=z.device)
        out[sel] = self.landmarks[torch.as_tensor(w[use], device=self.landmarks.device)]
        return out, np.where(use, w, -1)
