"""InvariantHRL (thesis ch. 5): region / option discovery, eqs. 5.1 and 5.2, the count bonus, SIL-EXP, sparse worlds."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from madrep.agents.configs import AgentConfig

torch.set_num_threads(1)  # small MLPs: one thread is fastest (and the machine is shared)

# a 5x5 room split by a wall at x = 3 (rows 1-2): with d = 3 the regions are (0,0) x,y in 1..2,
# (1,0) x 3..5 y 1..2, (0,1) x 1..2 y 3..5, (1,1) x 3..5 y 3..5; (0,0) and (1,0) do not touch
HAND = ("#######",
        "#S.#..#",
        "#..#..#",
        "#.....#",
        "#.....#",
        "#....K#",
        "#######")


def hand_world(**kw):
    from madrep.envs.grid import GridWorld
    from madrep.envs.layout import GridSpec

    return GridWorld(GridSpec(HAND, items=((5, 5),), max_steps=100, item_reward=1.0, **kw))


def light(**kw) -> AgentConfig:
    return AgentConfig(**{"agent": "invariant-hrl", "steps": 3000, "cell": 3, "hidden": (32, 32), "sil_batch": 64, "inv_sil_updates": 1, **kw})


def test_grid_compression_and_abstract_state():
    from madrep.agents.hrl.invariant import abstract_state, grid_region

    assert grid_region(np.array([7.0, 2.0, 1.0]), 4) == (1, 0)
    assert abstract_state(np.array([10.0, 10.0, 2.0], np.float32), 4) == ((2, 2), (2,))
    assert abstract_state(np.array([3.0, 5.0]), 3) == ((1, 1), ())


def test_region_and_option_discovery_on_a_hand_made_grid():
    from madrep.agents.hrl.invariant import InvariantHRL

    env = hand_world()
    agent = InvariantHRL.create(env, light(steps=1500, inv_sil_updates=0), 0)  # discovery only: no SIL steps
    agent.learn(env, 1500, None, seed=0)
    m = agent.smdp
    assert sorted(m.regions) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    assert sorted(m.region_opt) == [((0, 0), (0, 1)), ((0, 1), (0, 0)), ((0, 1), (1, 1)), ((1, 0), (1, 1)), ((1, 1), (0, 1)), ((1, 1), (1, 0))]
    assert sorted(m.task_opt) == [((1, 1), (0,), (1,))]  # picking up the key at (5, 5), inside region (1, 1)
    assert sorted(m.explore_of) == sorted(m.regions)
    assert set(agent.workers.agents) == set(m.region_opt.values()) | set(m.task_opt.values())  # one SIL worker per option
    assert m.available((1, 1), (0,)) == [m.explore_of[(1, 1)], *m.of_region[(1, 1)], m.task_opt[((1, 1), (0,), (1,))]]
    assert len(m.available((1, 1), (1,))) == 3  # the task option applies only in task state (0,)
    g = agent.option_graph()
    assert len(g["regions"]) == 4 and len(g["options"]) == 4 + 6 + 1 and len(g["edges"]) == 6
    agent.new_task()  # transfer: regions and region options stay, task options and the manager go
    assert len(m.region_opt) == 6 and not m.task_opt and not agent.q and len(agent.workers.agents) == 6


def test_option_reward_and_controllability_by_hand():
    from madrep.agents.hrl.invariant_workers import SUCCESS, TIMEOUT, WRONG, controllability, option_reward

    assert [option_reward(o) for o in (SUCCESS, WRONG, TIMEOUT, "neutral", "cut")] == [1.0, -0.1, -0.1, 0.0, 0.0]  # eq. 5.1
    assert controllability([True, False, True, True]) == 0.75  # eq. 5.2: G = 3 of K = 4
    assert controllability([True] * 7 + [False] * 3 + [True] * 5, k=10) == 0.7  # only the first K = 10 count
    assert controllability([]) == 0.0
    # a lost life before K options followed: the options that never ran count as failures (K = 10 fixed, the thesis)
    assert controllability([True, True, False], k=10, lost=True) == 0.2  # a fall through two regions, then death
    assert controllability([True, True, False], k=10) == pytest.approx(2 / 3)  # the time limit / the goal: K = 3 followed
    assert controllability([True] * 12, k=10, lost=True) == 1.0 and controllability([], lost=True) == 0.0


def test_controllability_on_a_scripted_option_sequence():
    """eq. 5.2 inside the agent: a successful region option is finished K options later with ρ = G / K."""
    from madrep.agents.hrl.invariant import InvariantHRL
    from madrep.agents.hrl.invariant_workers import Trajectory

    env = hand_world()
    agent = InvariantHRL.create(env, light(controllability=True, controllability_k=3), 0)
    done: list[tuple[int, str, float]] = []
    agent.workers.finish = lambda o, traj, outcome, rho=0.0: done.append((o, outcome, round(rho, 6)))
    agent.workers.relabel = lambda o, traj: None

    def traj() -> Trajectory:
        t = Trajectory()
        t.add(np.zeros(3, np.float32), 0, 0.0, np.zeros(3, np.float32))
        return t

    A, B, C = ((0, 0), (0,)), ((0, 1), (0,)), ((1, 1), (0,))
    m = agent.smdp
    m.add_region(A[0])
    agent.end_option(m.explore_of[A[0]], traj(), A, B, 0.0, 1.0, False, False)  # discovers o_{A,B}
    agent.end_option(m.explore_of[B[0]], traj(), B, A, 0.0, 1.0, False, False)  # discovers o_{B,A}
    ab, ba = m.region_opt[(A[0], B[0])], m.region_opt[(B[0], A[0])]
    assert agent.end_option(ab, traj(), A, B, 0.0, 1.0, False, False) == "success"  # pending: needs 3 more options
    assert agent.end_option(ba, traj(), B, A, 0.0, 1.0, False, False) == "success"  # 1st after o_{A,B}: success
    assert agent.end_option(ab, traj(), A, C, 0.0, 1.0, False, False) == "wrong"  # 2nd: lands in C, not B
    assert done == [(ab, "wrong", 0.0)]
    assert agent.end_option(m.explore_of[C[0]], traj(), C, C, 0.0, 1.0, False, True) == "timeout"  # 3rd: time-out
    assert done[-1] == (ab, "success", round(1 / 3, 6))  # G = 1 of K = 3
    agent._resolve(0)  # episode end: o_{B,A} had 2 options after it, both failed
    assert done[-1] == (ba, "success", 0.0) and not agent.pending


def test_controllability_at_a_lost_life_inside_learn():
    """Eq. 5.2 at the episode's end in ``learn``: o_{(0,0),(1,0)} succeeds, one more region option succeeds, and the
    episode ends. A lost life: the missing options fail, ρ = 1/K (``inv_rho_end`` 'fail'), 1/2 with 'followed'; the
    goal reached: K = the options that followed, ρ = 2/2."""
    import gymnasium as gym

    from madrep.agents.hrl.invariant import InvariantHRL

    class Corridor(gym.Env):  # x moves one cell right a step whatever the action; the third step ends the episode
        observation_space = gym.spaces.Box(0.0, 10.0, (3,), np.float32)
        action_space = gym.spaces.Discrete(2)

        def __init__(self, goal: bool) -> None:
            self.goal, self.x = goal, 0

        def reset(self, *, seed=None, options=None):
            self.x = 0
            return np.zeros(3, np.float32), {}

        def step(self, a):
            self.x += 1
            end = self.x == 3
            got = end and self.goal  # the goal changes the task state; a lost life leaves the agent where it was
            return np.array([min(self.x, 2), 0, float(got)], np.float32), float(got), end, False, {}

    for goal, end, want in ((False, "fail", 0.25), (False, "followed", 0.5), (True, "fail", 1.0)):
        env = Corridor(goal)
        agent = InvariantHRL.create(env, light(controllability=True, controllability_k=4, cell=1, inv_rho_end=end), 0)
        agent.get_option = lambda x, greedy=False: agent.smdp.available(*x)[-1]  # the newest option: a region one once found
        rhos: list[tuple] = []
        finish = agent.workers.finish
        agent.workers.finish = lambda o, traj, outcome, rho=0.0: (rhos.append((agent.smdp.kind[o], agent.smdp.src[o], outcome, rho)),
                                                                  finish(o, traj, outcome, rho))
        agent.learn(env, 6)  # episode 1 explores (0,0) -> (1,0) -> (2,0) -> its end; episode 2 runs the region options
        got = {src: rho for kind, src, outcome, rho in rhos if kind == "region" and outcome == "success"}
        assert got == {(0, 0): pytest.approx(want), (1, 0): pytest.approx(0.0 if not goal else 1.0)}, (goal, end, rhos)


def test_region_option_success_by_hand():
    from madrep.eval.agents import region_option_success

    g = {"options": [{"kind": "region", "outcomes": {"success": 3, "wrong": 1}}, {"kind": "region", "outcomes": {"timeout": 4}},
                     {"kind": "explore", "outcomes": {"success": 50}}, {"kind": "task", "outcomes": {"wrong": 9}}]}
    assert region_option_success(g) == 0.375  # 3 of the 8 region-option runs; exploration and task options left out
    assert region_option_success({"options": [{"kind": "region", "id": 0}]}) is None  # a run made before outcomes were kept


def test_manager_smdp_q_learning_step():
    from madrep.agents.hrl.invariant import InvariantHRL

    env = hand_world()
    agent = InvariantHRL.create(env, light(inv_q_lr=0.5), 0)
    A, B = ((0, 0), (0,)), ((0, 1), (0,))
    agent.smdp.add_region(A[0])
    agent.smdp.add_region(B[0])
    eb = agent.smdp.explore_of[B[0]]
    agent.q[B] = {eb: 2.0}
    agent.update_manager(A, 0, 1.0, 0.9 ** 3, B, False)  # Q ← 0 + 0.5 (1 + γ^3 · 2 − 0)
    assert agent.q[A][0] == pytest.approx(0.5 * (1 + 0.729 * 2))
    agent.update_manager(A, 0, 1.0, 0.9 ** 3, B, True)  # terminal: no bootstrap
    assert agent.q[A][0] == pytest.approx(0.5 * (1 + 0.729 * 2) + 0.5 * (1 - 0.5 * (1 + 0.729 * 2)))


def test_count_bonus_values():
    from madrep.agents.hrl.invariant_workers import SILWorkers, Trajectory
    from madrep.agents.sil import VisitCounts, count_bonus

    assert count_bonus(np.array([1, 4, 25]), 0.2) == pytest.approx([0.2, 0.1, 0.04])  # β / √N(s)
    c = VisitCounts(0.2)
    a, b = np.array([1.0, 1.0, 0.0], np.float32), np.array([2.0, 1.0, 0.0], np.float32)
    assert [c.visit(a), c.visit(a), c.visit(b), c.visit(a)] == pytest.approx([0.2, 0.2 / np.sqrt(2), 0.2, 0.2 / np.sqrt(3)])
    t = Trajectory()
    for bonus in (0.2, 0.1):
        t.add(a, 0, bonus, b)
    w = SILWorkers(hand_world().observation_space, 4, light(), 0)
    assert w._rewards(t, "success", 0.5).tolist() == pytest.approx([0.2, 0.1 + 1.0 + 0.5])  # bonus + eq. 5.1 + ρ
    assert w._rewards(t, "timeout", 0.5).tolist() == pytest.approx([0.2, 0.1 - 0.1])


def test_returns_are_the_loops():
    from madrep.agents.sil import discounted_returns, n_step_returns

    r, v = np.array([0.0, 0.0, 1.0, 0.0, 2.0]), np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    assert discounted_returns(r, 0.9, 0.5) == pytest.approx([2.417445, 2.68605, 2.9845, 2.205, 2.45], rel=1e-5)
    assert n_step_returns(r, v, 0.9, 2, 0.7) == pytest.approx([0.162, 1.143, 1.324, 2.367, 2.63], rel=1e-5)


def test_sparse_key_door_treasure():
    import madrep.envs as E
    from madrep.errors import BadInput

    for sparse, item in ((False, 1.0), (True, 0.0)):
        env = E.make("KeyDoorTreasure1-v0", sparse=sparse).unwrapped
        assert env.move(np.array([9, 2, 0]), np.int64(3))[1] == item  # the key
        assert env.move(np.array([10, 9, 2]), np.int64(1))[1] == 1.0  # the treasure, always
    with pytest.raises(BadInput, match="sparse must be true or false"):
        E.make("KeyDoorTreasure2-v0", sparse="yes")


TINY = ("#########",  # key, door, treasure: the door opens with the key, the treasure ends the episode
        "#S..#...#",
        "#...D...#",
        "#K..#..T#",
        "#########")


def test_invariant_hrl_reaches_the_treasure_of_a_tiny_sparse_task():
    """Key, door, treasure, +1 only at the treasure (cell 2: the key is a task option of region (0, 1), the
    door is entered with a region change, the treasure is a task option of region (3, 1)); in 1500 steps
    invariant-hrl goes from a random walk over options to the treasure on every one of its last 10 episodes.
    (Flat SIL solves this small task too: 224 treasures in 4000 steps against invariant-hrl's 64; not asserted.)"""
    from madrep.agents.hrl.invariant import InvariantHRL
    from madrep.envs.grid import GridWorld
    from madrep.envs.layout import GridSpec

    env = GridWorld(GridSpec(TINY, items=((1, 3), (4, 2), (7, 3)), goal=(7, 3), max_steps=100))
    rets, lens = [], []
    agent = InvariantHRL.create(env, light(cell=2, steps=1500), 0)
    agent.learn(env, 1500, lambda s, r, n: (rets.append(r), lens.append(n)), seed=0)
    r, n = np.array(rets), np.array(lens)
    assert r[:10].mean() <= 0.6 and r[-10:].mean() >= 0.9, r.tolist()
    assert n[-10:].mean() < 0.75 * n[:10].mean(), n.tolist()
    assert sorted(agent.smdp.task_opt) == [((0, 1), (0,), (1,)), ((3, 1), (2,), (3,))]


def test_train_agent_runs_invariant_hrl_with_transfer_and_sil_exp(tmp_path, capsys):
    from _partition_helpers import one_line_error

    from madrep.eval.agents import evaluate_agents
    from madrep.load import load_agent_run
    from madrep.train.agent import train_agent

    cfg = dict(steps=600, seed=0, hidden=(32, 32), sil_batch=64, inv_sil_updates=1)
    a = train_agent("KeyDoorTreasure2-v0", tmp_path / "inv", AgentConfig(agent="invariant-hrl", transfer="KeyDoorTreasure1-v0", task_steps=300,
                                                                       controllability=True, **cfg), env_kwargs={"sparse": True})
    b = train_agent("KeyDoorTreasure1-v0", tmp_path / "exp", AgentConfig(agent="sil-exp", **cfg), env_kwargs={"sparse": True})
    ra, rb = load_agent_run(a.path), load_agent_run(b.path)
    assert ra.agent == "invariant-hrl-co+transfer" and rb.agent == "sil-exp"
    assert ra.summary["total_env_steps"] == 900 and ra.summary["task_steps"] == 300 and len(ra.curve["step"]) == 2  # 300-step episodes
    kinds = {o["kind"] for o in ra.option_graph["options"]}
    assert "explore" in kinds and "region" in kinds and ra.summary["n_regions"] >= 2
    rep = evaluate_agents([str(a.path), str(b.path)], None)
    assert set(rep) == {"invariant-hrl-co+transfer@KeyDoorTreasure2-v0", "sil-exp@KeyDoorTreasure1-v0"}
    ends = [o["outcomes"] for o in ra.option_graph["options"] if o["kind"] == "region"]  # how each option's runs ended
    runs, wins = sum(sum(e.values()) for e in ends), sum(e.get("success", 0) for e in ends)
    assert runs > 0 and 0 < wins < runs
    inv = rep["invariant-hrl-co+transfer@KeyDoorTreasure2-v0"]
    assert inv["region_option_success"] == pytest.approx(wins / runs, abs=1e-4) == inv["region_option_success_per_seed"][0]
    assert rep["sil-exp@KeyDoorTreasure1-v0"]["region_option_success"] is None
    err = one_line_error(capsys, ["train-agent", "--agent", "sil", "--transfer", "KeyDoorTreasure1-v0", "--env", "KeyDoorTreasure2-v0",
                                  "--steps", "10", "--out", str(tmp_path / "x")])
    assert "--transfer" in err


def test_visit_ties_pick_the_least_visited_target():
    """manager_ties='visits': among equal Q the manager picks the option whose target abstract state has the fewest
    env steps; once Q differs the values decide; 'random' draws among all tied options."""
    from madrep.agents.hrl.invariant import InvariantHRL

    env = hand_world()
    agent = InvariantHRL.create(env, light(manager_ties="visits", inv_eps=(0.0, 0.0)), 0)
    m, x = agent.smdp, ((0, 0), (0,))
    for z in ((0, 0), (0, 1), (1, 0)):
        m.add_region(z)
    right, down = m.add_region_option((0, 0), (1, 0))[0], m.add_region_option((0, 0), (0, 1))[0]
    key = m.add_task_option((0, 0), (0,), (1,))[0]
    agent.visits = {((0, 0), (0,)): 50, ((1, 0), (0,)): 7, ((0, 1), (0,)): 3, ((0, 0), (1,)): 9}
    assert {agent.get_option(x) for _ in range(20)} == {down}  # target ((0, 1), (0,)): 3 steps
    agent.visits[((0, 0), (1,))] = 0
    assert {agent.get_option(x) for _ in range(20)} == {key}  # (z, s') never visited
    agent.q[x] = {right: 0.5}
    assert {agent.get_option(x) for _ in range(20)} == {right}  # values first
    agent.cfg.manager_ties, agent.q = "random", {}
    assert {agent.get_option(x) for _ in range(60)} == {m.explore_of[(0, 0)], right, down, key}


def test_sil_replay_returns_with_or_without_the_count_bonus():
    """inv_sil_returns: 'bonus' stores the returns of eq. 5.1 + β/√N(s'), 'option' those of eq. 5.1 alone
    (the A2C step sees the bonus either way)."""
    from madrep.agents.hrl.invariant_workers import SILWorkers, Trajectory
    from madrep.agents.sil import discounted_returns

    a, b = np.array([1.0, 1.0, 0.0], np.float32), np.array([2.0, 1.0, 0.0], np.float32)
    for mode, rewards in (("bonus", [0.2, 0.1 + 1.0]), ("option", [0.0, 1.0])):
        t = Trajectory()
        for bonus in (0.2, 0.1):
            t.add(a, 0, bonus, b)
        w = SILWorkers(hand_world().observation_space, 4, light(inv_sil_returns=mode), 0)
        w.add(0)
        w.finish(0, t, "success")
        buf = w.agents[0].buffer
        assert len(buf) == 2
        assert buf.rewards[:2] == pytest.approx(discounted_returns(np.array(rewards), 0.95))
    assert discounted_returns(np.array([0.0, 1.0]), 0.95).tolist() == pytest.approx([0.95, 1.0])


def test_new_task_resets_the_visit_counts_unless_kept():
    from madrep.agents.hrl.invariant import InvariantHRL

    env = hand_world()
    for keep, left in ((False, 0), (True, 2)):
        agent = InvariantHRL.create(env, light(inv_keep_visits=keep), 0)
        agent.visits = {((0, 0), (0,)): 5, ((1, 1), (0,)): 1}
        agent.new_task()
        assert len(agent.visits) == left


def test_manager_count_bonus_values_and_its_q_step():
    from madrep.agents.hrl.invariant import InvariantHRL
    from madrep.agents.hrl.invariant_workers import Trajectory

    env = hand_world()
    off = InvariantHRL.create(env, light(), 0)
    assert off.manager_bonus(((0, 1), (0,)), False) == 0.0 and not off.arrivals  # default: off, nothing counted
    agent = InvariantHRL.create(env, light(inv_manager_bonus=0.2), 0)
    B = ((0, 1), (0,))
    assert [agent.manager_bonus(B, False) for _ in range(4)] == pytest.approx([0.2, 0.2 / 2 ** 0.5, 0.2 / 3 ** 0.5, 0.1])
    assert agent.manager_bonus(B, True) == 0.0 and agent.arrivals[B] == 4  # a terminal step: no bonus, not counted
    A, C = ((0, 0), (0,)), ((1, 1), (0,))
    agent.smdp.add_region(A[0])
    e = agent.smdp.explore_of[A[0]]
    traj = Trajectory()
    traj.add(np.array([1.0, 1.0, 0.0], np.float32), 0, 0.0, np.array([1.0, 3.0, 0.0], np.float32))
    agent.end_option(e, traj, A, C, 0.0, 0.9 ** 2, False, False)  # first end in C: Q ← 0.5 (0 + γ^2 · 0.2)
    assert agent.q[A][e] == pytest.approx(0.5 * 0.81 * 0.2)
    agent.new_task()
    assert agent.arrivals == {}
