"""The grid worlds of the thesis (and a few asymmetric ones), as ASCII layouts on :class:`GridWorld`.

Coordinates are 1-indexed on the interior, as in the thesis: a 25×25 world has cells (1..25, 1..25)
inside its outer wall. Each class takes the keyword arguments of :class:`GridWorld`
(``random_start``, ``max_steps``, ``goal``, ``jitter``, ``obs_mode``, ``render_mode``);
KeyDoorTreasure1/2 also take ``sparse`` (reward only at the treasure, thesis §5.3).
"""
from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from madrep.errors import BadInput

from .grid import GridSpec, GridWorld


# ---------------------------------------------------------------------- layout builders
def open_layout(width: int, height: int) -> tuple[str, ...]:
    """An empty ``width`` × ``height`` interior inside an outer wall."""
    return ("#" * (width + 2),) + tuple("#" + "." * width + "#" for _ in range(height)) + ("#" * (width + 2),)


def put(layout: Sequence[str], cells: dict[tuple[int, int], str]) -> tuple[str, ...]:
    """Copy of ``layout`` with characters written at (x, y) cells."""
    g = [list(r) for r in layout]
    for (x, y), ch in cells.items():
        g[y][x] = ch
    return tuple("".join(r) for r in g)


def rooms_layout(heights: Sequence[int], band_widths: Sequence[Sequence[int]]) -> tuple[str, ...]:
    """Rooms in horizontal bands of the given heights; band r is split into rooms of ``band_widths[r]``.

    Rooms are separated by one-cell walls with a one-cell doorway in the middle of every wall
    between neighbours in a band, and one doorway from each room down to the band below.
    """
    width = sum(band_widths[0]) + len(band_widths[0]) - 1
    if any(sum(w) + len(w) - 1 != width for w in band_widths):
        raise ValueError("every band must span the same width")
    height = sum(heights) + len(heights) - 1
    g = np.full((height + 2, width + 2), "#")
    y0 = 1
    for r, (h, widths) in enumerate(zip(heights, band_widths)):
        x0 = 1
        for c, w in enumerate(widths):
            g[y0 : y0 + h, x0 : x0 + w] = "."
            if c + 1 < len(widths):
                g[y0 + h // 2, x0 + w] = "."  # doorway to the right
            if r + 1 < len(heights):
                xd = x0 + w // 2
                below = np.cumsum([1] + [wi + 1 for wi in band_widths[r + 1]])[1:-1] - 1  # wall columns below
                if xd in below:
                    xd += 1
                g[y0 + h, xd] = "."  # doorway down
            x0 += w + 1
        y0 += h + 1
    return tuple("".join(row) for row in g)


# ---------------------------------------------------------------------- layouts
ONE_WAY_ROOMS = (  # four rooms joined in a cycle by one-way doors: top-left -> top-right -> bottom-right -> bottom-left -> top-left
    "#############",
    "#.....#.....#",
    "#.....#.....#",
    "#.....>.....#",
    "#.....#.....#",
    "#.....#.....#",
    "##^#######v##",
    "#.....#.....#",
    "#.....#.....#",
    "#.....<.....#",
    "#.....#.....#",
    "#.....#.....#",
    "#############",
)

FOUR_ROOMS = (  # Sutton, Precup & Singh (1999); thesis §3.2
    "#############",
    "#S....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#.....#",
    "#.....#.....#",
    "##.####.....#",
    "#.....###.###",
    "#.....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#....G#",
    "#############",
)

KEY_DOOR_TREASURE = (  # four rooms; the bottom-right room opens only through the door D
    "#############",
    "#S....#.....#",
    "#.....#.....#",
    "#...........#",
    "#.....#.....#",
    "#.....#.....#",
    "##.####.....#",
    "#.....###D###",
    "#.....#.....#",
    "#.....#.....#",
    "#.....#...T.#",
    "#.....#.....#",
    "#############",
)

CLIFF_WALKING = (  # gymnasium's CliffWalking-v0, 4 × 12
    "##############",
    "#............#",
    "#............#",
    "#............#",
    "#SCCCCCCCCCCG#",
    "##############",
)

ONE_WAY_MAZE = (  # two mazes joined by one-way gates: left -> right at the top, right -> left at the bottom
    "###########",
    "#....>....#",
    "#.##.#.##.#",
    "#..#.#.#..#",
    "##.#.#.#.##",
    "#..#.#.#..#",
    "#.##.#.##.#",
    "#....#....#",
    "#.##.#.##.#",
    "#....<....#",
    "###########",
)

SLIPPERY_GRID = put(open_layout(10, 10), {(5, y): "#" for y in range(1, 11)} | {(5, 3): ">", (5, 8): "<"})

CORRIDOR_MAZE = (  # a perfect maze: dead ends everywhere, walls make Euclidean distance misleading
    "#################",
    "#.#...#.........#",
    "#.#.#.#.#######.#",
    "#.#.#.#...#.#...#",
    "#.#.#####.#.#.###",
    "#.#.#.....#.#...#",
    "#.#.#.#####.###.#",
    "#.#...#.....#...#",
    "#.#.#######.#.###",
    "#.#.#...#...#...#",
    "#.#.#.#.#.#####.#",
    "#.#.#.#...#...#.#",
    "#.#.#.###.#.#.#.#",
    "#.#...#...#.#.#.#",
    "#.#########.#.#.#",
    "#...........#...#",
    "#################",
)

NINE_ROOMS = rooms_layout((6, 5, 6), ((6, 5, 6),) * 3)  # 19 × 19 interior, rooms 6/5/6 wide
NINE_ROOMS_IMBALANCED = rooms_layout((9, 5, 3), ((3, 5, 9),) * 3)
NINE_ROOMS_GEOMETRIC = rooms_layout((6, 5, 6), ((4, 6, 7), (6, 5, 6), (8, 5, 4)))


# ---------------------------------------------------------------------- worlds
class _World(GridWorld):
    SPEC: GridSpec

    def __init__(self, **kwargs) -> None:
        super().__init__(self.SPEC, **kwargs)


class EmptyGridWorld(_World):
    """25×25 empty grid, start (1, 1), +1 at goal (25, 25), 200 steps (thesis §7.4)."""

    SPEC = GridSpec(open_layout(25, 25), start=(1, 1), goal=(25, 25), max_steps=200,
                    description="25x25 empty grid, start (1,1), +1 at goal (25,25), 200 steps")


class KeyDoorGridWorld(_World):
    """8×8 grid, state (x, y, has_key): key (8, 8), door (8, 1) opened with the key for +1, 100 steps (§7.4)."""

    SPEC = GridSpec(put(open_layout(8, 8), {(8, 8): "K", (8, 1): "D"}), items=((8, 8),), start=(1, 1), goal=(8, 1),
                    locked_goal=True, max_steps=100, regions="inventory",
                    description="8x8, obs (x,y,has_key), key (8,8), door (8,1) +1 with key, 100 steps")


class KeyDoor0(_World):
    """10×10 reward-free grid with a key, start (1, 1); regions: has-key / no-key (thesis §6.2.1)."""

    SPEC = GridSpec(put(open_layout(10, 10), {(5, 5): "K"}), items=((5, 5),), start=(1, 1), max_steps=100,
                    regions="inventory", description="10x10 reward-free, key at (5,5), start (1,1), regions has-key/no-key")


class KeyDoor(_World):
    """KeyDoor0 with a door at (10, 10): +1 on opening it with the key, 40 steps (thesis §6.2.3)."""

    SPEC = GridSpec(put(open_layout(10, 10), {(5, 5): "K", (10, 10): "D"}), items=((5, 5),), start=(1, 1),
                    goal=(10, 10), locked_goal=True, max_steps=40, regions="inventory",
                    description="KeyDoor0 + door (10,10): +1 on opening it with the key, 40 steps")


class NineRooms0(_World):
    """19×19 nine rooms (3×3, 6/5/6 cells wide) joined by doorways, random starts, no goal (§6.2.1)."""

    SPEC = GridSpec(NINE_ROOMS, random_start=True, max_steps=100, regions="rooms",
                    description="19x19 nine rooms, random starts, reward-free")


class NineRooms1(_World):
    """NineRooms, start (1, 1), +1 at goal (10, 3) in the next room, 200 steps (§6.2.3)."""

    SPEC = GridSpec(NINE_ROOMS, start=(1, 1), goal=(10, 3), max_steps=200, regions="rooms",
                    description="nine rooms, start (1,1), +1 at goal (10,3), 200 steps")


class NineRooms2(_World):
    """NineRooms, start (1, 1), +1 at goal (10, 10) in the centre room, 200 steps (§6.2.3)."""

    SPEC = GridSpec(NINE_ROOMS, start=(1, 1), goal=(10, 10), max_steps=200, regions="rooms",
                    description="nine rooms, start (1,1), +1 at goal (10,10), 200 steps")


class NineRooms3(_World):
    """NineRooms, start (1, 1), +1 at the farthest cell (19, 19), 200 steps (§6.2.3)."""

    SPEC = GridSpec(NINE_ROOMS, start=(1, 1), goal=(19, 19), max_steps=200, regions="rooms",
                    description="nine rooms, start (1,1), +1 at goal (19,19), 200 steps")


class NineRoomsImbalanced(_World):
    """NineRooms0 with imbalanced rooms (columns 3/5/9, rows 9/5/3 wide), random starts (Fig. 6.2)."""

    SPEC = GridSpec(NINE_ROOMS_IMBALANCED, random_start=True, max_steps=100, regions="rooms",
                    description="nine rooms of imbalanced sizes (3/5/9), random starts, reward-free")


class NineRoomsGeometric(_World):
    """NineRooms0 with staggered walls: each band of rooms split at different columns (Fig. 6.2)."""

    SPEC = GridSpec(NINE_ROOMS_GEOMETRIC, random_start=True, max_steps=100, regions="rooms",
                    description="nine rooms with staggered walls, random starts, reward-free")


class FourRooms(_World):
    """Sutton's four-room task: start (1, 1), goal (11, 11), moves succeed 80 %, stay 20 % (§3.2)."""

    SPEC = GridSpec(FOUR_ROOMS, stay_prob=0.2, max_steps=200, regions="rooms",
                    description="Sutton four rooms, 80% move / 20% stay, +1 at goal (11,11)")


class _KeyDoorTreasure(_World):
    """Key-door-treasure (§5.3): ``sparse=True`` pays only the treasure (+1), ``sparse=False`` (default) +1 for every object."""

    def __init__(self, sparse: bool = False, **kwargs) -> None:
        if not isinstance(sparse, (bool, np.bool_)):
            raise BadInput(f"env_kwargs: sparse must be true or false, got {sparse!r}")
        self.sparse = bool(sparse)
        GridWorld.__init__(self, replace(self.SPEC, item_reward=0.0) if sparse else self.SPEC, **kwargs)


class KeyDoorTreasure1(_KeyDoorTreasure):
    """Key-door-treasure-1: key in the door's room; 20 % random actions, 300 steps, obs (x, y, inventory) (§5.4)."""

    SPEC = GridSpec(put(KEY_DOOR_TREASURE, {(10, 2): "K"}), items=((10, 2), (9, 7), (10, 10)), goal=(10, 10),
                    random_action_prob=0.2, max_steps=300, item_reward=1.0, regions="rooms",
                    description="key in the door's room, door, treasure; 20% random actions, 300 steps; sparse=true: reward only at the treasure")


class KeyDoorTreasure2(_KeyDoorTreasure):
    """Key-door-treasure-2: key in another room than the door; otherwise as -1 (§5.4)."""

    SPEC = GridSpec(put(KEY_DOOR_TREASURE, {(2, 10): "K"}), items=((2, 10), (9, 7), (10, 10)), goal=(10, 10),
                    random_action_prob=0.2, max_steps=300, item_reward=1.0, regions="rooms",
                    description="key in a different room from the door; 20% random actions, 300 steps; sparse=true: reward only at the treasure")


class GridWorld40(_World):
    """40×40 multi-goal grid: goal sampled per episode, -1 per step, 0 and termination at it, 50 steps (§8.2.1)."""

    SPEC = GridSpec(open_layout(40, 40), random_start=True, sample_goal=True, max_steps=50, step_reward=-1.0,
                    goal_reward=0.0, description="40x40 multi-goal: goal per episode in info['goal'], -1/step, 50 steps")


class CliffWalking(_World):
    """Gymnasium's 4×12 CliffWalking on GridWorld: cliff -100 and back to start, -1 per step; obs in [0, 1]."""

    SPEC = GridSpec(CLIFF_WALKING, step_reward=-1.0, goal_reward=-1.0, cliff_reward=-100.0, normalize=True,
                    max_steps=200, description="4x12 cliff: -1/step, cliff -100 back to start, obs (x,y) in [0,1]")


class OneWayMaze(_World):
    """A small maze with one-way gates (arrow cells), random starts, reward-free."""

    SPEC = GridSpec(ONE_WAY_MAZE, random_start=True, max_steps=100,
                    description="maze with one-way gates, random starts, reward-free")


class SlipperyGrid(_World):
    """10×10 grid split by a wall with two one-way gates; 20 % random actions, random starts, reward-free."""

    SPEC = GridSpec(SLIPPERY_GRID, random_start=True, random_action_prob=0.2, max_steps=100,
                    description="10x10, 20% random actions, one-way gates, random starts, reward-free")


class OneWayRooms(_World):
    """Four 5x5 rooms joined in a cycle by one-way doors (going back means going all the way round), random starts, reward-free."""

    SPEC = GridSpec(ONE_WAY_ROOMS, random_start=True, max_steps=100,
                    description="four rooms in a one-way cycle of doors, random starts, reward-free")


class CorridorMaze(_World):
    """15×15 perfect maze of dead-end corridors (Euclidean distance misleads), random starts, reward-free."""

    SPEC = GridSpec(CORRIDOR_MAZE, random_start=True, max_steps=200,
                    description="15x15 maze of dead-end corridors, random starts, reward-free")


WORLDS: dict[str, type[GridWorld]] = {
    f"{cls.__name__}-v0": cls
    for cls in (
        EmptyGridWorld, KeyDoorGridWorld, KeyDoor0, KeyDoor, NineRooms0, NineRooms1, NineRooms2, NineRooms3,
        NineRoomsImbalanced, NineRoomsGeometric, FourRooms, KeyDoorTreasure1, KeyDoorTreasure2, GridWorld40,
        CliffWalking, OneWayMaze, SlipperyGrid, CorridorMaze, OneWayRooms,
    )
}
