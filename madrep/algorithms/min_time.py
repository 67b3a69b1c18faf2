"""Minimum-time MAD on continuous states with discrete actions, by forward search over cells.

For a deterministic step f(x, a), the MAD from x_0 to a goal is the least t such that some action
sequence a_0..a_{t-1} brings x_t into the goal's box (eq. 8.1 on a continuous state space).
:func:`forward_search` finds, for every source, the first time each cell of a regular grid is
entered: breadth-first, every action at every step, and only the first state to enter a cell is
expanded further (a state that enters a visited cell later is dropped). Every state kept is the end
of a real action sequence of ``step``, so each time found is achievable, and the search tightens as
the cells shrink. Vectorised over sources: one frontier array, one visited table.

Used with the true step for MountainCar's ground truth (``madrep.envs.mountaincar_truth``) and with
a step learned from the dataset by the ``min-time`` objective (``madrep.train.min_time``). No torch.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

Step = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (states (M, d), actions (M,)) -> next states (M, d)


def grid_points(axes: list[np.ndarray]) -> np.ndarray:
    """Every point of the grid axes[0] x ... x axes[d-1], (prod of lengths, d), in C order (the last axis fastest)."""
    return np.stack([m.ravel() for m in np.meshgrid(*axes, indexing="ij")], 1)


def cell_index(x: np.ndarray, low: np.ndarray, cell: np.ndarray, shape: np.ndarray) -> np.ndarray:
    """Flat C-order index of the cell of every state (M, d); states off the grid go to its edge cells."""
    shape = np.asarray(shape, np.int64)
    ci = np.clip(np.floor((x - low) / cell).astype(np.int64), 0, shape - 1)
    strides = np.array([int(np.prod(shape[k + 1:])) for k in range(len(shape))], np.int64)
    return ci @ strides


def forward_search(src: np.ndarray, step: Step, n_actions: int, low: np.ndarray, cell: np.ndarray, shape: tuple[int, ...],
                   expandable: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None, max_depth: int = 2000,
                   keep_states: bool = False, search: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """First-entry time of every cell from every source: (depth (S, prod shape) int32, -1 = never; the
    state that entered first, (S, prod shape, d), when ``keep_states``). ``search`` (optional) gives
    the search each start state belongs to (several start states, e.g. a goal box, per search).

    ``expandable(states, cells) -> bool`` says which newly entered states are searched further
    (terminal states and cells outside the known region are not). Memory: S x cells x (4 + 8 d)."""
    src = np.asarray(src, np.float64).reshape(len(src), -1)
    sid = np.arange(len(src)) if search is None else np.asarray(search, np.int64)
    S, d = int(sid.max()) + 1 if len(sid) else 0, src.shape[1]
    C = int(np.prod(shape))
    depth = np.full(S * C, -1, np.int32)
    rep = np.zeros((S * C, d)) if keep_states else None
    x, t = src.copy(), 0
    while len(x) and t <= max_depth:
        c = cell_index(x, low, cell, np.asarray(shape))
        key = sid * C + c
        new = depth[key] < 0
        key, first = np.unique(key[new], return_index=True)
        sid, x, c = sid[new][first], x[new][first], c[new][first]
        depth[key] = t
        if rep is not None:
            rep[key] = x
        if expandable is not None:
            live = expandable(x, c)
            sid, x = sid[live], x[live]
        sid = np.repeat(sid, n_actions)
        x = step(np.repeat(x, n_actions, axis=0), np.tile(np.arange(n_actions), len(x)))
        t += 1
    return depth.reshape(S, C), None if rep is None else rep.reshape(S, C, d)
