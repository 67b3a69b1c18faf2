"""Replay memories (sum tree, PER), DDQN and DDPG: correctness and learning within a small budget."""
from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from madrep.agents import DDPGAgent, DDPGConfig, DDQNAgent, DDQNConfig, PrioritizedReplayBuffer, ReplayBuffer, SumTree, learn_episodes
from madrep.agents.ddqn import ddqn_target, epsilon_at
from madrep.agents.replay import importance_weights, per_priority, per_probabilities

torch.set_num_threads(1)


# --------------------------------------------------------------------------- sum tree
@settings(max_examples=60, deadline=None)
# empty leaves and priorities as PER writes them (p = (|δ| + ε)^α with ε = 1e-6; never subnormal)
@given(st.lists(st.one_of(st.just(0.0), st.floats(1e-6, 100.0)), min_size=1, max_size=70), st.integers(0, 2**31 - 1))
def test_sumtree_nodes_are_sums_and_find_matches_cumsum(values, seed):
    values = np.array(values)
    tree = SumTree(len(values))
    tree.update(np.arange(len(values)), values)
    np.testing.assert_allclose(tree.total, values.sum(), rtol=1e-12, atol=1e-12)
    internal = np.arange(1, tree.n_leaves)
    np.testing.assert_allclose(tree.tree[internal], tree.tree[2 * internal] + tree.tree[2 * internal + 1])
    positive = values[values > 0]
    assert tree.min == pytest.approx(values.min())
    if positive.size == 0:
        return
    rng = np.random.default_rng(seed)
    mass = rng.random(500) * values.sum()
    expected = np.searchsorted(np.cumsum(values), mass, side="right")
    got = tree.find(mass)
    assert np.all(values[got] > 0)  # never an empty leaf
    # equal to the cumulative-sum search except where float round-off sits on a boundary
    assert np.mean(got == np.minimum(expected, len(values) - 1)) > 0.99


def test_sumtree_batched_update_with_duplicates_matches_rebuild():
    rng = np.random.default_rng(0)
    tree = SumTree(1000)
    ref = np.zeros(1000)
    touched = np.zeros(1000, dtype=bool)
    for _ in range(50):
        idx = rng.integers(1000, size=64)  # duplicates on purpose
        vals = rng.random(64)
        tree.update(idx, vals)
        ref[idx] = vals  # numpy: last duplicate wins, as documented
        touched[idx] = True
    np.testing.assert_array_equal(tree.leaves(), ref)
    assert tree.total == pytest.approx(ref.sum(), rel=1e-12)
    fresh = SumTree(1000)
    fresh.update(np.arange(1000), ref)
    np.testing.assert_allclose(tree.tree, fresh.tree, rtol=1e-12)
    tree.update(np.array([7]), np.array([3.0]))  # single-index fast path agrees with the batched one
    fresh.update(np.array([7, 7]), np.array([1.0, 3.0]))
    np.testing.assert_allclose(tree.tree, fresh.tree, rtol=1e-12)
    ref[7] = 3.0
    assert tree.min == ref[touched].min()  # min over the leaves set so far


def test_sumtree_sampling_frequencies_match_values():
    rng = np.random.default_rng(1)
    values = np.array([0.0, 1.0, 2.0, 3.0, 0.0, 10.0, 0.5])
    tree = SumTree(len(values))
    tree.update(np.arange(len(values)), values)
    draws = np.concatenate([tree.sample(256, rng) for _ in range(800)])
    freq = np.bincount(draws, minlength=len(values)) / len(draws)
    np.testing.assert_allclose(freq, values / values.sum(), atol=0.004)
    assert freq[0] == 0 and freq[4] == 0


# --------------------------------------------------------------------------- prioritized replay
def _filled_per(n: int = 200, alpha: float = 0.6, **kw) -> PrioritizedReplayBuffer:
    buf = PrioritizedReplayBuffer(256, (3,), alpha=alpha, **kw)
    rng = np.random.default_rng(0)
    buf.add(rng.random((n, 3)), rng.integers(4, size=n), rng.random(n), rng.random((n, 3)), np.zeros(n))
    return buf


def test_per_sampling_follows_priorities_to_the_alpha():
    buf = _filled_per(alpha=0.6)
    td = np.linspace(0.0, 5.0, 200)
    buf.update_priorities(np.arange(200), td)
    expected = per_probabilities(per_priority(td, buf.eps, buf.alpha))  # eq. 2.26, 2.27
    np.testing.assert_allclose(buf.tree.leaves()[:200] / buf.tree.total, expected, rtol=1e-9)
    rng = np.random.default_rng(2)
    counts = np.zeros(256)
    for _ in range(2000):
        counts += np.bincount(buf.sample(128, rng)["indices"], minlength=256)
    freq = counts / counts.sum()
    assert np.abs(freq[:200] - expected).max() < 0.0015
    assert counts[200:].sum() == 0  # empty slots are never drawn
    # chi-square goodness of fit over 200 cells: mean 199, std ~20 → well under 300
    chi2 = ((counts[:200] - counts.sum() * expected) ** 2 / (counts.sum() * expected)).sum()
    assert chi2 < 300


