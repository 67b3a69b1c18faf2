"""The numpy SIL actor-critic (madrep.agents.numpy_ac): eq. 2.38 by hand, the same steps as the torch path."""
import numpy as np
import pytest

from madrep.agents.configs import AgentConfig


def test_sil_loss_np_by_hand():
    from madrep.agents.numpy_ac import sil_loss_np

    loss, adv = sil_loss_np(np.log(np.array([0.5, 0.25], np.float32)), np.array([0.2, 1.0], np.float32), np.array([1.0, 0.5], np.float32),
                            np.ones(2, np.float32), 0.01)
    # as tests/test_hrl.py::test_sil_loss_by_hand: only R > V counts, (R - V)+ = 0.8
    assert adv.tolist() == pytest.approx([0.8, 0.0])
    assert loss == pytest.approx((np.log(2) * 0.8 + 0.0032) / 2, rel=1e-5)


def _pair(bins: int):
    from madrep.agents.sil import make_actor_critic
    from madrep.train.agent import make_world

    space = make_world("KeyDoorTreasure1-v0").observation_space
    cfg = dict(agent="sil", hidden=(16, 16), input_bins=bins, sil_lr=1e-2)
    return (make_actor_critic(space, 4, AgentConfig(**cfg), 3),
            make_actor_critic(space, 4, AgentConfig(**cfg, sil_backend="torch"), 3))


@pytest.mark.parametrize("bins", [0, 8])
def test_numpy_actor_critic_matches_torch(bins):
    """Same initial weights, and 6 A2C + 6 SIL steps (Adam, clip 0.5) give the same losses, (R - V)+ and outputs."""
    from madrep.agents.numpy_ac import NumpyActorCritic
    from madrep.agents.sil import TorchAC

    npy, tor = _pair(bins)
    assert isinstance(npy, NumpyActorCritic) and isinstance(tor, TorchAC)
    rng = np.random.default_rng(0)
    obs = np.c_[rng.integers(1, 12, (32, 2)), rng.integers(0, 3, (32, 1))].astype(np.float32)
    a, ret, w = rng.integers(0, 4, 32), (2 * rng.random(32)).astype(np.float32), rng.random(32).astype(np.float32)
    np.testing.assert_allclose(npy.policy_value(obs)[0], tor.policy_value(obs)[0], atol=1e-6)
    for _ in range(6):
        assert npy.a2c_step(obs, a, ret) == pytest.approx(tor.a2c_step(obs, a, ret), rel=1e-4)
        np.testing.assert_allclose(npy.sil_step(obs, a, ret, w), tor.sil_step(obs, a, ret, w), atol=1e-4)
    (ln, vn), (lt, vt) = npy.policy_value(obs), tor.policy_value(obs)
    np.testing.assert_allclose(ln, lt, atol=1e-4)
    np.testing.assert_allclose(vn, vt, atol=1e-4)
    assert np.abs(ln - _pair(bins)[0].policy_value(obs)[0]).max() > 1e-2  # the steps moved the policy


def test_sil_backends_learn_alike():
    """A short flat SIL run per backend: same seed, same number of episodes and the same first episodes (float
    rounding may split the runs later)."""
    from madrep.agents.sil import SILAgent
    from madrep.train.agent import make_world

    out = {}
    for backend in ("numpy", "torch"):
        env = make_world("KeyDoorTreasure1-v0", {"sparse": True})
        cfg = AgentConfig(agent="sil", steps=900, hidden=(16, 16), sil_batch=32, input_bins=0, sil_backend=backend)
        ag = SILAgent.create(env, cfg, 0)
        eps: list = []
        ag.learn(env, 900, lambda s, r, n: eps.append((s, r, n)), seed=0)
        out[backend] = eps
    assert out["numpy"][:2] == out["torch"][:2] and len(out["numpy"]) == len(out["torch"]) == 3
