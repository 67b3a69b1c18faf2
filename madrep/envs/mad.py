"""Exact Minimum Action Distance on discrete worlds (thesis §7.1.1, eqs. 7.1-7.3).

Enumerate the states reachable from the start distribution, build the directed one-step
reachability graph (an edge s -> s' iff some action reaches s' from s with positive probability),
and compute all-pairs shortest paths by BFS (scipy.sparse.csgraph). d_MAD(s, s) = 0; unreachable
pairs are ``inf``. Terminal states have no outgoing edges.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import shortest_path

from .grid import GridWorld


@dataclass
class StateGraph:
    """Enumerated states of a world, their observations and exact MAD between them."""

    states: np.ndarray  # (S, k) integer states
    observations: np.ndarray  # (S, obs_dim) float32, noise-free observation of each state
    adjacency: csr_matrix  # (S, S) one-step reachability (eq. 7.1)
    distances: np.ndarray  # (S, S) float64 exact d_MAD(s_i, s_j); inf where unreachable
    terminal: np.ndarray  # (S,) bool

    @property
    def n_states(self) -> int:
        return len(self.states)

    def index_of(self, states: np.ndarray) -> np.ndarray:
        """Row index of each state (…, k) in ``self.states``; -1 where unknown."""
        states = np.asarray(states, dtype=np.int64)
        table = {tuple(s): i for i, s in enumerate(self.states.tolist())}
        flat = states.reshape(-1, states.shape[-1])
        return np.array([table.get(tuple(s), -1) for s in flat.tolist()], dtype=np.int64).reshape(states.shape[:-1])

    def reachable_pairs(self, include_self: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(i, j) index arrays of all ordered pairs with finite MAD."""
        mask = np.isfinite(self.distances)
        if not include_self:
            np.fill_diagonal(mask, False)
        return np.nonzero(mask)


def all_pairs_mad(adjacency: csr_matrix) -> np.ndarray:
    """All-pairs unweighted directed shortest paths (eqs. 7.2, 7.3), BFS from every node."""
    return shortest_path(adjacency, method="D", directed=True, unweighted=True)


def grid_state_graph(env: GridWorld) -> StateGraph:
    """Enumerate a GridWorld's reachable states by vectorised breadth-first expansion."""
    frontier = np.unique(env.start_states(), axis=0)
    # Exact MAD is over every state the world can be in, not only those reachable from a fixed
    # start: include every free cell at inventory 0 so that random-start datasets are covered.
    cells = env.free_cells()
    cells = cells[~env.cliff[cells[:, 1], cells[:, 0]]]
    frontier = np.unique(np.concatenate([frontier, np.c_[cells, np.zeros(len(cells), np.int64)]]), axis=0)
    seen = {tuple(s) for s in frontier.tolist()}
    ordered = [frontier]
    while len(frontier):
        live = frontier[~env.is_terminal(frontier)]
        nxt, _ = env.move(live[:, None, :].repeat(4, axis=1), np.arange(4)[None, :].repeat(len(live), axis=0))
        nxt = np.unique(nxt.reshape(-1, 3), axis=0)
        new = [s for s in nxt.tolist() if tuple(s) not in seen]
        seen.update(tuple(s) for s in new)
        frontier = np.array(new, dtype=np.int64).reshape(-1, 3)
        ordered.append(frontier)
    states = np.concatenate(ordered)
    order = np.lexsort((states[:, 0], states[:, 1], states[:, 2]))
    states = states[order]
    index = {tuple(s): i for i, s in enumerate(states.tolist())}

    terminal = env.is_terminal(states)
    live = np.nonzero(~terminal)[0]
    succ, _ = env.move(states[live][:, None, :].repeat(4, axis=1), np.arange(4)[None, :].repeat(len(live), axis=0))
    src = np.repeat(live, 4)
    dst = np.array([index[tuple(s)] for s in succ.reshape(-1, 3).tolist()], dtype=np.int64)
    if env.grid_spec.stay_prob > 0:
        src, dst = np.concatenate([src, live]), np.concatenate([dst, live])
    keep = src != dst
    adj = csr_matrix((np.ones(int(keep.sum())), (src[keep], dst[keep])), shape=(len(states), len(states)))
    adj.data[:] = 1.0
    obs = env.observe(states)
    if env.grid_spec.extra.get("image"):
        obs = env.image_of(states)  # pragma: no cover - image worlds set this
    return StateGraph(states=states, observations=obs, adjacency=adj, distances=all_pairs_mad(adj), terminal=terminal)
