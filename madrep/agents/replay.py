"""Replay memories: uniform and prioritized (Schaul et al. 2015; thesis eqs. 2.24–2.27).

Both store flat numpy arrays in a ring; ``add`` and ``sample`` work on whole batches. The
prioritized buffer keeps its priorities in a :class:`BlockSum` (a two-level sum tree; the binary
:class:`SumTree` is kept too), both vectorised over the batch (no loop per sample).
"""
from __future__ import annotations

from typing import Any

import numpy as np

Batch = dict[str, np.ndarray]


class SumTree:
    """Binary sum tree over ``capacity`` non-negative leaves, stored as one array.

    Node ``k`` has children ``2k`` and ``2k + 1``; the root is node 1 and leaf ``i`` is node
    ``n_leaves + i`` (``n_leaves`` = ``capacity`` rounded up to a power of two; padding leaves
    stay 0 and are never sampled). A companion min-tree gives the smallest stored value in O(1).
    """

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError("SumTree capacity must be >= 1")
        self.capacity = int(capacity)
        self.n_leaves = 1 << max(0, (self.capacity - 1).bit_length())
        self.depth = self.n_leaves.bit_length() - 1
        self.tree = np.zeros(2 * self.n_leaves, dtype=np.float64)
        self.min_tree = np.full(2 * self.n_leaves, np.inf, dtype=np.float64)

    @property
    def total(self) -> float:
        return float(self.tree[1])

    @property
    def min(self) -> float:
        """Smallest value among the leaves set so far (inf when none is)."""
        return float(self.min_tree[1])

    def leaves(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Leaf values (all ``capacity`` of them, or those at ``idx``)."""
        leaves = self.tree[self.n_leaves : self.n_leaves + self.capacity]
        return leaves.copy() if idx is None else leaves[np.asarray(idx)]

    def update(self, idx: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``idx`` to ``values`` and recompute their ancestors (duplicates: last wins).

        Parents are recomputed from both children, not incremented, so duplicate indices in a
        batch are harmless: one vectorised pass per tree level.
        """
        idx = np.asarray(idx, dtype=np.int64).ravel()
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), idx.shape)
        if np.any(values < 0) or not np.all(np.isfinite(values)):
            raise ValueError("SumTree values must be finite and non-negative")
        if len(idx) == 1:  # one online add: scalar walk up, far cheaper than array ops per level
            self._update_one(int(idx[0]), float(values[0]))
            return
        nodes = idx + self.n_leaves
        self.tree[nodes] = values  # numpy fancy assignment: the last duplicate wins
        self.min_tree[nodes] = values
        for _ in range(self.depth):
            nodes >>= 1
            left, right = 2 * nodes, 2 * nodes + 1
            self.tree[nodes] = self.tree[left] + self.tree[right]
            self.min_tree[nodes] = np.minimum(self.min_tree[left], self.min_tree[right])

    def _update_one(self, i: int, value: float) -> None:
        tree, min_tree = self.tree, self.min_tree
        node = i + self.n_leaves
        tree[node] = min_tree[node] = value
        while node > 1:
            node >>= 1
            tree[node] = tree[2 * node] + tree[2 * node + 1]
            min_tree[node] = min(min_tree[2 * node], min_tree[2 * node + 1])

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index whose cumulative-sum interval holds each ``mass`` in [0, total)."""
        mass = np.asarray(mass, dtype=np.float64).copy()
        nodes = np.ones(mass.shape, dtype=np.int64)
        for _ in range(self.depth):
            left = 2 * nodes
            left_mass = self.tree[left]
            # go right when the mass lies past the left subtree, never into an empty subtree
            right = (mass >= left_mass) & (self.tree[left + 1] > 0)
            mass = np.where(right, mass - left_mass, mass)
            nodes = np.where(right, left + 1, left)
        return np.minimum(nodes - self.n_leaves, self.capacity - 1)

    def sample(self, n: int, rng: np.random.Generator, *, stratified: bool = True) -> np.ndarray:
        """``n`` leaf indices drawn with probability proportional to their value."""
        total = self.total
        if total <= 0:
            raise ValueError("cannot sample from an empty SumTree")
        if stratified:  # one draw per equal-mass segment (Schaul et al., appendix B.2.1)
            mass = (np.arange(n) + rng.random(n)) * (total / n)
        else:
            mass = rng.random(n) * total
        return self.find(np.minimum(mass, np.nextafter(total, 0)))


class BlockSum:
    """Sums of non-negative leaves in blocks of ``block`` (a two-level sum tree): :class:`SumTree`'s
    interface (``update``, ``sample``, ``find``, ``total``, ``min``, ``leaves``) in a constant number of
    numpy calls, where the tree needs several per level (16 levels for 5e4 slots).

    An update rewrites the leaves and re-sums only the touched blocks; a search finds the block by
    ``searchsorted`` on the block sums' cumulative sum, then the leaf by a cumulative sum inside
    the block.
    """

    def __init__(self, capacity: int, block: int | None = None) -> None:
        if capacity < 1:
            raise ValueError("BlockSum capacity must be >= 1")
        if block is None:  # cost ~ capacity / block (block sums) + batch * block (one block per draw): block ~ sqrt(capacity / 100)
            block = 1 << int(np.clip(np.ceil(np.log2(np.sqrt(capacity / 100.0) + 1)), 3, 10))
        self.capacity, self.block = int(capacity), int(block)
        self.n_blocks = -(-self.capacity // self.block)
        self.values = np.zeros(self.n_blocks * self.block, dtype=np.float64)
        self.rows = self.values.reshape(self.n_blocks, self.block)
        self.sums = np.zeros(self.n_blocks, dtype=np.float64)
        self.mins = np.full(self.n_blocks, np.inf, dtype=np.float64)
        self.min_values = np.full(self.n_blocks * self.block, np.inf, dtype=np.float64)  # inf where never written
        self.min_rows = self.min_values.reshape(self.n_blocks, self.block)

    @property
    def total(self) -> float:
        return float(self.sums.sum())

    @property
    def min(self) -> float:
        """Smallest value among the leaves set so far (inf when none is)."""
        return float(self.mins.min())

    def leaves(self, idx: np.ndarray | None = None) -> np.ndarray:
        leaves = self.values[: self.capacity]
        return leaves.copy() if idx is None else leaves[np.asarray(idx)]

    def update(self, idx: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``idx`` to ``values`` (duplicates: last wins) and re-sum their blocks.

        ``idx`` and ``values`` may be scalars (one leaf) or a scalar value for many leaves; an
        empty batch is a no-op.
        """
        idx = np.asarray(idx, dtype=np.int64).ravel()
        values = np.broadcast_to(np.asarray(values, dtype=np.float64).ravel(), idx.shape)
        if len(idx) == 0:
            return
        if not (values.min() >= 0 and np.isfinite(values.max())):
            raise ValueError("BlockSum values must be finite and non-negative")
        self.values[idx] = values
        self.min_values[idx] = values
        blocks = idx // self.block if len(idx) == 1 else np.unique(idx // self.block)
        self.sums[blocks] = self.rows[blocks].sum(axis=1)
        self.mins[blocks] = self.min_rows[blocks].min(axis=1)

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index whose cumulative-sum interval holds each ``mass`` in [0, total); never an empty leaf."""
        mass = np.asarray(mass, dtype=np.float64)
        csum = np.cumsum(self.sums)
        b = np.minimum(np.searchsorted(csum, mass, side="right"), self.n_blocks - 1)
        b = np.where(self.sums[b] > 0, b, np.flatnonzero(self.sums > 0)[-1])  # mass at the very top (round-off)
        within = mass - (csum[b] - self.sums[b])
        rows = self.rows[b]
        j = (np.cumsum(rows, axis=1) <= within[:, None]).sum(axis=1)
        j = np.minimum(j, self.block - 1)
        bad = rows[np.arange(len(b)), j] <= 0  # round-off past the block's last non-empty leaf
        if bad.any():
            last = self.block - 1 - np.argmax(rows[bad][:, ::-1] > 0, axis=1)
            j[bad] = last
        return np.minimum(b * self.block + j, self.capacity - 1)

    def sample(self, n: int, rng: np.random.Generator, *, stratified: bool = True) -> np.ndarray:
        """``n`` leaf indices drawn with probability proportional to their value."""
        total = self.total
        if total <= 0:
            raise ValueError("cannot sample from an empty BlockSum")
        mass = (np.arange(n) + rng.random(n)) * (total / n) if stratified else rng.random(n) * total
        return self.find(np.minimum(mass, np.nextafter(total, 0)))


class ReplayBuffer:
    """Uniform experience replay over transitions (s, a, r, s', terminated)."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], action_shape: tuple[int, ...] = (),
                 action_dtype: Any = np.int64, obs_dtype: Any = np.float32) -> None:
        self.capacity = int(capacity)
        self.obs = np.zeros((self.capacity, *obs_shape), dtype=obs_dtype)
        self.next_obs = np.zeros((self.capacity, *obs_shape), dtype=obs_dtype)
        self.actions = np.zeros((self.capacity, *action_shape), dtype=action_dtype)
        self.rewards = np.zeros(self.capacity, dtype=np.float32)
        self.terminated = np.zeros(self.capacity, dtype=np.float32)
        self.pos = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray,
            terminated: np.ndarray) -> np.ndarray:
        """Store a batch of transitions (leading axis = batch); returns their slot indices."""
        obs = np.asarray(obs)
        n = len(obs)
        idx = (self.pos + np.arange(n)) % self.capacity
        self.obs[idx] = obs
        self.actions[idx] = action
        self.rewards[idx] = reward
        self.next_obs[idx] = next_obs
        self.terminated[idx] = terminated
        self.pos = int((self.pos + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))
        return idx

    def _gather(self, idx: np.ndarray) -> Batch:
        return {
            "obs": self.obs[idx],
            "actions": self.actions[idx],
            "rewards": self.rewards[idx],
            "next_obs": self.next_obs[idx],
            "terminated": self.terminated[idx],
            "indices": idx,
        }

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """A uniform batch; ``weights`` are all ones."""
        idx = rng.integers(self.size, size=batch_size)
        batch = self._gather(idx)
        batch["weights"] = np.ones(batch_size, dtype=np.float32)
        return batch

    def update_priorities(self, idx: np.ndarray, td_errors: np.ndarray) -> None:
        """No-op (uniform replay), so callers can treat both buffers alike."""


