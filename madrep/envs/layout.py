"""Grid-world layouts: the ASCII map of a world (``GridSpec``), parsed into cells, and its rooms.

The layout characters are described in ``madrep.envs.grid``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

ARROWS = {"^": 0, "v": 1, "<": 2, ">": 3}


@dataclass(frozen=True)
class GridSpec:
    """Static description of a grid world (see the module docstring for the layout)."""

    layout: tuple[str, ...]
    items: tuple[tuple[int, int], ...] = ()  # positions of K/D/T in collection order
    start: tuple[int, int] | None = None  # None: the S cell, or uniform over free cells if no S
    goal: tuple[int, int] | None = None  # None: the G (or locked D) cell if any
    random_start: bool = False
    max_steps: int = 200
    random_action_prob: float = 0.0  # with this probability the action is replaced by a uniform one
    stay_prob: float = 0.0  # with this probability the agent stays where it is
    goal_reward: float = 1.0
    step_reward: float = 0.0
    item_reward: float = 0.0  # reward for collecting each item (K, D, T)
    cliff_reward: float = -100.0
    locked_goal: bool = False  # the goal cell is a door that opens once every item is held
    sample_goal: bool = False  # a new goal cell, uniform over free cells, every episode
    normalize: bool = False  # (x, y) observations scaled to [0, 1] over the interior
    regions: str | None = None  # "rooms" (components between doorways) | "inventory" | None
    description: str = ""


def parse_layout(layout: Sequence[str]) -> dict[str, Any]:
    """Find walls, special cells and arrow cells in an ASCII layout."""
    rows = list(layout)
    h, w = len(rows), max(len(r) for r in rows)
    grid = np.full((h, w), "#", dtype="<U1")
    for y, r in enumerate(rows):
        grid[y, : len(r)] = list(r)
    found: dict[str, list[tuple[int, int]]] = {}
    for ch in "SGKDTC":
        ys, xs = np.nonzero(grid == ch)
        found[ch] = [(int(x), int(y)) for x, y in zip(xs, ys)]
    arrow = np.full((h, w), -1, dtype=np.int64)
    for ch, a in ARROWS.items():
        arrow[grid == ch] = a
    return {"grid": grid, "wall": grid == "#", "cliff": grid == "C", "arrow": arrow, "found": found, "shape": (h, w)}


def room_map(free: np.ndarray) -> np.ndarray:
    """Room id of every cell (-1 on walls): connected free areas separated by doorway cells.

    A doorway is a free cell with walls on both sides along one axis; it joins the room of its
    lowest-numbered neighbour. Rooms are numbered in raster order of their top-left cell.
    """
    from scipy import ndimage

    pad = np.pad(free, 1, constant_values=False)
    c = pad[1:-1, 1:-1]
    door = c & ((~pad[1:-1, :-2] & ~pad[1:-1, 2:]) | (~pad[:-2, 1:-1] & ~pad[2:, 1:-1]))
    labels, _ = ndimage.label(free & ~door)
    labels = labels.astype(np.int64) - 1  # rooms 0.., walls and doorways -1
    big = np.iinfo(np.int64).max
    lp = np.pad(np.where(labels >= 0, labels, big), 1, constant_values=big)
    neigh = np.minimum.reduce([lp[:-2, 1:-1], lp[2:, 1:-1], lp[1:-1, :-2], lp[1:-1, 2:]])
    labels[door] = np.where(neigh[door] < big, neigh[door], -1)
    return labels
