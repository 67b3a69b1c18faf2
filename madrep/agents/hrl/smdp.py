"""The task SMDP a manager discovers online (thesis §6.2.2, Algorithm 6.1) and value iteration over it.

Regions are found as the agent meets them; each region z has an exploration option o_z^e and one
option o_{z,z'} per neighbour z' seen in a region transition; a terminal state is a region of its
own. Option transitions are taken as deterministic, P(z' | z, o_{z,z'}) = 1 (§6.2.2), and each
option's reward is the running mean of the returns it collected (eq. 6.3). Value iteration then
gives the manager's option values Q(z, o).
"""
from __future__ import annotations

from typing import Any, Hashable

import numpy as np

EXPLORE = -1  # target of an exploration option


def smdp_reward(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Eq. 6.3: r̂(z, o) = (Σ_i R_i(z, o)) / C(z, o), the mean return of option o from region z (0 where unseen)."""
    return np.where(count > 0, total / np.maximum(count, 1), 0.0)


def value_iteration(src: np.ndarray, dst: np.ndarray, reward: np.ndarray, terminal: np.ndarray, n_regions: int,
                    gamma: float, tol: float = 1e-8, max_iter: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    """Value iteration on a deterministic SMDP: option k goes from region src[k] to dst[k] (dst = -1:
    exploration, no continuation) and pays reward[k]; terminal regions have V = 0.

        Q(z, o) = r̂(z, o) + γ V(z'_o) · [o is not exploration],   V(z) = max_o Q(z, o)

    Returns (Q per option, V per region); regions without options have V = 0.
    """
    src, dst = np.asarray(src, dtype=np.int64), np.asarray(dst, dtype=np.int64)
    reward = np.asarray(reward, dtype=np.float64)
    terminal = np.asarray(terminal, dtype=bool)
    v = np.zeros(n_regions)
    q = reward.copy()
    cont = (dst >= 0)
    for _ in range(max_iter):
        nxt = np.where(cont, v[np.maximum(dst, 0)], 0.0)
        q = reward + gamma * nxt
        new = np.full(n_regions, -np.inf)
        np.maximum.at(new, src, q)
        new = np.where(np.isfinite(new) & ~terminal, new, 0.0)
        if np.max(np.abs(new - v), initial=0.0) < tol:
            v = new
            break
        v = new
    return q, v


class TaskSMDP:
    """Regions, options and eq. 6.3 statistics of the discovered task SMDP."""

    def __init__(self) -> None:
        self.keys: list[Hashable] = []  # region key of each region index
        self.index: dict[Hashable, int] = {}
        self.terminal: list[bool] = []
        self.src: list[int] = []  # per option
        self.dst: list[int] = []
        self.by_pair: dict[tuple[int, int], int] = {}
        self.options_of: list[list[int]] = []
        self.total: list[float] = []
        self.count: list[int] = []

    # ----------------------------------------------------------- growing
    @property
    def n_regions(self) -> int:
        return len(self.keys)

    @property
    def n_options(self) -> int:
        return len(self.src)

    def region(self, key: Hashable, terminal: bool = False) -> tuple[int, bool]:
        """Index of region ``key``, adding it (with its exploration option) when new; (index, was_new)."""
        i = self.index.get(key)
        if i is not None:
            return i, False
        i = len(self.keys)
        self.keys.append(key)
        self.index[key] = i
        self.terminal.append(bool(terminal))
        self.options_of.append([])
        if not terminal:
            self._add_option(i, EXPLORE)
        return i, True

    def _add_option(self, z: int, target: int) -> int:
        k = len(self.src)
        self.src.append(z)
        self.dst.append(target)
        self.total.append(0.0)
        self.count.append(0)
        self.options_of[z].append(k)
        if target != EXPLORE:
            self.by_pair[(z, target)] = k
        return k

    def link(self, z: int, z2: int) -> tuple[int, bool]:
        """The option o_{z,z'} for an observed region transition, added when new; (option, was_new)."""
        k = self.by_pair.get((z, z2))
        if k is not None:
            return k, False
        return self._add_option(z, z2), True

    def record(self, option: int, ret: float) -> None:
        """One more return R_i(z, o) of option ``option`` (eq. 6.3)."""
        self.total[option] += float(ret)
        self.count[option] += 1

    # ----------------------------------------------------------- planning
    def plan(self, gamma: float) -> np.ndarray:
        """Option values Q(z, o) by value iteration with eq. 6.3 rewards."""
        if not self.src:
            return np.zeros(0)
        r = smdp_reward(np.asarray(self.total), np.asarray(self.count))
        q, _ = value_iteration(np.asarray(self.src), np.asarray(self.dst), r, np.asarray(self.terminal), self.n_regions, gamma)
        return q

    def reset_values(self) -> None:
        """Forget the eq. 6.3 statistics (HRL-TRANSFER: the manager's values are reset per task)."""
        self.total = [0.0] * len(self.total)
        self.count = [0] * len(self.count)

    def graph(self) -> dict[str, Any]:
        """The option graph as JSON: regions (key, terminal) and options (from, to, mean return, count)."""
        r = smdp_reward(np.asarray(self.total, dtype=float), np.asarray(self.count)) if self.src else np.zeros(0)
        return {
            "regions": [{"id": i, "key": _jsonable(k), "terminal": t} for i, (k, t) in enumerate(zip(self.keys, self.terminal))],
            "options": [{"id": k, "from": s, "to": (None if d == EXPLORE else d), "kind": "explore" if d == EXPLORE else "transition",
                         "mean_return": round(float(r[k]), 6), "count": int(self.count[k])} for k, (s, d) in enumerate(zip(self.src, self.dst))],
            "edges": sorted([[int(s), int(d)] for s, d in zip(self.src, self.dst) if d != EXPLORE]),
        }


def _jsonable(key: Any) -> Any:
    if isinstance(key, tuple):
        return [_jsonable(k) for k in key]
    if isinstance(key, (np.integer,)):
        return int(key)
    return key
