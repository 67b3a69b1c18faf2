"""Grid worlds of the thesis, defined by an ASCII layout.

Layout characters::

    #  wall                 .  floor                S  start            G  goal
    K  key (collected)      D  door (a wall until the items before it are collected)
    T  treasure (collected) C  cliff (stepping in sends the agent back to S, reward -100)
    > < ^ v  one-way cell: entered and left only by moving in the arrow's direction

Coordinates are (x, y) = (column, row) of the layout, so a layout with an outer wall has its
interior at 1..W, 1..H as in the thesis (start (1, 1)). The state is (x, y, inventory) where
inventory counts the items (K, D, T in the order of ``GridSpec.items``) collected so far; the
vector observation is (x, y) or (x, y, inventory) when the world has items, as float32. A ``D`` on
the goal cell with ``GridSpec.locked_goal`` is not an item: it is a wall until every item is held,
and opening it ends the episode (KeyDoor, KeyDoorGridWorld: observation (x, y, has_key)).

Image observations (``obs_mode="image"``) are uint8 arrays (3, H, W) over the whole layout:
channel 0 walls (and closed doors, cliffs), channel 1 the agent, channel 2 the items not yet
collected, each 0 or 255 (the goal is not drawn: goal-conditioned users get its image in
``info["goal"]``).

Actions: 0 up (y-1), 1 down (y+1), 2 left (x-1), 3 right (x+1).

The dynamics live in one vectorised function, :meth:`GridWorld.move`, used by ``step``, by the
batched random walks and by the exact state graph (``madrep.envs.mad``), so the ground truth is the
environment itself.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from madrep.errors import BadInput

from .layout import GridSpec, parse_layout, room_map

MOVES = np.array([[0, -1], [0, 1], [-1, 0], [1, 0]], dtype=np.int64)  # up, down, left, right
ACTION_NAMES = ("up", "down", "left", "right")
OBS_MODES = ("vector", "image")
N_IMAGE_CHANNELS = 3


class GridWorld(gym.Env):
    """A (possibly stochastic, possibly asymmetric) grid world with optional items and goal.

    Keyword arguments: ``random_start`` (uniform start over free cells), ``max_steps``, ``goal``
    ((x, y), or None for a reward-free world without termination), ``jitter`` (uniform noise in
    [-j, j] on the x, y observation so no observation repeats), ``obs_mode`` ("vector" | "image").
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 10}

    def __init__(
        self,
        spec: GridSpec,
        *,
        random_start: bool | None = None,
        goal: tuple[int, int] | None | str = "default",
        max_steps: int | None = None,
        jitter: float = 0.0,
        obs_mode: str = "vector",
        render_mode: str | None = None,
    ) -> None:
        self.grid_spec = spec
        _check_kwargs(random_start=random_start, max_steps=max_steps, jitter=jitter, obs_mode=obs_mode)
        info = parse_layout(spec.layout)
        self.height, self.width = info["shape"]
        self.wall = info["wall"]
        self.cliff = info["cliff"]
        self.arrow = info["arrow"]
        found = info["found"]
        self.items = np.array(spec.items, dtype=np.int64).reshape(-1, 2)
        self.item_kinds = np.array([info["grid"][y, x] for x, y in spec.items], dtype="<U1")
        self.n_items = len(spec.items)
        self.is_door = self.item_kinds == "D"
        self.start = spec.start if spec.start is not None else (found["S"][0] if found["S"] else None)
        self.random_start = (spec.random_start or self.start is None) if random_start is None else bool(random_start)
        if self.start is None and not self.random_start:
            raise BadInput("random_start=False needs a start cell (S) in the layout")
        default_goal = spec.goal
        if default_goal is None and found["G"]:
            default_goal = found["G"][0]
        if spec.locked_goal:
            gx, gy = default_goal
            self._locked = np.zeros_like(self.wall)
            self._locked[gy, gx] = True
        else:
            self._locked = None
        self.sample_goal = bool(spec.sample_goal) and goal == "default"
        if goal == "default":
            self._fixed_goal = None if spec.sample_goal else default_goal
        elif goal is None:
            self._fixed_goal = None
        else:
            self._fixed_goal = self._check_cell(goal, "goal")
        self.goal: tuple[int, int] | None = self._fixed_goal
        self.max_steps = int(max_steps if max_steps is not None else spec.max_steps)
        if self.max_steps < 1:
            raise BadInput(f"max_steps must be >= 1, got {max_steps}")
        self.jitter = float(jitter)
        if not 0.0 <= self.jitter < 0.5:
            raise BadInput(f"jitter must be in [0, 0.5), got {jitter}")
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self.action_space = spaces.Discrete(4)
        self.obs_dim = 2 + (1 if self.n_items else 0)
        cells = self.free_cells()
        self._lo = cells.min(axis=0)
        self._span = np.maximum(cells.max(axis=0) - self._lo, 1)
        self._rooms = room_map(~(self.wall | self.cliff)) if spec.regions == "rooms" else None
        if obs_mode == "image":
            self.observation_space = spaces.Box(0, 255, shape=(N_IMAGE_CHANNELS, self.height, self.width), dtype=np.uint8)
        else:
            self.observation_space = self._vector_space()
        self._state = np.zeros(3, dtype=np.int64)
        self._t = 0

    def _vector_space(self) -> spaces.Box:
        j = self.jitter
        if self.grid_spec.normalize:
            low, high = 0.0 - j / self._span, 1.0 + j / self._span
        else:
            low, high = np.zeros(2) - j + 0.0, np.array([self.width - 1, self.height - 1]) + j
        if self.n_items:
            low, high = np.append(low, 0.0), np.append(high, self.n_items)
        return spaces.Box(low=low.astype(np.float32), high=high.astype(np.float32), dtype=np.float32)

    def _check_cell(self, cell, name: str) -> tuple[int, int]:
        try:
            x, y = (int(v) for v in cell)
        except (TypeError, ValueError):
            raise BadInput(f"{name} must be an (x, y) pair, got {cell!r}") from None
        if not (0 <= x < self.width and 0 <= y < self.height) or self.wall[y, x]:
            raise BadInput(f"{name} {(x, y)} is not a free cell of this {self.width}x{self.height} layout")
        return x, y

    # ------------------------------------------------------------------ states
    def free_cells(self) -> np.ndarray:
        """(x, y) of every cell an agent can stand on with no item collected, shape (M, 2)."""
        blocked = self.wall | self.cliff | self._door_mask(0)
        if self._locked is not None:
            blocked = blocked | self._locked
        ys, xs = np.nonzero(~blocked)
        return np.stack([xs, ys], axis=1).astype(np.int64)

    def _door_mask(self, inventory: int) -> np.ndarray:
        """Cells that are walls for an agent holding ``inventory`` items (closed doors)."""
        mask = np.zeros_like(self.wall)
        for i in np.nonzero(self.is_door)[0]:
            if inventory < i:
                x, y = self.items[i]
                mask[y, x] = True
        return mask

    def start_states(self) -> np.ndarray:
        """States an episode can start in, shape (M, 3)."""
        if self.random_start:
            cells = self.free_cells()
            if self.goal is not None:
                cells = cells[~((cells[:, 0] == self.goal[0]) & (cells[:, 1] == self.goal[1]))]
            if self.n_items:
                on_item = (cells[:, None, :] == self.items[None]).all(-1).any(-1)
                cells = cells[~on_item]
        else:
            cells = np.array([self.start], dtype=np.int64)
        return np.concatenate([cells, np.zeros((len(cells), 1), dtype=np.int64)], axis=1)

    def is_terminal(self, states: np.ndarray) -> np.ndarray:
        """Whether each state (…, 3) ends the episode."""
        states = np.asarray(states)
        if self.goal is None:
            return np.zeros(states.shape[:-1], dtype=bool)
        return (states[..., 0] == self.goal[0]) & (states[..., 1] == self.goal[1]) & (states[..., 2] >= self.n_items)

    def encode(self, states: np.ndarray) -> np.ndarray:
        """Integer id x + W * (y + H * inventory) of each state (…, 3)."""
        states = np.asarray(states, dtype=np.int64)
        return states[..., 0] + self.width * (states[..., 1] + self.height * states[..., 2])

    def decode(self, codes: np.ndarray) -> np.ndarray:
        """Inverse of :meth:`encode`: states (…, 3)."""
        codes = np.asarray(codes, dtype=np.int64)
        x, rest = codes % self.width, codes // self.width
        return np.stack([x, rest % self.height, rest // self.height], axis=-1)

    @property
    def n_codes(self) -> int:
        """Size of the integer state-id space (ids are in [0, n_codes))."""
        return self.width * self.height * (self.n_items + 1)

    # ------------------------------------------------------------------ dynamics
    def move(self, states: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic effect of moving each state (…, 3) in ``directions`` (…): next states, rewards.

        Walls, closed doors, the locked goal, one-way cells, item pick-up, cliffs and the goal are
        all handled here, vectorised over any batch shape.
        """
        states = np.asarray(states, dtype=np.int64)
        directions = np.asarray(directions, dtype=np.int64)
        x, y, inv = states[..., 0], states[..., 1], states[..., 2]
        nx = np.clip(x + MOVES[directions, 0], 0, self.width - 1)
        ny = np.clip(y + MOVES[directions, 1], 0, self.height - 1)
        blocked = self.wall[ny, nx].copy()
        for i in np.nonzero(self.is_door)[0]:
            ix, iy = self.items[i]
            blocked |= (nx == ix) & (ny == iy) & (inv < i)
        if self._locked is not None:
            blocked |= self._locked[ny, nx] & (inv < self.n_items)
        src_arrow, dst_arrow = self.arrow[y, x], self.arrow[ny, nx]
        blocked |= (src_arrow >= 0) & (src_arrow != directions)
        blocked |= (dst_arrow >= 0) & (dst_arrow != directions)
        nx = np.where(blocked, x, nx)
        ny = np.where(blocked, y, ny)
        ninv = inv.copy()
        for i, (ix, iy) in enumerate(self.items):
            ninv = np.where((ninv == i) & (nx == ix) & (ny == iy), i + 1, ninv)
        spec = self.grid_spec
        reward = np.where(ninv > inv, spec.item_reward, spec.step_reward).astype(np.float64)
        fell = self.cliff[ny, nx]
        if fell.any():
            sx, sy = self.start
            nx, ny = np.where(fell, sx, nx), np.where(fell, sy, ny)
            reward = np.where(fell, spec.cliff_reward, reward)
        nxt = np.stack([nx, ny, ninv], axis=-1)
        if self.goal is not None:
            reward = np.where(self.is_terminal(nxt), spec.goal_reward, reward)
        return nxt, reward

    # ------------------------------------------------------------------ observations
    def vector_of(self, states: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Vector observation of each state (…, 3) as float32 (…, obs_dim); jittered when ``rng`` is given."""
        states = np.asarray(states)
        obs = states[..., : self.obs_dim].astype(np.float32)
        if self.jitter and rng is not None:
            obs[..., :2] += rng.uniform(-self.jitter, self.jitter, size=obs[..., :2].shape).astype(np.float32)
        if self.grid_spec.normalize:
            obs[..., :2] = (obs[..., :2] - self._lo.astype(np.float32)) / self._span.astype(np.float32)
        return obs

    def image_of(self, states: np.ndarray) -> np.ndarray:
        """Image observation of each state (…, 3): uint8 (…, 3, H, W) (walls, agent, items left)."""
        states = np.asarray(states, dtype=np.int64)
        batch = states.shape[:-1]
        flat = states.reshape(-1, 3)
        n = len(flat)
        img = np.zeros((n, N_IMAGE_CHANNELS, self.height, self.width), dtype=np.uint8)
        img[:, 0] = ((self.wall | self.cliff) * 255).astype(np.uint8)
        rows = np.arange(n)
        for i, (ix, iy) in enumerate(self.items):
            left = flat[:, 2] <= i
            img[rows[left], 2, iy, ix] = 255
            if self.is_door[i]:
                img[rows[left], 0, iy, ix] = 255
        if self._locked is not None:
            gx, gy = np.argwhere(self._locked)[0][::-1]
            img[rows[flat[:, 2] < self.n_items], 0, gy, gx] = 255
        img[rows, 1, flat[:, 1], flat[:, 0]] = 255
        return img.reshape(batch + img.shape[1:])

    def observe(self, states: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """Observation of each state (…, 3) in this env's ``obs_mode`` (jitter applies to vectors only)."""
        if self.obs_mode == "image":
            return self.image_of(states)
        return self.vector_of(states, rng)

    def room_labels(self, states: np.ndarray) -> np.ndarray:
        """Room / region id of each state (…, k >= 2) of a world with rooms (int64, -1 off the map)."""
        states = np.asarray(states, dtype=np.int64)
        if self.grid_spec.regions == "inventory":
            if states.shape[-1] < 3:
                raise BadInput("room_labels of this world need (x, y, inventory) states")
            return (states[..., 2] > 0).astype(np.int64)
        if self._rooms is None:
            raise BadInput(f"{type(self).__name__} has no rooms to label")
        x, y = states[..., 0], states[..., 1]
        inside = (0 <= x) & (x < self.width) & (0 <= y) & (y < self.height)
        return np.where(inside, self._rooms[np.clip(y, 0, self.height - 1), np.clip(x, 0, self.width - 1)], -1)

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        options = options or {}
        if "goal" in options:
            self.goal = None if options["goal"] is None else self._check_cell(options["goal"], "options['goal']")
        elif self.sample_goal:
            cells = self.free_cells()
            self.goal = tuple(int(v) for v in cells[self.np_random.integers(len(cells))])
        if "start" in options:
            s = tuple(int(v) for v in options["start"])
            self._check_cell(s[:2], "options['start']")
            self._state = np.array(list(s) + [0] * (3 - len(s)), dtype=np.int64)
        else:
            starts = self.start_states()
            if self.sample_goal and len(starts) > 1:
                starts = starts[~self.is_terminal(starts)]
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

    def goal_state(self) -> np.ndarray | None:
        """The state (x, y, n_items) that ends the episode, or None without a goal."""
        if self.goal is None:
            return None
        return np.array([self.goal[0], self.goal[1], self.n_items], dtype=np.int64)

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"state": self._state.copy()}
        if self.goal is not None:
            info["goal"] = self.observe(self.goal_state())
        return info

    @property
    def state(self) -> np.ndarray:
        return self._state.copy()

    def render(self):
        if self.render_mode == "ansi":
            g = np.where(self.wall, "#", ".").astype("<U1")
            g[self.cliff] = "C"
            x, y = self._state[:2]
            g[y, x] = "A"
            return "\n".join("".join(r) for r in g)
        if self.render_mode == "rgb_array":
            return render_rgb(self, self._state)
        return None


def _check_kwargs(*, random_start: Any, max_steps: Any, jitter: Any, obs_mode: Any) -> None:
    """BadInput for env keyword arguments of the wrong type (e.g. ``{"random_start": "yes please"}``)."""
    if random_start is not None and not isinstance(random_start, (bool, np.bool_)):
        raise BadInput(f"env_kwargs: random_start must be true, false or null, got {random_start!r}")
    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, (int, np.integer))):
        raise BadInput(f"env_kwargs: max_steps must be an integer, got {max_steps!r}")
    if isinstance(jitter, bool) or not isinstance(jitter, (int, float, np.number)) or not 0 <= float(jitter) < 1e6:
        raise BadInput(f"env_kwargs: jitter must be a number >= 0, got {jitter!r}")
    if obs_mode not in OBS_MODES:
        raise BadInput(f"env_kwargs: obs_mode must be one of {', '.join(OBS_MODES)}, got {obs_mode!r}")


def render_rgb(env: GridWorld, state: np.ndarray, cell: int = 8) -> np.ndarray:
    """An RGB picture of the grid with the agent, items and goal."""
    img = np.full((env.height, env.width, 3), 255, dtype=np.uint8)
    img[env.wall] = (40, 40, 40)
    img[env.cliff] = (150, 60, 60)
    for i, ((x, y), kind) in enumerate(zip(env.items, env.item_kinds)):
        if state[2] <= i:
            img[y, x] = {"K": (230, 200, 0), "D": (0, 160, 0), "T": (200, 120, 0)}.get(kind, (0, 0, 200))
    if env.goal is not None:
        img[env.goal[1], env.goal[0]] = (0, 160, 0) if env._locked is not None else (0, 90, 230)
    img[state[1], state[0]] = (220, 30, 30)
    return np.kron(img, np.ones((cell, cell, 1), dtype=np.uint8))