def test_per_importance_weights_and_beta_annealing():
    buf = _filled_per(beta0=0.4, beta_steps=10)
    td = np.arange(200) % 7 + 0.5
    buf.update_priorities(np.arange(200), td)
    rng = np.random.default_rng(3)
    batch = buf.sample(64, rng)
    probs = buf.tree.leaves(batch["indices"]) / buf.tree.total
    all_probs = buf.tree.leaves()[:200] / buf.tree.total
    w = (200 * probs) ** -0.4
    np.testing.assert_allclose(batch["weights"], w / ((200 * all_probs) ** -0.4).max(), rtol=1e-5)
    assert batch["weights"].max() <= 1.0 + 1e-6
    np.testing.assert_allclose(importance_weights(np.array([0.5]), 2, 1.0, 0.5), [1.0])
    for _ in range(20):
        buf.sample(8, rng)
    assert buf.beta == 1.0
    # new transitions enter with the largest priority seen so far
    idx = buf.add(np.zeros((1, 3)), [0], [0.0], np.zeros((1, 3)), [0.0])
    assert buf.tree.leaves(idx)[0] == pytest.approx(buf.max_priority)


def test_uniform_buffer_ring_and_weights():
    buf = ReplayBuffer(10, (2,))
    for k in range(3):
        buf.add(np.full((4, 2), k), np.full(4, k), np.full(4, k), np.full((4, 2), k), np.zeros(4))
    assert len(buf) == 10 and buf.pos == 2
    np.testing.assert_array_equal(buf.actions, [2, 2, 0, 0, 1, 1, 1, 1, 2, 2])
    b = buf.sample(32, np.random.default_rng(0))
    assert b["weights"].tolist() == [1.0] * 32 and b["obs"].shape == (32, 2)


# --------------------------------------------------------------------------- DDQN
def test_ddqn_target_uses_online_argmax_and_target_values():
    q_online = torch.tensor([[1.0, 5.0, 2.0], [3.0, 0.0, 1.0]])
    q_target = torch.tensor([[10.0, 4.0, 20.0], [7.0, 9.0, 8.0]])
    y = ddqn_target(q_online, q_target, torch.tensor([1.0, 2.0]), torch.tensor([0.0, 1.0]), 0.9)
    # row 0: argmax online = 1 → target value 4 (not max 20); row 1 terminated → reward only
    np.testing.assert_allclose(y.numpy(), [1.0 + 0.9 * 4.0, 2.0])
    cfg = DDQNConfig(eps_start=1.0, eps_end=0.1, eps_decay_steps=100)
    assert [epsilon_at(s, cfg) for s in (0, 50, 100, 1000)] == pytest.approx([1.0, 0.55, 0.1, 0.1])


def test_shaping_hook_is_added_to_rewards_before_the_update():
    rng = np.random.default_rng(0)
    batch = {"obs": rng.random((16, 4)).astype(np.float32), "next_obs": rng.random((16, 4)).astype(np.float32),
             "actions": rng.integers(2, size=16), "rewards": rng.random(16).astype(np.float32),
             "terminated": np.zeros(16, np.float32), "weights": np.ones(16, np.float32)}
    shaping = lambda s, s2: (s2[:, 0] - s[:, 0]) * 3.0  # noqa: E731
    shaped = DDQNAgent.create(0, 4, 2, shaping=shaping)
    plain = DDQNAgent.create(0, 4, 2)
    info_a = shaped.update(batch)
    info_b = plain.update({**batch, "rewards": batch["rewards"] + shaping(batch["obs"], batch["next_obs"])})
    np.testing.assert_allclose(info_a["td_errors"], info_b["td_errors"], rtol=1e-6)
    for pa, pb in zip(shaped.q.parameters(), plain.q.parameters()):
        torch.testing.assert_close(pa, pb)
    assert np.abs(info_a["td_errors"] - plain.update(batch)["td_errors"]).max() > 1e-3


def test_ddqn_same_seed_same_episodes():
    cfg = DDQNConfig(learning_starts=32, batch_size=16, hidden=(16,))
    runs = []
    for _ in range(2):
        env = gym.make("CartPole-v1")
        agent = DDQNAgent.create(5, 4, 2, cfg)
        runs.append(learn_episodes(env, agent, 6, seed=5))
    for a, b in zip(*runs):
        for k in a:
            np.testing.assert_array_equal(a[k], b[k])
    assert sum(len(e["actions"]) for e in runs[0]) > 32  # updates did happen


