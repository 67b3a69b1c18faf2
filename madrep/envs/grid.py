"""Grid worlds of the thesis, defined by an ASCII layout.

Layout characters::

    #  wall                 .  floor                S  start            G  goal
    K  key (collected)      D  door (a wall until the items before it are collected)
    T  treasure (collected) C  cliff (stepping in sends the agent back to S, reward -100)
    > < ^ v  one-way cell: entered and left only by moving in the arrow's direction

Coordinates are (x, y) = (column, row) of the layout, so a layout with an outer wall has its
interior at 1..W, 1..H as in the thesis (start (1, 1)). The state is (x, y, inventory) where
inventory counts the items (K, D, T, in the order given) collected so far; the observation is
(x, y) or (x, y, inventory) when the world has items, as float32.

Actions: 0 up (y-1), 1 down (y+1), 2 left (x-1), 3 right (x+1).

The dynamics live in one vectorised function, :meth:`GridWorld.transition`, used by ``step`` and
by the exact state graph (``madrep.envs.mad``), so the ground truth is the environment itself.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from gymnasium import spaces

MOVES = np.array([[0, -1], [0, 1], [-1, 0], [1, 0]], dtype=np.int64)  # up, down, left, right
ACTION_NAMES = ("up", "down", "left", "right")
ARROWS = {"^": 0, "v": 1, "<": 2, ">": 3}


@dataclass(frozen=True)
class GridSpec:
    """Static description of a grid world (see the module docstring for the layout)."""

    layout: tuple[str, ...]
    items: tuple[tuple[int, int], ...] = ()  # positions of K/D/T in collection order
    start: tuple[int, int] | None = None  # None: uniform over free floor cells
    goal: tuple[int, int] | None = None  # terminal when reached with every item collected
    max_steps: int = 200
    random_action_prob: float = 0.0  # with this probability the action is replaced by a uniform one
    stay_prob: float = 0.0  # with this probability the agent stays where it is
    goal_reward: float = 1.0
    step_reward: float = 0.0
    cliff_reward: float = -100.0
    normalize: bool = False  # observations scaled to [0, 1]
    extra: dict[str, Any] = field(default_factory=dict, compare=False)


def parse_layout(layout: Sequence[str]) -> dict[str, Any]:
    """Find walls, special cells and arrow cells in an ASCII layout."""
    rows = [r for r in layout]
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


class GridWorld(gym.Env):
    """A (possibly stochastic, possibly asymmetric) grid world with optional items and goal."""

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 10}

    def __init__(
        self,
        spec: GridSpec,
        *,
        random_start: bool | None = None,
        goal: tuple[int, int] | None | str = "default",
        max_steps: int | None = None,
        jitter: float = 0.0,
        render_mode: str | None = None,
    ) -> None:
        self.grid_spec = spec
        info = parse_layout(spec.layout)
        self.height, self.width = info["shape"]
        self.wall = info["wall"]
        self.cliff = info["cliff"]
        self.arrow = info["arrow"]
        self.items = np.array(spec.items, dtype=np.int64).reshape(-1, 2)
        self.item_kinds = np.array([info["grid"][y, x] for x, y in spec.items], dtype="<U1")
        self.n_items = len(spec.items)
        self.start = spec.start if spec.start is not None else (info["found"]["S"][0] if info["found"]["S"] else None)
        self.random_start = (spec.start is None) if random_start is None else bool(random_start)
        self.goal = spec.goal if goal == "default" else goal
        self.max_steps = int(max_steps if max_steps is not None else spec.max_steps)
        self.jitter = float(jitter)
        if not 0.0 <= self.jitter < 0.5:
            raise ValueError("jitter must be in [0, 0.5)")
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(4)
        self.obs_dim = 2 + (1 if self.n_items else 0)
        high = np.array([self.width - 1, self.height - 1] + ([self.n_items] if self.n_items else []), dtype=np.float32)
        if spec.normalize:
            high = np.ones_like(high)
        low = np.zeros_like(high)
        if self.jitter:
            low[:2] -= self.jitter * (1.0 if not spec.normalize else 1.0 / max(self.width - 1, 1))
            high[:2] += self.jitter * (1.0 if not spec.normalize else 1.0 / max(self.height - 1, 1))
        self.observation_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self._state = np.zeros(3, dtype=np.int64)
        self._t = 0

    # ------------------------------------------------------------------ states
    def free_cells(self) -> np.ndarray:
        """(x, y) of every cell an agent can stand on with no item collected, shape (M, 2)."""
        blocked = self.wall | self._door_mask(0)
        ys, xs = np.nonzero(~blocked)
        return np.stack([xs, ys], axis=1)

    def _door_mask(self, inventory: int) -> np.ndarray:
        """Cells that are walls for an agent holding ``inventory`` items (closed doors, locked goal)."""
        mask = np.zeros_like(self.wall)
        for i, ((x, y), kind) in enumerate(zip(self.items, self.item_kinds)):
            if kind == "D" and inventory < i:
                mask[y, x] = True
        return mask

    def start_states(self) -> np.ndarray:
        """States an episode can start in, shape (M, 3)."""
        if self.random_start:
            cells = self.free_cells()
            cells = cells[~self.cliff[cells[:, 1], cells[:, 0]]]
            if self.goal is not None:
                cells = cells[~((cells[:, 0] == self.goal[0]) & (cells[:, 1] == self.goal[1]))]
        else:
            cells = np.array([self.start], dtype=np.int64)
        return np.concatenate([cells, np.zeros((len(cells), 1), dtype=np.int64)], axis=1)

    def is_terminal(self, states: np.ndarray) -> np.ndarray:
        """Whether each state (…, 3) ends the episode."""
        states = np.asarray(states)
        if self.goal is None:
            return np.zeros(states.shape[:-1], dtype=bool)
        return (states[..., 0] == self.goal[0]) & (states[..., 1] == self.goal[1]) & (states[..., 2] >= self.n_items)

    # ------------------------------------------------------------------ dynamics
    def move(self, states: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic effect of moving each state (…, 3) in ``directions`` (…): next states, rewards.

        Walls, closed doors, one-way cells, item pick-up, cliffs and the goal are all handled
        here, vectorised over any batch shape.
        """
        states = np.asarray(states, dtype=np.int64)
        directions = np.asarray(directions, dtype=np.int64)
        x, y, inv = states[..., 0], states[..., 1], states[..., 2]
        nx = np.clip(x + MOVES[directions, 0], 0, self.width - 1)
        ny = np.clip(y + MOVES[directions, 1], 0, self.height - 1)
        blocked = self.wall[ny, nx].copy()
        for i, ((ix, iy), kind) in enumerate(zip(self.items, self.item_kinds)):
            if kind == "D":
                blocked |= (nx == ix) & (ny == iy) & (inv < i)
        src_arrow, dst_arrow = self.arrow[y, x], self.arrow[ny, nx]
        blocked |= (src_arrow >= 0) & (src_arrow != directions)
        blocked |= (dst_arrow >= 0) & (dst_arrow != directions)
        nx = np.where(blocked, x, nx)
        ny = np.where(blocked, y, ny)
        ninv = inv.copy()
        for i, (ix, iy) in enumerate(self.items):
            ninv = np.where((ninv == i) & (nx == ix) & (ny == iy), i + 1, ninv)
        reward = np.full(nx.shape, self.grid_spec.step_reward, dtype=np.float64)
        fell = self.cliff[ny, nx]
        if fell.any():
            sx, sy = self.start
            nx, ny = np.where(fell, sx, nx), np.where(fell, sy, ny)
            reward = np.where(fell, self.grid_spec.cliff_reward, reward)
        nxt = np.stack([nx, ny, ninv], axis=-1)
        if self.goal is not None:
            reward = np.where(self.is_terminal(nxt), self.grid_spec.goal_reward, reward)
        return nxt, reward

    def outcomes(self, action: int) -> list[tuple[float, int | None]]:
        """Distribution over executed moves for ``action``: (probability, direction or None to stay)."""
        p_rand, p_stay = self.grid_spec.random_action_prob, self.grid_spec.stay_prob
        out: dict[int | None, float] = {}
        p_act = (1.0 - p_stay)
        for d in range(4):
            p = p_act * ((1.0 - p_rand) * (d == action) + p_rand / 4.0)
            if p > 0:
                out[d] = out.get(d, 0.0) + p
        if p_stay > 0:
            out[None] = p_stay
        return [(p, d) for d, p in out.items()]

    # ------------------------------------------------------------------ observations
    def observe(self, states: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Observation of each state (…, 3) as float32 (…, obs_dim); jittered when ``rng`` is given."""
        states = np.asarray(states)
        obs = states[..., : self.obs_dim].astype(np.float32)
        if self.jitter and rng is not None:
            obs[..., :2] += rng.uniform(-self.jitter, self.jitter, size=obs[..., :2].shape).astype(np.float32)
        if self.grid_spec.normalize:
            scale = np.array([max(self.width - 1, 1), max(self.height - 1, 1)] + ([max(self.n_items, 1)] if self.n_items else []), dtype=np.float32)
            obs = obs / scale
        return obs

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "start" in options:
            s = tuple(options["start"])
            self._state = np.array(list(s) + [0] * (3 - len(s)), dtype=np.int64)
        else:
            starts = self.start_states()
            self._state = starts[self.np_random.integers(len(starts))].copy()
        self._t = 0
        return self.observe(self._state, self.np_random), self._info()

    def step(self, action):
        action = int(action)
        if not self.action_space.contains(action):
            raise ValueError(f"invalid action {action!r}")
        u = self.np_random.random()
        p_rand, p_stay = self.grid_spec.random_action_prob, self.grid_spec.stay_prob
        if u < p_stay:
            nxt, reward = self._state.copy(), self.grid_spec.step_reward
        else:
            d = action if self.np_random.random() >= p_rand else int(self.np_random.integers(4))
            nxt, reward = self.move(self._state, np.int64(d))
        self._state = np.asarray(nxt, dtype=np.int64)
        self._t += 1
        terminated = bool(self.is_terminal(self._state))
        truncated = (not terminated) and self._t >= self.max_steps
        return self.observe(self._state, self.np_random), float(reward), terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        return {"state": self._state.copy()}

    @property
    def state(self) -> np.ndarray:
        return self._state.copy()

    def render(self):
        if self.render_mode == "ansi":
            g = np.where(self.wall, "#", ".").astype("<U1")
            x, y = self._state[:2]
            g[y, x] = "A"
            return "\n".join("".join(r) for r in g)
        if self.render_mode == "rgb_array":
            return render_rgb(self, self._state)
        return None


def render_rgb(env: GridWorld, state: np.ndarray, cell: int = 8) -> np.ndarray:
    """An RGB picture of the grid with the agent, items and goal."""
    img = np.full((env.height, env.width, 3), 255, dtype=np.uint8)
    img[env.wall] = (40, 40, 40)
    img[env.cliff] = (150, 60, 60)
    for i, ((x, y), kind) in enumerate(zip(env.items, env.item_kinds)):
        if state[2] <= i:
            img[y, x] = {"K": (230, 200, 0), "D": (0, 160, 0), "T": (200, 120, 0)}.get(kind, (0, 0, 200))
    if env.goal is not None:
        img[env.goal[1], env.goal[0]] = (0, 90, 230)
    img[state[1], state[0]] = (220, 30, 30)
    return np.kron(img, np.ones((cell, cell, 1), dtype=np.uint8))
