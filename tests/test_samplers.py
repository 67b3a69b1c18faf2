"""Pair samplers stay inside episodes, are uniform, prioritise violations; the dataset graph is exact."""
import numpy as np
import pytest

from madrep.envs.grid_walks import grid_random_walks
from madrep.data.dataset import Dataset
from madrep.data.samplers import (
    GraphPairSampler,
    PairSampler,
    PrioritizedPairSampler,
    TransitionSampler,
    observation_ids,
    repeat_ratio,
    transition_graph,
)
from madrep.envs import worlds
from madrep.envs.mad import grid_state_graph
from madrep.errors import BadInput


def _dataset(lengths, terminated=None):
    """Episodes whose observations are (episode, t) so that pairs can be checked exactly."""
    eps = []
    for e, T in enumerate(lengths):
        obs = np.stack([np.full(T + 1, e), np.arange(T + 1)], 1).astype(np.float32)
        term = np.zeros(T, bool)
        trunc = np.zeros(T, bool)
        if T:
            (term if terminated and terminated[e] else trunc)[-1] = True
        eps.append({"observations": obs, "actions": np.zeros(T, np.int64), "rewards": np.zeros(T),
                    "terminations": term, "truncations": trunc})
    return Dataset.from_episodes(eps)


def test_pairs_stay_inside_episodes_and_d_td_is_index_gap():
    ds = _dataset([5, 1, 17, 3, 9], terminated=[True, False, False, True, False])
    b = PairSampler(ds, np.random.default_rng(0)).sample(20000)
    oi, oj = ds.observations[b.i], ds.observations[b.j]
    assert (oi[:, 0] == oj[:, 0]).all()  # same episode
    assert np.array_equal(oj[:, 1] - oi[:, 1], b.d_td)  # d_TD = j - i (eq. 7.4)
    assert (b.d_td >= 1).all()
    # the final observation (after termination or truncation) is used as a pair member
    last = ds.obs_offsets[1:] - 1
    assert np.isin(last, b.j).all()


def test_pairs_are_uniform_over_all_within_episode_pairs():
    ds = _dataset([3, 6])  # 6 + 21 = 27 pairs
    b = PairSampler(ds, np.random.default_rng(1)).sample(270000)
    _, counts = np.unique(np.stack([b.i, b.j], 1), axis=0, return_counts=True)
    assert len(counts) == 27
    assert counts.min() > 0.9 * 10000 and counts.max() < 1.1 * 10000


def test_prioritized_sampler_focuses_on_violations_and_stays_inside():
    ds = _dataset([10, 10, 10, 10])
    s = PrioritizedPairSampler(ds, np.random.default_rng(2), alpha=1.0)
    hot = np.arange(ds.n_steps) % 10 == 0  # first step of every episode
    s.update(np.arange(ds.n_steps), np.where(hot, 5.0, 0.0))
    b = s.sample(20000)
    oi, oj = ds.observations[b.i], ds.observations[b.j]
    assert (oi[:, 0] == oj[:, 0]).all() and (b.d_td == oj[:, 1] - oi[:, 1]).all()
    frac_hot = np.mean(hot[b.anchor])
    expected = 4 * 5.01 / (4 * 5.01 + 36 * 0.01)
    assert frac_hot == pytest.approx(expected, abs=0.01)
    assert b.weight.max() == pytest.approx(1.0) and (b.weight[hot[b.anchor]] < b.weight[~hot[b.anchor]].min()).all()
    assert s.priority.shape == (ds.n_steps,)  # O(transitions) memory


def test_transitions_are_steps_of_one_episode():
    ds = _dataset([4, 2], terminated=[True, False])
    i, j, term = TransitionSampler(ds, np.random.default_rng(0)).sample(5000)
    assert (ds.observations[i, 0] == ds.observations[j, 0]).all()
    assert (ds.observations[j, 1] - ds.observations[i, 1] == 1).all()
    # termination flag only on the step into the terminal observation of episode 0
    assert np.array_equal(term, (ds.observations[j, 0] == 0) & (ds.observations[j, 1] == 4))


def test_one_step_episodes_are_refused():
    with pytest.raises(BadInput, match="single step"):
        PairSampler(_dataset([1, 1, 1]), np.random.default_rng(0))
    with pytest.raises(BadInput, match="no transitions"):
        PairSampler(_dataset([0, 0]), np.random.default_rng(0))


