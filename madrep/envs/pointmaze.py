"""Point mazes (gymnasium-robotics ``PointMaze_*``, custom ``maze_map``) and their cell-level MAD.

A maze map is a list of rows of 0 (free; also ``"r"``, ``"g"``, ``"c"``) and 1 (wall) cells, as in
gymnasium-robotics. Cell (row i, column j) has its centre at
x = (j + 0.5) s - W s / 2, y = H s / 2 - (i + 0.5) s (s = ``maze_size_scaling``, W x H the map),
gymnasium-robotics' own convention. The truth is the cell-level BFS distance between the cells of
two observations over the 4-connected free cells (the protocol of Steccanella et al. 2025: evaluate
at every pair of free-cell centres, and also at dataset observations). No torch and no MuJoCo here.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from madrep.errors import BadInput

from .worlds import CORRIDOR_MAZE

# gymnasium-robotics' maps (copied so that no MuJoCo import is needed to score); 1 wall, 0 free
MEDIUM_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1],
    [1, 0, 0, 1, 1, 0, 0, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 0, 0, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 0, 0, 1, 0, 1],
    [1, 0, 0, 0, 1, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1],
]
LARGE_MAZE = [
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
    [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 0, 1, 1, 0, 1, 0, 1, 0, 1, 0, 1],
    [1, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 0, 1, 1, 1, 1, 0, 1, 1, 1, 0, 1],
    [1, 0, 0, 1, 0, 1, 0, 0, 0, 0, 0, 1],
    [1, 1, 0, 1, 0, 1, 0, 1, 0, 1, 1, 1],
    [1, 0, 0, 1, 0, 0, 0, 1, 0, 0, 0, 1],
    [1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1],
]
U_MAZE = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 0, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
# a maze of dead-end corridors: madrep's CorridorMaze layout (15 x 15 interior, one-cell corridors)
DEAD_END_MAZE = list(CORRIDOR_MAZE)
# a small maze of dead ends (tests, quick checks)
SMALL_DEAD_END_MAZE = [
    "#######",
    "#.#...#",
    "#.#.#.#",
    "#...#.#",
    "###.#.#",
    "#.....#",
    "#######",
]

BALL_RADIUS = 0.1  # gymnasium-robotics' point: a sphere of radius 0.1 (point.xml, particle_geom), in cells of 1
MAZES: dict[str, Any] = {"medium": MEDIUM_MAZE, "large": LARGE_MAZE, "umaze": U_MAZE, "dead-ends": DEAD_END_MAZE,
                         "small-dead-ends": SMALL_DEAD_END_MAZE}
GYMNASIUM_IDS = {"PointMaze_Medium": "medium", "PointMaze_Large": "large", "PointMaze_UMaze": "umaze"}


def wall_array(maze_map: Sequence[Sequence[Any]] | Sequence[str]) -> np.ndarray:
    """Boolean (H, W) wall mask of a maze map (rows of 0/1/'r'/'g'/'c', or strings of '#' and '.')."""
    rows = [list(r) for r in maze_map]
    if not rows or len({len(r) for r in rows}) != 1:
        raise BadInput("maze_map: must be a non-empty list of rows of equal length")
    def is_wall(c: Any) -> bool:
        if c in (1, "1", "#"):
            return True
        if c in (0, "0", ".", "r", "g", "c", "R", "G", "C", "S", " "):
            return False
        raise BadInput(f"maze_map: unknown cell {c!r} (use 1/'#' for walls, 0/'.'/'r'/'g'/'c' for free cells)")
    return np.array([[is_wall(c) for c in r] for r in rows], dtype=bool)


def as_maze_map(maze: Any) -> list[list[int]]:
    """A maze map of 0/1 from a name in ``MAZES``, a gymnasium id (``PointMaze_Medium-v3``) or a map."""
    if isinstance(maze, str):
        name = maze.split("-v")[0]
        name = GYMNASIUM_IDS.get(name.replace("_Diverse_GR", "").replace("_Diverse_G", "").replace("Dense", ""), name)
        if name not in MAZES:
            raise BadInput(f"unknown maze {maze!r}; known: {', '.join(list(MAZES) + list(GYMNASIUM_IDS))} or a maze_map list")
        maze = MAZES[name]
    return wall_array(maze).astype(int).tolist()


@dataclass
class CellMaze:
    """Free cells of a point maze, their centres and exact cell-level MAD (4-connected BFS).

    ``observations`` are the free-cell centres (x, y), ``distances[a, b]`` the BFS distance in cells
    from cell a to cell b: the ``StateGraph`` interface that ``madrep eval mad`` and the trainer's
    evaluator read (``observations``, ``distances``, ``n_states``).
    """

    wall: np.ndarray  # (H, W) bool
    scale: float
    cells: np.ndarray  # (S, 2) int (row, col) of every free cell
    observations: np.ndarray  # (S, 2) float32 cell centres
    distances: np.ndarray  # (S, S) float64 BFS distance in cells
    cell_index: np.ndarray  # (H * W,) row of each cell in ``cells``, -1 for walls
    # cell (i, j) has its centre at (x0 + j * sx, y0 + i * sy); None: gymnasium-robotics' convention
    # (x0 = s/2 - W s/2, sx = s, y0 = H s/2 - s/2, sy = -s). OGBench: x0 = y0 = -4, sx = sy = 4 (madrep.envs.ogbench_maze)
    frame: tuple[float, float, float, float] | None = None
    ball: float = BALL_RADIUS  # radius of the moving ball in world units (OGBench's: madrep.envs.ogbench_maze.BALL)

    def axes(self) -> tuple[float, float, float, float]:
        """(x0, sx, y0, sy): cell (i, j) has its centre at (x0 + j sx, y0 + i sy)."""
        if self.frame is not None:
            return self.frame
        h, w = self.wall.shape
        s = self.scale
        return (0.5 * s - w * s / 2, s, h * s / 2 - 0.5 * s, -s)

    @property
    def n_states(self) -> int:
        return len(self.cells)

    def centre(self, rowcol: np.ndarray) -> np.ndarray:
        """(x, y) of cell centres (..., 2) given (row, col) (gymnasium-robotics ``cell_rowcol_to_xy``, OGBench ``ij_to_xy``)."""
        x0, sx, y0, sy = self.axes()
        rc = np.asarray(rowcol, dtype=np.float64)
        return np.stack([x0 + rc[..., 1] * sx, y0 + rc[..., 0] * sy], -1)

    def cell_of(self, xy: np.ndarray) -> np.ndarray:
        """Row of ``cells`` of the cell containing each (x, y) (..., >=2): -1 in walls or outside."""
        xy = np.asarray(xy, dtype=np.float64)[..., :2]
        h, w = self.wall.shape
        x0, sx, y0, sy = self.axes()
        col = np.floor((xy[..., 0] - x0) / sx + 0.5).astype(np.int64)
        row = np.floor((xy[..., 1] - y0) / sy + 0.5).astype(np.int64)
        ok = (0 <= row) & (row < h) & (0 <= col) & (col < w)
        return np.where(ok, self.cell_index[np.where(ok, row * w + col, 0)], -1)

    def geodesic(self) -> np.ndarray | None:
        """(S, S) :func:`free_space_geodesic` between the cell centres for this maze's ball (``ball / scale`` cells),
        in cells, computed once; None where the ball is half a cell or wider (``maze_size_scaling`` below 0.2 in
        gymnasium-robotics' mazes), which leaves it no room to move."""
        if self.ball / self.scale >= 0.5:
            return None
        if getattr(self, "_geodesic", None) is None:
            self._geodesic = free_space_geodesic(self, self.ball / self.scale)
        return self._geodesic

    def mad(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        """Cell-level MAD from each src observation to each dst (broadcast); inf where either is in a wall."""
        a, b = self.cell_of(src), self.cell_of(dst)
        ok = (a >= 0) & (b >= 0)
        return np.where(ok, self.distances[np.maximum(a, 0), np.maximum(b, 0)], np.inf)


def cell_maze(maze: Any, scale: float = 1.0, frame: tuple[float, float, float, float] | None = None,
              ball: float = BALL_RADIUS) -> CellMaze:
    """Cell-level ground truth of a point maze: BFS over 4-connected free cells (exact, symmetric).

    ``frame`` = (x0, sx, y0, sy) places cell (i, j)'s centre at (x0 + j sx, y0 + i sy); None is
    gymnasium-robotics' convention with cell size ``scale``. ``ball``: the moving ball's radius in world units
    (for :meth:`CellMaze.geodesic`)."""
    wall = wall_array(as_maze_map(maze))
    h, w = wall.shape
    free = np.argwhere(~wall)
    index = np.full(h * w, -1, dtype=np.int64)
    index[free[:, 0] * w + free[:, 1]] = np.arange(len(free))
    src, dst = [], []
    for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        r, c = free[:, 0] + dr, free[:, 1] + dc
        ok = (0 <= r) & (r < h) & (0 <= c) & (c < w)
        nb = np.where(ok, index[np.where(ok, r * w + c, 0)], -1)
        keep = nb >= 0
        src.append(np.nonzero(keep)[0])
        dst.append(nb[keep])
    s, d = np.concatenate(src), np.concatenate(dst)
    adj = csr_matrix((np.ones(len(s)), (s, d)), shape=(len(free), len(free)))
    dist = shortest_path(adj, method="D", directed=True, unweighted=True)
    out = CellMaze(wall=wall, scale=float(scale), cells=free, observations=np.zeros((len(free), 2), np.float32), distances=dist, cell_index=index, frame=frame, ball=float(ball))
    out.observations = out.centre(free).astype(np.float32)
    return out


def bfs_next_cell(maze: CellMaze) -> np.ndarray:
    """``nxt[a, b]``: the neighbouring free cell to move to from cell a on a shortest route to b (a if a == b)."""
    n = maze.n_states
    h, w = maze.wall.shape
    nbrs = np.full((n, 4), -1, dtype=np.int64)
    for k, (dr, dc) in enumerate(((1, 0), (-1, 0), (0, 1), (0, -1))):
        r, c = maze.cells[:, 0] + dr, maze.cells[:, 1] + dc
        ok = (0 <= r) & (r < h) & (0 <= c) & (c < w)
        nbrs[:, k] = np.where(ok, maze.cell_index[np.where(ok, r * w + c, 0)], -1)
    d = maze.distances
    # for each (a, b): the neighbour n of a with d[n, b] == d[a, b] - 1
    cand = np.where(nbrs[:, :, None] >= 0, d[np.maximum(nbrs, 0)], np.inf)  # (n, 4, n)
    best = np.argmin(cand, axis=1)
    nxt = nbrs[np.arange(n)[:, None], best]
    nxt[np.arange(n), np.arange(n)] = np.arange(n)
    return nxt


LATTICE_MOVES = 3  # free_space_geodesic: moves (a, b) with |a|, |b| <= this on the lattice (32 headings, under 1 % long)


def free_space_geodesic(maze: Any, radius: float = BALL_RADIUS, resolution: int = 15) -> np.ndarray:
    """(S, S) length, in cells, of the shortest collision-free path of a ball of ``radius`` cells between every two
    free-cell centres of ``maze`` (anything :func:`cell_maze` takes; rows ordered like its ``cells``): the MAD of a
    point that moves at one top speed in every direction, which cuts the corners that cell BFS counts in full
    (:meth:`CellMaze.geodesic`). Gymnasium-robotics' point clips each velocity coordinate on its own, so its top
    speed along a diagonal is sqrt(2) larger still; this isotropic geodesic is the milder idealisation.

    Shortest paths on a lattice of ``resolution`` points per cell side (odd, so that centres are lattice points)
    whose points lie at least ``radius`` from every wall cell, joined by straight moves (a, b), |a|, |b| <=
    ``LATTICE_MOVES``, whose segment stays clear (checked at 7 interior points). Measured against cell BFS at the
    cell centres (``madrep eval mad``'s ``geodesic_*``; the views results page): ratio CV 0.125 on PointMaze_Medium,
    0.104 on PointMaze_Large; 15 and 25 points per cell agree to 0.002.
    """
    if resolution < 1 or resolution % 2 == 0:
        raise BadInput(f"resolution: must be an odd number of lattice points per cell, got {resolution}")
    if not 0.0 <= radius < 0.5:
        raise BadInput(f"radius: must be in [0, 0.5) cells, got {radius}")
    cells = maze if isinstance(maze, CellMaze) else cell_maze(maze)
    wall, n = cells.wall, int(resolution)
    h, w = wall.shape

    def clear(r: np.ndarray, c: np.ndarray) -> np.ndarray:  # points (cell units, centres at integers) clear of walls
        ok = (r >= -0.5) & (r <= h - 0.5) & (c >= -0.5) & (c <= w - 0.5)
        r0, c0 = np.floor(r + 0.5).astype(np.int64), np.floor(c + 0.5).astype(np.int64)  # the cell each point is in
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                ri, ci = r0 + dr, c0 + dc
                inside = (ri >= 0) & (ri < h) & (ci >= 0) & (ci < w)
                blocked = np.where(inside, wall[np.clip(ri, 0, h - 1), np.clip(ci, 0, w - 1)], True)
                gap = np.hypot(np.maximum(np.abs(r - ri) - 0.5, 0.0), np.maximum(np.abs(c - ci) - 0.5, 0.0))
                ok &= ~(blocked & (gap <= radius))
        return ok

    at = lambda k: (k + 0.5) / n - 0.5  # noqa: E731  lattice index -> cell units
    rows, cols = np.meshgrid(np.arange(h * n), np.arange(w * n), indexing="ij")
    free = clear(at(rows), at(cols))
    index = np.full(free.shape, -1, np.int64)
    index[free] = np.arange(int(free.sum()))
    pts = np.argwhere(free)
    src, dst, length = [], [], []
    span = range(-LATTICE_MOVES, LATTICE_MOVES + 1)
    for a, b in ((a, b) for a in span for b in span if (a, b) != (0, 0) and np.gcd(abs(a), abs(b)) == 1):
        r2, c2 = pts[:, 0] + a, pts[:, 1] + b
        ok = (r2 >= 0) & (r2 < h * n) & (c2 >= 0) & (c2 < w * n)
        ok[ok] = free[r2[ok], c2[ok]]
        for t in np.linspace(0.0, 1.0, 9)[1:-1]:
            ok &= clear(at(pts[:, 0] + t * a), at(pts[:, 1] + t * b))
        src.append(index[pts[ok, 0], pts[ok, 1]])
        dst.append(index[r2[ok], c2[ok]])
        length.append(np.full(int(ok.sum()), np.hypot(a, b) / n))
    graph = csr_matrix((np.concatenate(length), (np.concatenate(src), np.concatenate(dst))), shape=(len(pts), len(pts)))
    centre = index[cells.cells[:, 0] * n + n // 2, cells.cells[:, 1] * n + n // 2]
    if (centre < 0).any():
        raise BadInput(f"radius: {radius} leaves a free cell's centre inside a wall's margin")
    return shortest_path(graph, method="D", directed=False, indices=centre)[:, centre]
