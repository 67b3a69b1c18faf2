"""The numpy fast paths of the SIL workers (issue 14's profiling): the same numbers as the plain code."""
from __future__ import annotations

import numpy as np
import pytest

from madrep.agents.configs import AgentConfig


@pytest.fixture(scope="module")
def features():
    from gymnasium import spaces

    from madrep.agents.sil import make_actor_critic

    box = spaces.Box(np.array([0.0, 128.0, 0.0], np.float32), np.array([160.0, 256.0, 1.0], np.float32))
    return make_actor_critic(box, 18, AgentConfig(agent="invariant-hrl"), 0).net.features


@pytest.mark.parametrize("batch", [1, 7, 64, 65, 512])
@pytest.mark.parametrize("grid", [True, False])
def test_numpy_input_features_equal_the_shared_map(features, batch, grid):
    from madrep.agents.numpy_q import numpy_input_features
    from madrep.models.encoders import input_features

    f = features
    x = np.random.default_rng(batch).uniform([0, 128, 0], [160, 256, 1], (batch, 3))
    x = (np.round(x) if grid else x).astype(np.float32)
    ref = input_features(x, f["mean"], f["std"], f["live"], (f["centres"], f["width"]), np)
    new = numpy_input_features(x, f)
    assert new.shape == (batch, 3 + 3 * 32) and new.dtype == np.float32
    assert np.array_equal(new, ref)  # bit for bit, so a run's numbers do not change


def test_distinct_values_match_np_unique():
    from madrep.agents.numpy_q import _distinct

    for col in (np.array([5.0, 3.0, 5.0, 150.0, 3.0], np.float32), np.array([0.5, 0.25, 0.5], np.float32)):
        v, inv = _distinct(col)
        rv, rinv = np.unique(col, return_inverse=True)
        assert np.array_equal(v, rv) and np.array_equal(inv.ravel(), rinv.ravel()) and np.array_equal(v[inv], col)


def test_sil_act_draws_the_same_actions_as_rng_choice():
    from gymnasium import spaces

    from madrep.agents.sil import SILAgent, make_actor_critic

    box = spaces.Box(np.zeros(2, np.float32), np.full(2, 10.0, np.float32))
    cfg = AgentConfig(agent="invariant-hrl", hidden=(16, 16))
    agent = SILAgent(make_actor_critic(box, 5, cfg, 3), cfg, box, 3)
    ref = np.random.default_rng([3, 17])
    obs = np.random.default_rng(0).uniform(0, 10, (300, 2)).astype(np.float32)
    got, want = [], []
    for o in obs:
        _, p = agent.ac.act_probs(o[None])
        want.append(int(ref.choice(5, p=p / p.sum())))
        got.append(agent.act(o))
    assert got == want and len(set(got)) == 5
