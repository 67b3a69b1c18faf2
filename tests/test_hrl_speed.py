"""HRL workers: the stacked numpy update and the observation table give the same floats as one call per
worker; the workers' ε decays once per gradient step with --worker-eps-per update."""
from __future__ import annotations

import copy

import numpy as np
import pytest

from madrep.agents.configs import AgentConfig


def _batches(rng: np.random.Generator, k: int, n: int = 32) -> list[dict[str, np.ndarray]]:
    return [{"obs": rng.integers(0, 20, (n, 2)).astype(np.float32), "next_obs": rng.integers(0, 20, (n, 2)).astype(np.float32),
             "actions": rng.integers(0, 4, n), "rewards": rng.random(n).astype(np.float32),
             "terminated": (rng.random(n) < 0.1).astype(np.float32), "weights": rng.random(n).astype(np.float32)} for _ in range(k)]


@pytest.mark.parametrize("bins", [0, 32])
def test_stacked_update_equals_one_update_per_learner(bins):
    from madrep.agents.q_worker import ddqn_config, make_q_agent
    from madrep.agents.numpy_q import stacked_update
    from madrep.train.agent import make_world

    env = make_world("NineRooms3-v0")
    d = ddqn_config(AgentConfig(agent="hrl", steps=100, input_bins=bins, hidden=(32, 32)))
    one = [make_q_agent(s, env.observation_space, 4, d) for s in range(3)]
    one[1].n_updates = 7  # learners at different Adam steps
    stack = copy.deepcopy(one)
    rng = np.random.default_rng(0)
    for _ in range(12):
        bs = _batches(rng, 3)
        td1 = [a.update(b)["td_errors"] for a, b in zip(one, bs)]
        td2 = stacked_update(stack, bs)
        assert all(np.array_equal(x, y) for x, y in zip(td1, td2))
    for a, b in zip(one, stack):
        assert np.array_equal(a.net.theta, b.net.theta) and np.array_equal(a.target, b.target)
        assert np.array_equal(a.m, b.m) and np.array_equal(a.v, b.v) and a.n_updates == b.n_updates
    assert np.abs(one[0].net.theta - make_q_agent(0, env.observation_space, 4, d).net.theta).max() > 1e-3  # it did learn


def _hrl_run(**fields):
    from madrep.train.agent import build_agent, make_world, region_function

    env = make_world("FourRooms-v0")
    cfg = AgentConfig(agent="hrl", partition="known", steps=1500, batch_size=32, hidden=(32, 32), **fields)
    agent = build_agent("hrl", env, cfg, 0, region_function("known", env)[0])
    rows: list[tuple[int, float, int]] = []
    agent.learn(env, cfg.steps, lambda s, r, n: rows.append((s, r, n)), seed=0)
    return agent, rows


def test_stacked_workers_and_observation_table_change_no_number():
    fast, rows_fast = _hrl_run(worker_stack=True, worker_obs_table=True)
    slow, rows_slow = _hrl_run(worker_stack=False, worker_obs_table=False)
    assert rows_fast == rows_slow and len(rows_fast) > 5
    assert fast.workers.n_updates == slow.workers.n_updates > 500
    assert fast.workers.workers.keys() == slow.workers.workers.keys()
    for k, w in fast.workers.workers.items():
        assert np.array_equal(w.agent.net.theta, slow.workers.workers[k].agent.net.theta)
    t = fast.workers.table  # one row per distinct observation: FourRooms has 104 cells
    assert slow.workers.table is None and 20 < len(t.index) <= 104
    assert next(iter(fast.workers.workers.values())).buffer.obs.dtype == np.int64


def test_worker_epsilon_decays_once_per_gradient_step():
    per_update, _ = _hrl_run(worker_eps_per="update")
    per_step, _ = _hrl_run(worker_eps_per="step")
    n = per_update.workers.n_updates
    assert 500 < n != 1500  # one per gradient step of any worker, not per env step
    assert per_update.workers.explore.eps == pytest.approx(max(0.01, 0.9998 ** n), rel=1e-9)
    assert per_step.workers.explore.eps == pytest.approx(0.9998 ** 1500, rel=1e-9)
