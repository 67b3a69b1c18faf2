"""Skill-SMDP (thesis ch. 7): the tables per state id, Refine C, the calibrated threshold, option goals,
training rounds, the SMDP update, reproducibility."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from madrep.agents.configs import AgentConfig


def _agent(steps: int = 600, env_id: str = "KeyDoorGridWorld-v0", **kw):
    from madrep.agents.skill_smdp import SkillSMDP
    from madrep.runs import set_threads
    from madrep.train.agent import make_world

    set_threads(1)
    cfg = AgentConfig(agent="skill-smdp", steps=steps, seed=0, learning_starts=50, option_updates=5, **kw)
    env = make_world(env_id)
    ag = SkillSMDP.create(env, cfg, 0)
    episodes: list[tuple[int, float, int]] = []
    ag.learn(env, steps, lambda s, r, n: episodes.append((s, r, n)), seed=0)
    return ag, cfg, episodes


def test_smdp_q_update_by_hand():
    from madrep.agents.skill_smdp import smdp_q_update

    q = np.zeros((2, 5))
    q[0, 4] = 0.5
    # an option of tau = 3 steps, rewards 0, 0, 1: R = 0.81, gamma^tau = 0.729, max Q(s') = 2
    td = smdp_q_update(q, 0, 4, ret=0.81, discount=0.729, v_next=2.0, lr=0.1)
    assert td == pytest.approx(0.81 + 1.458 - 0.5)
    assert q[0, 4] == pytest.approx(0.5 + 0.1 * 1.768)
    smdp_q_update(q, 1, 2, ret=1.0, discount=0.99, v_next=0.0, lr=0.5)  # a primitive action into a terminal state
    assert q[1, 2] == pytest.approx(0.5)


def test_tables_match_the_networks_and_refine_covers():
    ag, cfg, _ = _agent()
    codes = np.array(ag.order)
    assert ag.seen.sum() == len(codes) == len(set(codes.tolist()))
    n = len(ag.centroids)
    assert n >= 2
    d = ag.mad.distances(ag.mad.embed(np.stack(ag.centroids)), ag.mad.embed(ag.code_obs[codes]))
    np.testing.assert_allclose(ag.dist[:n, codes], d, rtol=1e-5, atol=1e-5)
    assert (ag.region_of[codes] == d.argmin(0)).all()  # eq. 7.13 from the table
    # Refine C after the last retraining: no visited state is farther than d_t from every centroid
    assert ag.dmin[codes].max() <= ag.threshold + 1e-9
    # the option policies' table is the option network's greedy action
    feat = ag.features(torch.as_tensor(ag.code_obs[codes])).detach().numpy()  # features(s) per visited state
    fc = ag.features(torch.as_tensor(np.stack(ag.centroids))).detach().numpy()
    x = np.concatenate([np.repeat(feat, n, 0), np.tile(fc, (len(codes), 1))], 1)
    greedy = ag.gq.net.forward(x)[0].argmax(1).reshape(len(codes), n)
    assert (ag.pi[codes, :n] == greedy).all()
    # the centroids are visited states, each its own region
    assert (ag.region_of[np.array(ag.cent_code)] == np.arange(n)).all()


def test_threshold_unit_step_is_the_learned_step():
    ag, cfg, _ = _agent(threshold=5.0)
    assert cfg.threshold_unit == "step" and ag.unit != 1.0
    assert ag.threshold == pytest.approx(5.0 * ag.unit)
    # the unit is the mean learned d_MAD over the dataset's transitions (all of them: fewer than 1024 here)
    i = np.flatnonzero(ag.mad.end[: ag.mad.size] > np.arange(ag.mad.size))
    z0, z1 = ag.mad.embed(ag.mad.obs[i]), ag.mad.embed(ag.mad.obs[i + 1])
    assert len(i) <= 1024 and ag.mad.one_step() == pytest.approx(float(ag.mad.net.head(z0, z1).mean()), rel=1e-5)
    raw, _, _ = _agent(threshold=5.0, threshold_unit="learned")
    assert raw.threshold == 5.0


def test_option_goal_region_or_centroid():
    ag, _, _ = _agent(300)
    ag._link(0, 1)
    k = ag.pairs[(0, 1)]
    c1 = ag.cent_code[1]
    other = next(c for c in ag.order if ag.region_of[c] == 1 and c != c1) if (ag.region_of[np.array(ag.order)] == 1).sum() > 1 else None
    assert ag.reached(k, c1, 1)
    if other is not None:
        assert not ag.reached(k, other, 1)  # centroid goal: its region is not enough
        ag.cfg.option_goal = "region"
        assert ag.reached(k, other, 1) and not ag.reached(k, c1, 0)


def test_training_rounds_every_n_steps(monkeypatch):
    from madrep.agents.online_mad import OnlineMAD

    calls: list[int] = []
    orig = OnlineMAD.train
    monkeypatch.setattr(OnlineMAD, "train", lambda self, updates: (calls.append(updates), orig(self, updates))[1])
    _, _, eps = _agent(600, train_every=200, mad_updates=3)
    assert len(eps) == 6 and calls == [3, 3, 3]  # 100-step episodes: a round after episodes 2, 4, 6
    calls.clear()
    _agent(600, train_every=1, mad_updates=2)
    assert calls == [2] * 6  # Alg. 7.1: after every episode


def test_same_seed_same_run():
    a, _, ea = _agent(400)
    b, _, eb = _agent(400)
    assert ea == eb and a.cent_code == b.cent_code and np.array_equal(a.q, b.q) and a.option_runs.tolist() == b.option_runs.tolist()


def test_refine_farthest_covers_and_rederives_options():
    ag, _, _ = _agent(600, refine="farthest")
    codes = np.array(ag.order)
    assert ag.cent_code[0] == codes[0]  # the initial state stays the first centroid
    assert ag.dmin[codes].max() <= ag.threshold + 1e-9 and len(ag.centroids) >= 2
    # after the last refine, O = the distinct region changes (g(s), g(s')) of the stored transitions (new ones only added since)
    src, dst = ag.region_of[ag.b_code[: ag.b_size]], ag.region_of[ag.b_next[: ag.b_size]]
    seen = {(int(a), int(b)) for a, b in zip(src, dst) if a != b}
    assert seen == set(ag.pairs) and len(ag.opt_src) == len(seen)


def test_intra_option_update_by_hand():
    from madrep.agents.intra_option import intra_option_q_update

    q = np.zeros((3, 4))  # 2 primitive actions, then options 0 and 1 in columns 2, 3
    q[1, 2] = 0.4  # Q(s', o_0)
    # s=0 --a=1--> s'=1, r=0, V(s')=0.5; o_0 takes a=1 in s and continues in s'; o_1 takes a=0 (not consistent)
    intra_option_q_update(q, np.array([0]), np.array([1]), np.array([0.0]), np.array([1]), np.array([False]), np.array([0.5]),
                          np.array([[1, 0]]), np.array([[False, True]]), 2, lr=0.5, gamma=0.9)
    assert q[0, 1] == pytest.approx(0.5 * 0.9 * 0.5)  # Q(s, a) += α [r + γ V(s') − Q(s, a)]
    assert q[0, 2] == pytest.approx(0.5 * 0.9 * 0.4)  # Q(s, o_0) += α [r + γ Q(s', o_0) − Q(s, o_0)]
    assert q[0, 3] == 0.0 and q[0, 0] == 0.0
    # o_1 takes a=1 and ends in s': U = V(s'); the primitive row off; a terminal s' bootstraps nothing
    intra_option_q_update(q, np.array([2, 2]), np.array([1, 0]), np.array([0.0, 1.0]), np.array([1, 0]), np.array([False, True]),
                          np.array([0.5, 0.7]), np.array([[0, 1], [0, 1]]), np.array([[False, True], [True, True]]), 2,
                          lr=0.5, gamma=0.9, primitive=np.array([False, True]))
    assert q[2, 1] == 0.0 and q[2, 3] == pytest.approx(0.5 * 0.9 * 0.5)
    assert q[2, 0] == pytest.approx(0.5) and q[2, 2] == pytest.approx(0.5)  # r = 1 into a terminal state; o_0 takes a=0 there


def test_replay_propagates_stored_values():
    ag, cfg, _ = _agent(300, q_replay=0)
    c = np.array(ag.order[:3])  # a hand-made chain of stored transitions c0 -> c1 -> c2 (terminal, r = 1)
    ag.b_code[:2], ag.b_act[:2], ag.b_next[:2], ag.b_rew[:2], ag.b_term[:2] = c[:2], [0, 1], c[1:], [0.0, 1.0], [False, True]
    ag.b_size = 2
    ag.q[:] = 0.0
    ag.replay_q(100)  # 100 batches of 128 draws: each holds both transitions, each updated once per batch (α = 0.1)
    q0 = q1 = 0.0
    for _ in range(100):  # Q(c0, 0) += α [γ max_b Q(c1, b) − Q(c0, 0)], Q(c1, 1) += α [1 − Q(c1, 1)], targets before the writes
        q0, q1 = q0 + 0.1 * (cfg.q_gamma * q1 - q0), q1 + 0.1 * (1.0 - q1)
    assert ag.q[c[1], 1] == pytest.approx(q1, rel=1e-12) and q1 == pytest.approx(1 - 0.9 ** 100)
    assert ag.q[c[0], 0] == pytest.approx(q0, rel=1e-12) and q0 > 0.98
    assert np.count_nonzero(ag.q) == 2  # --intra-option primitive: the options' columns untouched


def test_visits_ties_pick_the_least_visited_target():
    ag, cfg, _ = _agent(300)
    assert cfg.smdp_ties == "visits"  # the default
    ag._link(0, 1)
    ag._link(0, 2) if len(ag.centroids) > 2 else None
    code = ag.cent_code[0]
    cols = ag.available(0)
    ag.q[code] = 0.0
    ag.eps = 0.0
    ag.code_steps[:] = 100.0
    ag.code_steps[ag.seen & (ag.region_of == 1)] = 0.0  # region 1 holds the fewest env steps: o_{0,1} wins every tie
    steps = np.bincount(ag.region_of[ag.seen], weights=ag.code_steps[ag.seen], minlength=len(ag.centroids))
    assert steps[1] == steps.min() < steps[0]
    k = ag.pairs[(0, 1)]
    assert all(ag._choose(code, 0, False) == ag.n_actions + k for _ in range(20))
    ag.q[code, 2] = 1e-3  # values decide before counts; the final greedy policy breaks ties at random
    assert ag._choose(code, 0, False) == 2 and len(cols) > 4
    ag.q[code] = 0.0
    assert len({ag._choose(code, 0, True) for _ in range(60)}) > 1
