"""Exact MAD (thesis §7.1.1) against hand-computed distances, and the StateGraph look-ups."""
from __future__ import annotations

import time

import numpy as np
import pytest

import madrep.envs as E
from madrep.envs.grid_walks import grid_random_walks
from madrep.envs.grid import GridSpec, GridWorld
from madrep.envs.mad import grid_state_graph
from madrep.errors import BadInput

INF = np.inf


def d(graph, a, b) -> float:
    return float(graph.mad(np.array(a), np.array(b)))


def test_one_way_cell_is_asymmetric():
    # cells (1,1) (2,1)=">" (3,1): the arrow is entered and left only moving right
    g = grid_state_graph(GridWorld(GridSpec(("#####", "#.>.#", "#####"), random_start=True)))
    assert g.n_states == 3
    assert d(g, (1, 1, 0), (2, 1, 0)) == 1 and d(g, (2, 1, 0), (1, 1, 0)) == INF
    assert d(g, (1, 1, 0), (3, 1, 0)) == 2 and d(g, (3, 1, 0), (1, 1, 0)) == INF
    assert g.adjacency.nnz == 2


def test_one_way_maze_hand_values():
    g = E.exact_mad("OneWayMaze-v0")
    assert np.isfinite(g.distances).all()  # strongly connected through the two gates
    assert d(g, (4, 1, 0), (6, 1, 0)) == 2  # through the top gate ">"
    assert d(g, (6, 1, 0), (4, 1, 0)) == 18  # down the right maze, bottom gate "<", up the left maze
    assert d(g, (6, 9, 0), (4, 9, 0)) == 2 and d(g, (4, 9, 0), (6, 9, 0)) == 18


def test_key_pickup_is_irreversible():
    # (1,1) (2,1)=K (3,1): stepping on K collects it for good
    g = grid_state_graph(GridWorld(GridSpec(("#####", "#.K.#", "#####"), items=((2, 1),), random_start=True)))
    assert sorted(map(tuple, g.states.tolist())) == [(1, 1, 0), (1, 1, 1), (2, 1, 1), (3, 1, 0), (3, 1, 1)]
    assert d(g, (1, 1, 0), (3, 1, 1)) == 2
    assert d(g, (1, 1, 0), (1, 1, 1)) == 2  # to the key and back
    assert d(g, (3, 1, 1), (3, 1, 0)) == INF and d(g, (1, 1, 1), (1, 1, 0)) == INF
    assert d(g, (1, 1, 0), (3, 1, 0)) == INF  # can't pass the key without picking it up


def test_key_door_gridworld_hand_values():
    g = E.exact_mad("KeyDoorGridWorld-v0")
    assert d(g, (1, 1, 0), (8, 8, 1)) == 14
    assert d(g, (1, 1, 0), (8, 1, 1)) == 21  # key at (8,8), then up to the door (8,1)
    assert d(g, (1, 1, 0), (7, 1, 0)) == 6
    assert g.index_of(np.array([8, 1, 0])) == -1  # the closed door is not a state
    assert d(g, (4, 4, 1), (4, 4, 0)) == INF
    door = g.index_of(np.array([8, 1, 1]))
    assert g.terminal[door] and np.isinf(np.delete(g.distances[door], door)).all()
    assert g.terminal.sum() == 1


def test_key_door_treasure_hand_values():
    g = E.exact_mad("KeyDoorTreasure1-v0")
    # start -> key (10,2): 12; key -> door (9,7): 6; door -> treasure (10,10): 4
    assert d(g, (1, 1, 0), (10, 2, 1)) == 12
    assert d(g, (1, 1, 0), (9, 7, 2)) == 18
    assert d(g, (1, 1, 0), (10, 10, 3)) == 22
    assert d(g, (10, 10, 2), (1, 1, 0)) == INF  # keys and doors can't be given back
    g2 = E.exact_mad("KeyDoorTreasure2-v0")
    # key (2,10) in the bottom-left room: 10; back up to (2,5) (5), across to the hallway (6,3) (6),
    # on to (9,6) (6) and into the door (1): 18; treasure: 4
    assert d(g2, (1, 1, 0), (2, 10, 1)) == 10
    assert d(g2, (1, 1, 0), (9, 7, 2)) == 10 + 18
    assert d(g2, (1, 1, 0), (10, 10, 3)) == 10 + 18 + 4


def test_cliff_is_asymmetric():
    g = E.exact_mad("CliffWalking-v0")
    assert g.n_states == 3 * 12 + 2  # three free rows, start, goal
    assert d(g, (5, 3, 0), (1, 4, 0)) == 1  # step into the cliff: back to the start
    assert d(g, (1, 4, 0), (5, 3, 0)) == 5
    assert d(g, (1, 4, 0), (12, 4, 0)) == 13
    assert d(g, (11, 3, 0), (1, 4, 0)) == 1 and d(g, (12, 3, 0), (1, 4, 0)) == 2  # (12, 4) below is the goal
    assert np.isinf(np.delete(g.distances[g.index_of(np.array([12, 4, 0]))], g.index_of(np.array([12, 4, 0])))).all()