# Learning checks: budgets measured on the 2-core machine (see benchmarks/bench_collect.py for the
# full-size figures). Random play scores ~22 on CartPole and ~-1200 on Pendulum.
CARTPOLE_CFG = DDQNConfig(hidden=(64, 64), lr=2e-3, eps_decay_steps=2000, tau=0.01, learning_starts=300)


def test_ddqn_learns_cartpole():
    env = gym.make("CartPole-v0")
    agent = DDQNAgent.create(0, 4, 2, CARTPOLE_CFG)
    returns = np.array([e["rewards"].sum() for e in learn_episodes(env, agent, 60, seed=0)])
    assert returns[:20].mean() < 40  # starts near random
    assert returns[-20:].mean() >= 100, returns[-20:]


def test_ddpg_improves_on_pendulum():
    env = gym.make("Pendulum-v1")
    cfg = DDPGConfig(actor_hidden=(64, 64), critic_hidden=(64, 64), learning_starts=600)
    agent = DDPGAgent.create(0, 3, env.action_space.low, env.action_space.high, cfg)
    episodes = learn_episodes(env, agent, 20, seed=0)
    returns = np.array([e["rewards"].sum() for e in episodes])
    acts = np.concatenate([e["actions"] for e in episodes])
    assert acts.dtype == np.float32 and acts.shape[1] == 1 and np.abs(acts).max() <= 2.0
    assert returns[-4:].mean() - returns[:4].mean() >= 300, returns


@settings(max_examples=40, deadline=None)
@given(st.lists(st.one_of(st.just(0.0), st.floats(1e-6, 100.0)), min_size=1, max_size=300), st.integers(0, 2**31 - 1))
def test_blocksum_matches_cumsum_search_and_keeps_sums(values, seed):
    from madrep.agents.replay import BlockSum

    values = np.array(values)
    tree = BlockSum(len(values), block=8)
    tree.update(np.arange(len(values)), values)
    np.testing.assert_allclose(tree.total, values.sum(), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(tree.sums, np.pad(values, (0, tree.n_blocks * 8 - len(values))).reshape(-1, 8).sum(1), rtol=1e-12)
    assert tree.min == pytest.approx(values.min())
    if not (values > 0).any():
        return
    rng = np.random.default_rng(seed)
    mass = rng.random(500) * values.sum()
    expected = np.searchsorted(np.cumsum(values), mass, side="right")
    got = tree.find(mass)
    assert np.all(values[got] > 0)
    assert np.mean(got == np.minimum(expected, len(values) - 1)) > 0.99
    tree.update(np.array([0, 0]), np.array([5.0, 7.0]))  # duplicates: the last wins
    assert tree.leaves(np.array([0]))[0] == 7.0 and tree.total == pytest.approx(values[1:].sum() + 7.0)


@pytest.mark.parametrize("bins", [0, 8])
def test_numpy_ddqn_update_equals_torch_ddqn(bins):
    """The numpy worker network takes the same Adam / Polyak DDQN-PER steps as DDQNAgent (float rounding apart),
    on the scaled coordinates and on the radial-basis InputFeatures (--input-bins)."""
    import copy

    from madrep.agents.common import ObsScale, mlp, seeded
    from madrep.agents.numpy_q import NumpyDDQN, NumpyMLP
    from madrep.models.encoders import InputFeatures

    cfg = DDQNConfig(hidden=(16, 16), lr=1e-2, gamma=0.95, tau=0.05, max_grad_norm=0.0)
    first = (InputFeatures(torch.zeros(2), torch.full((2,), 20.0), torch.full((2,), 10.0), torch.full((2,), 10.0), bins=bins) if bins
             else ObsScale(np.zeros(2), np.full(2, 20.0)))
    with seeded(0):
        q = torch.nn.Sequential(first, *mlp(2 + 2 * bins, cfg.hidden, 4))
    ta = DDQNAgent(q, copy.deepcopy(q).requires_grad_(False), torch.optim.Adam(q.parameters(), lr=cfg.lr), cfg, 4, np.random.default_rng(0))
    na = NumpyDDQN(NumpyMLP.from_torch(q), cfg, 4, np.random.default_rng(0))
    rng = np.random.default_rng(1)
    for _ in range(50):
        b = {"obs": rng.uniform(0, 20, (32, 2)).astype(np.float32), "next_obs": rng.uniform(0, 20, (32, 2)).astype(np.float32),
             "actions": rng.integers(4, size=32), "rewards": (rng.random(32) < 0.3).astype(np.float32),
             "terminated": (rng.random(32) < 0.1).astype(np.float32), "weights": rng.uniform(0.2, 1, 32).astype(np.float32)}
        i1, i2 = ta.update(b), na.update(b)
        np.testing.assert_allclose(i1["td_errors"], i2["td_errors"], atol=1e-4)
    x = rng.uniform(0, 20, (20, 2)).astype(np.float32)
    with torch.no_grad():
        np.testing.assert_allclose(ta.q(torch.as_tensor(x)).numpy(), na.q_values(x), atol=1e-4)
        np.testing.assert_allclose(ta.q_target(torch.as_tensor(x)).numpy(), na.net.forward(x, na.target_layers)[0], atol=1e-4)


def test_blocksum_scalar_and_empty_updates():
    """A scalar index/priority sets one leaf; an empty batch changes nothing (BlockSum and PER)."""
    from madrep.agents.replay import BlockSum

    tree = BlockSum(20, block=4)
    tree.update(np.arange(20), np.arange(20, dtype=float))
    tree.update(5, 2.5)  # scalar index, scalar priority
    tree.update(np.int64(6), np.float32(0.5))
    assert tree.leaves(np.array([5, 6])).tolist() == [2.5, 0.5]
    assert tree.total == pytest.approx(190 - 5 - 6 + 2.5 + 0.5) and tree.sums[1] == pytest.approx(4 + 2.5 + 0.5 + 7)
    tree.update(np.array([1, 2]), 9.0)  # one value for several leaves
    assert tree.leaves(np.array([1, 2])).tolist() == [9.0, 9.0] and tree.sums[0] == pytest.approx(0 + 9 + 9 + 3)
    before = (tree.values.copy(), tree.sums.copy(), tree.mins.copy())
    tree.update(np.array([], dtype=np.int64), np.array([]))
    tree.update([], [])
    for a, b in zip(before, (tree.values, tree.sums, tree.mins)):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError):
        tree.update(3, -1.0)
    buf = PrioritizedReplayBuffer(8, (2,))
    buf.add(np.zeros((3, 2)), np.zeros(3, dtype=np.int64), np.zeros(3), np.zeros((3, 2)), np.zeros(3))
    buf.update_priorities(np.array([], dtype=np.int64), np.array([]))
    assert buf.max_priority == 1.0 and buf.tree.total == pytest.approx(3.0)
    buf.update_priorities(1, 3.0)  # scalar TD error: p = (3 + 1e-6) ** 0.6
    assert buf.tree.leaves(np.array([1]))[0] == pytest.approx(3.0 ** 0.6) and buf.max_priority == pytest.approx(3.0 ** 0.6)