def per_priority(td_errors: np.ndarray, eps: float, alpha: float) -> np.ndarray:
    """Priority of a transition, p_i = (|δ_i| + ε)^α (eqs. 2.24, 2.26; α is the thesis' ϑ)."""
    return (np.abs(np.asarray(td_errors, dtype=np.float64)) + eps) ** alpha


def per_probabilities(priorities: np.ndarray) -> np.ndarray:
    """Replay probability P(i) = p_i / Σ_k p_k of prioritized priorities (eq. 2.27)."""
    priorities = np.asarray(priorities, dtype=np.float64)
    return priorities / priorities.sum()


def importance_weights(probs: np.ndarray, n: int, beta: float, min_prob: float) -> np.ndarray:
    """IS correction w_i = (N·P(i))^-β / max_j w_j (Schaul et al. 2015, sec. 3.4).

    The maximum is over the whole buffer, i.e. attained at its least likely transition
    ``min_prob``, so weights lie in (0, 1].
    """
    return ((n * probs) ** -beta / (n * min_prob) ** -beta).astype(np.float32)


class PrioritizedReplayBuffer(ReplayBuffer):
    """Proportional prioritized replay: P(i) ∝ (|δ_i| + ε)^α, IS weights with β annealed to 1.

    New transitions get the largest priority seen so far, so each is replayed at least once soon.
    ``beta`` rises linearly from ``beta0`` to 1 over ``beta_steps`` calls of :meth:`sample`.
    """

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], action_shape: tuple[int, ...] = (),
                 action_dtype: Any = np.int64, obs_dtype: Any = np.float32, *, alpha: float = 0.6,
                 beta0: float = 0.4, beta_steps: int = 100_000, eps: float = 1e-6) -> None:
        super().__init__(capacity, obs_shape, action_shape, action_dtype, obs_dtype)
        self.alpha, self.beta0, self.beta_steps, self.eps = float(alpha), float(beta0), int(beta_steps), float(eps)
        self.tree = BlockSum(self.capacity)
        self.max_priority = 1.0
        self.n_sampled = 0

    @property
    def beta(self) -> float:
        frac = min(1.0, self.n_sampled / max(1, self.beta_steps))
        return self.beta0 + frac * (1.0 - self.beta0)

    def add(self, obs, action, reward, next_obs, terminated) -> np.ndarray:
        idx = super().add(obs, action, reward, next_obs, terminated)
        self.tree.update(idx, np.full(len(idx), self.max_priority))
        return idx

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """A batch drawn with P(i) (eq. 2.27) and its importance weights in ``weights``."""
        idx = self.tree.sample(batch_size, rng)
        total = self.tree.total
        probs = self.tree.leaves(idx) / total
        min_prob = self.tree.min / total
        batch = self._gather(idx)
        batch["weights"] = importance_weights(probs, self.size, self.beta, min_prob)
        self.n_sampled += 1
        return batch

    def update_priorities(self, idx: np.ndarray, td_errors: np.ndarray) -> None:
        """Re-prioritise sampled transitions from their new TD errors (eq. 2.26)."""
        p = per_priority(td_errors, self.eps, self.alpha).ravel()
        self.tree.update(idx, p)
        if p.size:
            self.max_priority = max(self.max_priority, float(p.max()))