def test_stay_noise_leaves_mad_unchanged():
    noisy = E.exact_mad("FourRooms-v0")
    env = E.make("FourRooms-v0").unwrapped
    assert env.grid_spec.stay_prob == 0.2
    det = grid_state_graph(GridWorld(GridSpec(env.grid_spec.layout)))
    np.testing.assert_array_equal(noisy.states, det.states)
    finite = ~noisy.terminal
    np.testing.assert_array_equal(noisy.distances[finite], det.distances[finite])
    assert d(noisy, (1, 1, 0), (11, 11, 0)) == 20  # via either hallway: 20 moves
    assert d(noisy, (1, 1, 0), (7, 3, 0)) == 8


def test_empty_grid_is_l1():
    g = E.exact_mad("EmptyGridWorld-v0", goal=None)
    xy = g.states[:, :2]
    l1 = np.abs(xy[:, None, :] - xy[None, :, :]).sum(-1)
    assert g.n_states == 625
    np.testing.assert_array_equal(g.distances, l1)
    g = E.exact_mad("EmptyGridWorld-v0")  # with the goal terminal: L1 from every other state
    live = ~g.terminal
    np.testing.assert_array_equal(g.distances[live], l1[live])


def test_slippery_grid_one_way_gates():
    g = E.exact_mad("SlipperyGrid-v0")
    assert d(g, (4, 3, 0), (6, 3, 0)) == 2  # through ">" at (5, 3)
    assert d(g, (6, 3, 0), (4, 3, 0)) == 5 + 1 + 1 + 5  # down to (6, 8), through "<" at (5, 8), back up


def test_index_of_and_nearest_index():
    g = E.exact_mad("CliffWalking-v0")
    np.testing.assert_array_equal(g.index_of(g.states), np.arange(g.n_states))
    assert g.index_of(np.array([[3, 4, 0], [0, 0, 0], [99, 1, 0]])).tolist() == [-1, -1, -1]  # cliff, wall, outside
    env = E.make("CliffWalking-v0", jitter=0.3).unwrapped
    rng = np.random.default_rng(0)
    obs = env.observe(np.repeat(g.states, 5, axis=0), rng)
    assert obs.min() >= env.observation_space.low.min() and obs.max() <= env.observation_space.high.max()
    assert len(np.unique(obs, axis=0)) == len(obs)
    np.testing.assert_array_equal(g.nearest_index(obs), np.repeat(np.arange(g.n_states), 5))
    k = E.exact_mad("KeyDoorTreasure2-v0", jitter=0.4)
    obs = E.make("KeyDoorTreasure2-v0", jitter=0.4).unwrapped.observe(k.states, rng)
    np.testing.assert_array_equal(k.nearest_index(obs), np.arange(k.n_states))


def test_image_state_graph():
    g = E.exact_mad("KeyDoor0-v0", obs_mode="image")
    assert g.observations.shape == (g.n_states, 3, 12, 12) and g.observations.dtype == np.uint8
    assert len(np.unique(g.observations.reshape(g.n_states, -1), axis=0)) == g.n_states
    np.testing.assert_array_equal(g.nearest_index(g.observations), np.arange(g.n_states))
    np.testing.assert_array_equal(g.distances, E.exact_mad("KeyDoor0-v0").distances)


def test_every_world_builds_fast():
    for env_id in E.WORLDS:
        t = time.perf_counter()
        g = E.exact_mad(env_id)
        dt = time.perf_counter() - t
        assert dt < (2.0 if env_id == "GridWorld40-v0" else 0.5), (env_id, dt)
        assert (np.diag(g.distances) == 0).all()
        off = ~np.eye(g.n_states, dtype=bool)
        assert (g.distances[off] >= 1).all()
    g = E.exact_mad("GridWorld40-v0")
    assert g.n_states == 1600 and not g.terminal.any() and g.distances.max() == 78


def test_exact_mad_rejects_continuous_envs():
    with pytest.raises(BadInput, match="no finite state graph"):
        E.exact_mad("MountainCarGoal-v0")
    with pytest.raises(BadInput, match="unknown env 'Nope-v0'; known: EmptyGridWorld-v0"):
        E.exact_mad("Nope-v0")


def _assert_edges(graph, src_idx, dst_idx):
    assert (src_idx >= 0).all() and (dst_idx >= 0).all()
    moved = src_idx != dst_idx
    assert np.asarray(graph.adjacency[src_idx[moved], dst_idx[moved]]).ravel().all()


@pytest.mark.parametrize("env_id,kwargs", [
    ("KeyDoorTreasure2-v0", {}), ("CliffWalking-v0", {"jitter": 0.2, "random_start": True}),
    ("FourRooms-v0", {"obs_mode": "image"}), ("OneWayMaze-v0", {"jitter": 0.3}), ("KeyDoor-v0", {"obs_mode": "image"}),
])
def test_random_walk_transitions_are_edges(env_id, kwargs):
    env = E.make(env_id, **kwargs).unwrapped
    graph = E.exact_mad(env_id, **kwargs)
    data = grid_random_walks(env, n_episodes=40, seed=3)
    idx = graph.nearest_index(data.observations)
    src = idx[data.step_obs_index()]
    dst = idx[data.step_obs_index() + 1]
    _assert_edges(graph, src, dst)
    assert (src != dst).mean() > 0.3
    assert not graph.terminal[src].any()