def test_run_episode_and_option_policy_on_a_counting_env():
    """The shared greedy-episode loop: return and length of one episode; options end when the abstract
    state changes or after ``limit`` steps, and are chosen again (None passed) only then."""
    from madrep.agents.common import option_policy, run_episode

    class Count:  # obs = t; reward t after each step; ends after 7 steps (truncated)
        def reset(self, seed=None):
            self.t = 0
            return self.t, {"state": 0}

        def step(self, a):
            self.t += 1
            return self.t, float(a), False, self.t >= 7, {"state": self.t}

    assert run_episode(Count(), lambda obs, info: 2) == (14.0, 7)
    calls = []

    def act(obs, key, o):
        calls.append((obs, key, o))
        return 1, (obs if o is None else o)  # a new option is named by the step it started at

    ret, n = run_episode(Count(), option_policy(act, lambda obs, info: obs // 3, limit=2), seed=0)
    assert (ret, n) == (7.0, 7)
    # keys 0,0,0,1,1,1,2: option 0 runs 2 steps (limit), 2 ends with the key change at 3, 3 runs to its limit, 5 ...
    assert calls == [(0, 0, None), (1, 0, 0), (2, 0, None), (3, 1, None), (4, 1, 3), (5, 1, None), (6, 2, None)]


def test_input_features_numpy_equals_torch_and_hand_values():
    """input_features (the map of InputFeatures) gives the same numbers on numpy arrays as the torch module:
    box [0, 4], 5 bins -> centres 0..4, width 1; x = 1 -> [(1 - 2) / 2, e^-1/2, 1, e^-1/2, e^-2, e^-9/2]."""
    from madrep.models.encoders import InputFeatures, input_features

    f = InputFeatures(torch.zeros(1), torch.full((1,), 4.0), torch.full((1,), 2.0), torch.full((1,), 2.0), bins=5)
    x = np.array([[1.0], [3.5]], np.float32)
    a = f.arrays()
    got = input_features(x, a["mean"], a["std"], a["live"], (a["centres"], a["width"]), np)
    e = np.exp
    assert got[0] == pytest.approx([-0.5, e(-0.5), 1.0, e(-0.5), e(-2.0), e(-4.5)], rel=1e-6)
    np.testing.assert_allclose(got, f(torch.as_tensor(x)).numpy(), rtol=1e-6)