def test_observation_ids_hash_exact_repeats():
    obs = np.array([[0, 1], [2, 3], [0, 1], [0, 1.0000001]], np.float32)
    ids, first = observation_ids(obs)
    assert ids[0] == ids[2] != ids[1] and len(first) == 3


def test_observation_ids_key_path_equals_byte_path():
    """Rows of <= 8 bytes (uint64 keys, one sort) get the same ids and first indices as the byte-string path."""
    from madrep.data.samplers import _byte_ids

    rng = np.random.default_rng(0)
    cases = [rng.integers(0, 7, (500, 2)).astype(np.float32),  # many repeats
             np.array([[0.0, 1], [-0.0, 1], [np.nan, 2], [np.nan, 2], [-1, 3], [1e30, -1e-30], [0, 1]], np.float32),
             rng.integers(-3, 3, (300, 1)).astype(np.float32),  # 4-byte rows
             rng.integers(0, 4, (300, 3)).astype(np.uint8),  # 3-byte rows
             rng.integers(0, 50, (2000, 2)).astype(np.float32)]
    for obs in cases:
        ids, first = observation_ids(obs)
        ref_ids, ref_first = _byte_ids(np.ascontiguousarray(obs.reshape(len(obs), -1)))
        assert np.array_equal(ids, ref_ids) and np.array_equal(first, ref_first)
        assert ids.dtype == first.dtype == np.int64 and np.array_equal(ids[first], np.arange(len(first)))
    ids, first = observation_ids(cases[1])
    # memcmp order of the little-endian bytes: 0.0 (00 00 00 00) < -0.0 (.. 80) < -1 (00 00 80 bf) < NaN (00 00 c0 7f) < 1e30 (ca ..)
    assert ids.tolist() == [0, 1, 3, 3, 2, 4, 0] and first.tolist() == [0, 1, 4, 2, 5]


def test_transition_graph_is_exact_mad_on_a_covered_world():
    env = worlds.OneWayMaze(random_start=True, max_steps=100, goal=None)
    ds = grid_random_walks(env, 200, seed=0)
    assert repeat_ratio(ds) > 0.9
    g = transition_graph(ds, np.random.default_rng(0))
    exact = grid_state_graph(env)
    idx = exact.nearest_index(ds.observations[g.node_obs])
    assert g.n_nodes == exact.n_states and (idx >= 0).all()
    assert np.array_equal(g.distances, exact.distances[np.ix_(idx, idx)].astype(np.float32))
    # bounded memory: BFS from a subset of sources
    small = transition_graph(ds, np.random.default_rng(0), max_entries=20 * g.n_nodes)
    assert small.distances.shape == (20, g.n_nodes)
    i, j, d = GraphPairSampler(small, np.random.default_rng(0)).sample(1000)
    ii, jj = exact.nearest_index(ds.observations[i]), exact.nearest_index(ds.observations[j])
    assert np.array_equal(d, exact.distances[ii, jj])


def test_aggregation_recovers_states_of_jittered_observations():
    from madrep.data.samplers import aggregate_observations
    from madrep.data.samplers import transition_scale

    env = worlds.NineRooms0(random_start=True, max_steps=100, goal=None, jitter=0.3)
    ds = grid_random_walks(env, 150, seed=0)
    assert repeat_ratio(ds) < 0.01
    labels, info = aggregate_observations(ds, transition_scale(ds))
    exact = grid_state_graph(worlds.NineRooms0(random_start=True, max_steps=100, goal=None))
    state = exact.nearest_index(ds.observations)
    # every group holds observations of exactly one state and every state is one group
    pairs = np.unique(np.stack([labels, state], 1), axis=0)
    assert len(pairs) == info["n_groups"] == len(np.unique(state))
    g = transition_graph(ds, np.random.default_rng(0), node_of_obs=labels)
    s = state[g.node_obs]
    assert np.array_equal(g.distances, exact.distances[np.ix_(s, s)].astype(np.float32))
    # observations without separable groups (a continuous random walk) are refused
    rng = np.random.default_rng(0)
    walk = np.cumsum(rng.normal(size=(20, 101, 2)), axis=1).astype(np.float32)
    cont = Dataset.from_episodes([{"observations": w, "actions": np.zeros(100, np.int64), "rewards": np.zeros(100),
                                   "terminations": np.zeros(100, bool), "truncations": np.r_[np.zeros(99, bool), True]} for w in walk])
    assert aggregate_observations(cont, transition_scale(cont)) is None
