"""Exact Minimum Action Distance on discrete worlds (thesis §7.1.1, eqs. 7.1-7.3).

Enumerate the states reachable from the start distribution and from every free cell, build the
directed one-step reachability graph (an edge s -> s' iff some action reaches s' from s with
positive probability, eq. 7.1), and compute all-pairs shortest paths by BFS
(scipy.sparse.csgraph). d_MAD(s, s) = 0; unreachable pairs are ``inf``. Terminal states have no
outgoing edges. Random-action and stay noise do not change the edge set (every direction is
already an action; staying is a self-loop), so MAD = shortest path over positive-probability
transitions, which for stochastic worlds is a lower bound of the expected time (SPD).

States are identified by the integer id x + W * (y + H * inventory), so look-ups are array
indexing, not dictionaries.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from .grid import GridWorld


@dataclass
class StateGraph:
    """Enumerated states of a world, their observations and exact MAD between them.

    ``code_index[c]`` is the row of the state with integer id ``c`` (-1 if none); ``obs_scale`` /
    ``obs_offset`` map a vector observation back to cell coordinates: (x, y) = obs * scale + offset.
    """

    states: np.ndarray  # (S, 3) integer states (x, y, inventory)
    observations: np.ndarray  # (S, ...) noise-free observation of each state in the env's obs_mode
    adjacency: csr_matrix  # (S, S) one-step reachability (eq. 7.1)
    distances: np.ndarray  # (S, S) float64 exact d_MAD(s_i, s_j); inf where unreachable
    terminal: np.ndarray  # (S,) bool
    shape: tuple[int, int, int]  # (W, H, n_items + 1) of the integer state ids
    code_index: np.ndarray  # (W * H * (n_items + 1),) int64
    obs_scale: np.ndarray  # (2,) float64
    obs_offset: np.ndarray  # (2,) float64
    vector_observations: np.ndarray | None = None  # (S, obs_dim) float32 when observations are images

    @property
    def n_states(self) -> int:
        return len(self.states)

    def encode(self, states: np.ndarray) -> np.ndarray:
        """Integer id of each state (…, 2 or 3); -1 where outside the grid."""
        states = np.asarray(states, dtype=np.int64)
        w, h, k = self.shape
        x, y = states[..., 0], states[..., 1]
        inv = states[..., 2] if states.shape[-1] > 2 else np.zeros_like(x)
        ok = (0 <= x) & (x < w) & (0 <= y) & (y < h) & (0 <= inv) & (inv < k)
        return np.where(ok, x + w * (y + h * inv), -1)

    def index_of(self, states: np.ndarray) -> np.ndarray:
        """Row index of each state (…, k) in ``self.states``; -1 where unknown."""
        codes = self.encode(states)
        return np.where(codes >= 0, self.code_index[np.maximum(codes, 0)], -1)

    def nearest_index(self, observations: np.ndarray) -> np.ndarray:
        """State index of each observation, rounding (jittered, normalised) vectors to the cell.

        Accepts vector observations (…, obs_dim) or image observations (…, C, H, W); -1 where the
        observation matches no state.
        """
        obs = np.asarray(observations)
        if obs.ndim >= 3 and obs.shape[-2:] == (self.shape[1], self.shape[0]) and obs.dtype == np.uint8:
            return self.index_of(states_from_images(obs, self.shape[2] - 1))
        obs = obs.astype(np.float64)
        xy = np.rint(obs[..., :2] * self.obs_scale + self.obs_offset).astype(np.int64)
        if obs.shape[-1] > 2:
            inv = np.rint(obs[..., 2:3]).astype(np.int64)
            xy = np.concatenate([xy, inv], axis=-1)
        return self.index_of(xy)

    def mad(self, src_states: np.ndarray, dst_states: np.ndarray) -> np.ndarray:
        """Exact d_MAD(src, dst) for batches of integer states (inf where unknown or unreachable)."""
        i, j = self.index_of(src_states), self.index_of(dst_states)
        d = self.distances[np.maximum(i, 0), np.maximum(j, 0)]
        return np.where((i >= 0) & (j >= 0), d, np.inf)


def states_from_images(images: np.ndarray, n_items: int) -> np.ndarray:
    """(x, y, inventory) of image observations (…, 3, H, W): agent cell, items no longer shown."""
    images = np.asarray(images)
    h, w = images.shape[-2:]
    agent = images[..., 1, :, :].reshape(images.shape[:-3] + (h * w,))
    pos = agent.argmax(-1)
    x, y = pos % w, pos // w
    # items are collected in order, so the inventory is n_items minus the ones still drawn
    left = (images[..., 2, :, :] > 0).reshape(images.shape[:-3] + (h * w,)).sum(-1)
    inv = np.zeros_like(x) if n_items == 0 else n_items - left
    return np.stack([x, y, inv], axis=-1)


def all_pairs_mad(adjacency: csr_matrix) -> np.ndarray:
    """All-pairs unweighted directed shortest paths (eqs. 7.2, 7.3), BFS from every node."""
    return shortest_path(adjacency, method="D", directed=True, unweighted=True)


def _successors(env: GridWorld, states: np.ndarray) -> np.ndarray:
    """States (N, 4, 3) reached from each state (N, 3) by each of the four moves."""
    return env.move(np.repeat(states[:, None, :], 4, axis=1), np.broadcast_to(np.arange(4), (len(states), 4)))[0]


def grid_state_graph(env: GridWorld, *, terminal_goal: bool = True) -> StateGraph:
    """Enumerate a GridWorld's states by vectorised breadth-first expansion and compute exact MAD.

    Terminal states (the env's current goal) have no outgoing edges; worlds that sample a new goal
    per episode, or ``terminal_goal=False``, get a graph without terminal states.
    """
    goal = env.goal
    if env.sample_goal or not terminal_goal:
        env.goal = None
    try:
        return _build(env)
    finally:
        env.goal = goal


def _build(env: GridWorld) -> StateGraph:
    cells = env.free_cells()
    if env.n_items:  # an item cell is never stood on before its item is collected
        cells = cells[~(cells[:, None, :] == env.items[None]).all(-1).any(-1)]
    seeds = np.concatenate([env.start_states(), np.c_[cells, np.zeros(len(cells), np.int64)]])
    seen = np.zeros(env.n_codes, dtype=bool)
    frontier = np.unique(env.encode(seeds))
    while len(frontier):
        seen[frontier] = True
        live = env.decode(frontier)
        live = live[~env.is_terminal(live)]
        nxt = np.unique(env.encode(_successors(env, live)))
        frontier = nxt[~seen[nxt]]
    codes = np.nonzero(seen)[0]  # sorted by (inventory, y, x)
    states = env.decode(codes)
    code_index = np.full(env.n_codes, -1, dtype=np.int64)
    code_index[codes] = np.arange(len(codes))

    terminal = env.is_terminal(states)
    live = np.nonzero(~terminal)[0]
    src = np.repeat(live, 4)
    dst = code_index[env.encode(_successors(env, states[live])).reshape(-1)]
    keep = src != dst  # eq. 7.1: no self-loops (staying still is distance 0)
    n = len(states)
    adj = csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(n, n))
    adj.data[:] = 1.0
    vectors = env.vector_of(states)
    obs = env.observe(states)
    span, lo = env._span.astype(np.float64), env._lo.astype(np.float64)
    scale, offset = (span, lo) if env.grid_spec.normalize else (np.ones(2), np.zeros(2))
    return StateGraph(
        states=states,
        observations=obs,
        adjacency=adj,
        distances=all_pairs_mad(adj),
        terminal=terminal,
        shape=(env.width, env.height, env.n_items + 1),
        code_index=code_index,
        obs_scale=scale,
        obs_offset=offset,
        vector_observations=vectors,
    )
