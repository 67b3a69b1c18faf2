"""Hierarchical agents (thesis ch. 6, 7): SMDP value iteration, option graphs, HRL vs flat Q-learning, CLI."""
from __future__ import annotations

import json

import numpy as np
import pytest

from madrep.agents.configs import AgentConfig


def test_value_iteration_on_a_hand_built_smdp():
    from madrep.agents.hrl.smdp import EXPLORE, smdp_reward, value_iteration

    # regions 0 -> 1 -> 2 (terminal), a shortcut 0 -> 2 paying 0.5, an exploration option in 0
    src, dst = np.array([0, 1, 0, 0]), np.array([1, 2, 2, EXPLORE])
    r = smdp_reward(np.array([0.0, 3.0, 1.0, 0.0]), np.array([2, 3, 2, 0]))  # eq. 6.3: means 0, 1, 0.5, 0 (unseen)
    assert r.tolist() == [0.0, 1.0, 0.5, 0.0]
    q, v = value_iteration(src, dst, r, np.array([False, False, True]), 3, gamma=0.9)
    assert q == pytest.approx([0.9, 1.0, 0.5, 0.0])
    assert v == pytest.approx([0.9, 1.0, 0.0])


def test_task_smdp_grows_and_resets():
    from madrep.agents.hrl.smdp import TaskSMDP

    m = TaskSMDP()
    a, _ = m.region(7)
    b, new = m.region(("terminal", 3, 3, 0), terminal=True)
    k, _ = m.link(a, b)
    m.record(k, 1.0)
    assert new and m.n_options == 2 and m.plan(0.95)[k] == pytest.approx(1.0)
    m.reset_values()
    assert m.plan(0.95)[k] == 0.0 and m.graph()["edges"] == [[0, 1]]


def _region_adjacency(env_id: str) -> set[tuple[int, int]]:
    import madrep.envs as E

    env = E.make(env_id).unwrapped
    g = E.exact_mad(env_id)
    lab = env.room_labels(g.states)
    s, t = g.adjacency.nonzero()
    live = ~g.terminal[s] & ~g.terminal[t]
    return {(int(a), int(b)) for a, b in zip(lab[s[live]], lab[t[live]]) if a != b}


@pytest.fixture(scope="module")
def four_rooms_runs(tmp_path_factory):
    from madrep.train.agent import train_agent

    root = tmp_path_factory.mktemp("hrl")
    # 6000 steps: at 4000 one seed of three (0 with --worker-eps-per update, 1 with step) had not converged yet
    light = dict(steps=6000, seed=0, batch_size=32, hidden=(32, 32))
    hrl = train_agent("FourRooms-v0", root / "hrl", AgentConfig(agent="hrl", partition="known", **light))
    q = train_agent("FourRooms-v0", root / "q", AgentConfig(agent="q", **light))
    return hrl, q


def test_option_graph_matches_region_adjacency(four_rooms_runs):
    """Exploring (the manager's ε = 1, as in HRL-TRANSFER's pretraining), the discovered graph is the rooms' adjacency;
    the run that solves the task (fixture) finds a subset of it."""
    from madrep.train.agent import build_agent, make_world, region_function

    env = make_world("FourRooms-v0", {"random_start": True})  # episodes start in every room
    # the workers' ε per env step (the earlier default): which doorways a 2000-step walk crosses depends on the trajectory;
    # with --worker-eps-per update (the default) this seed's walk crosses 7 of the 8 (3000 steps: 6), still a subset
    cfg = AgentConfig(agent="hrl", partition="known", steps=2000, seed=0, batch_size=32, hidden=(32, 32), worker_eps_per="step")
    agent = build_agent("hrl", env, cfg, 0, region_function("known", env)[0])
    agent.explore_only = True
    agent.learn(env, 2000, seed=0)
    hrl, _ = four_rooms_runs
    solved = json.loads((hrl.path / "option_graph.json").read_text())
    for graph, exact in ((agent.option_graph(), True), (solved, False)):
        keys = {r["id"]: r["key"] for r in graph["regions"]}
        term = {r["id"] for r in graph["regions"] if r["terminal"]}
        found = {(keys[a], keys[b]) for a, b in graph["edges"] if b not in term}
        if exact:
            assert found == _region_adjacency("FourRooms-v0")  # the 8 directed doorways of the four rooms
            assert len(found) == 8
        else:  # how many doorways beyond its own path the solving run crosses depends on the trajectory, and so on
            # the CPU's numerics (seed 0: 6 on one machine, 4 on another)
            assert found <= _region_adjacency("FourRooms-v0") and len(term) == 1
            reach, frontier = {graph["regions"][0]["id"]}, [graph["regions"][0]["id"]]  # the start room's region comes first
            while frontier:
                a = frontier.pop()
                for b in {b for x, b in graph["edges"] if x == a} - reach:
                    reach.add(b)
                    frontier.append(b)
            assert term <= reach and len(found) >= 4  # a path of doorways both ways from the start room to the goal


def test_hrl_solves_four_rooms_where_flat_q_learning_does_not(four_rooms_runs):
    from madrep.load import load_agent_run

    hrl, q = (load_agent_run(r.path) for r in four_rooms_runs)
    assert hrl.curve["step"][-1] <= 6000 and q.curve["step"][-1] <= 6000
    assert hrl.curve["return"][-5:].mean() >= 0.8  # solved within 6000 steps (measured: seeds 0-2, the last 5 episodes all reach the goal)
    assert q.curve["return"].sum() == 0.0  # flat ε-greedy Q-learning never reaches the goal in the same budget


def test_eval_agents_report(four_rooms_runs, tmp_path, capsys):
    from _partition_helpers import one_line_error
    from madrep.cli import main

    hrl, q = four_rooms_runs
    rep = tmp_path / "r.json"
    assert main(["eval", "agents", str(hrl.path), str(q.path), "--report", str(rep), "--window", "5", "--plots", str(tmp_path / "p")]) == 0
    r = json.loads(rep.read_text())
    assert set(r) == {"hrl", "q"} and r["q"]["n_seeds_reached"] == 0 and r["q"]["steps_to_threshold"] == 6000
    assert r["hrl"]["n_seeds_reached"] == 1 and r["hrl"]["steps_to_threshold"] < 6000 and r["hrl"]["shortest_path_length"] == 20
    assert r["q"]["n_seeds_succeeded"] == 0 and r["q"]["first_success_per_seed"] == [None] and r["q"]["successes_per_seed"] == [0]
    first = r["hrl"]["first_success_per_seed"][0]  # one goal episode comes before a window of them
    assert r["hrl"]["n_seeds_succeeded"] == 1 and 0 < first <= r["hrl"]["steps_to_threshold"] and r["hrl"]["successes_per_seed"][0] >= 5
    assert (tmp_path / "p" / "curves.png").stat().st_size > 1000
    one = tmp_path / "one.json"
    assert main(["eval", "agents", str(q.path), "--report", str(one)]) == 0
    alone = json.loads(one.read_text())
    assert alone["n_seeds"] == 1  # one agent: flat report
    # q never got a return above 0 here: the threshold (0.9 x the best return) is undefined, nothing reached it
    assert alone["final_mean_return"] == 0.0 and alone["n_seeds_reached"] == 0 and alone["steps_to_threshold"] == 6000
    for bad, flag in ((["--window", "0"], "--window"), (["--return-threshold", "-1"], "--return-threshold")):  # checked like every evaluator's options
        assert flag in one_line_error(capsys, ["eval", "agents", str(q.path), *bad])


def test_first_success_on_a_hand_made_curve(tmp_path):
    from madrep.eval.agents import _agent_report, first_success
    from madrep.load import AgentRun

    def run(returns):
        n = len(returns)
        curve = {"step": 10.0 * np.arange(1, n + 1), "episode": np.arange(n, dtype=float), "return": np.asarray(returns, float),
                 "length": np.full(n, 10.0)}
        return AgentRun(tmp_path, "a", "e", 0, 10 * n, curve, {}, {})

    sparse, never = run([0, 0, 1, 0, 0, 1, 0]), run([0] * 7)
    assert first_success(sparse, 0.9) == (30, 2) and first_success(never, 0.9) == (None, 0)
    assert first_success(sparse, 0.0) == (None, 0)  # no positive return anywhere: nothing succeeded
    rep = _agent_report([sparse, never], 0.9, window=5)
    assert rep["n_seeds_succeeded"] == 1 and rep["first_success_per_seed"] == [30, None] and rep["successes_per_seed"] == [2, 0]
    assert rep["n_seeds_reached"] == 0  # 2 of 7 episodes never lift a 5-episode running mean to 0.9


def test_train_partition_run_and_one_loader(tmp_path):
    from _partition_helpers import four_rooms_dataset, four_rooms_embedding
    from madrep.cli import main
    from madrep.data import load_dataset
    from madrep.load import load_partition

    out = tmp_path / "part"
    assert main(["train-partition", str(four_rooms_dataset()), "--embedding", str(four_rooms_embedding()), "--distance-threshold", "4", "--out", str(out)]) == 0
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["kind"] == "partition" and cfg["embedding"]["path"] == str(four_rooms_embedding().resolve())
    g = load_partition(out)
    obs = load_dataset(four_rooms_dataset()).observations[:500]
    z = g(obs)
    assert z.shape == (500,) and 2 <= g.n_regions and z.max() < g.n_regions and g(obs[0]) == z[0]
    # the agent runs on it, recording where its partition came from
    rc = main(["train-agent", "--agent", "hrl", "--env", "FourRooms-v0", "--partition", str(out), "--steps", "300", "--batch-size", "16",
               "--out", str(tmp_path / "a")])
    assert rc == 0
    a = json.loads((tmp_path / "a" / "config.json").read_text())
    assert a["partition_kind"] == "mad_centroids" and a["partition_from"]["embedding"]["path"] == cfg["embedding"]["path"]


def test_bad_partition_is_one_line(tmp_path, capsys):
    from _partition_helpers import one_line_error

    msg = one_line_error(capsys, ["train-agent", "--agent", "hrl", "--env", "FourRooms-v0", "--steps", "10", "--out", str(tmp_path / "x")])
    assert "--partition" in msg


def test_option_and_centroid_rewards():
    from madrep.agents.hrl.workers import option_reward
    from madrep.agents.skill_smdp import centroid_reward

    assert option_reward(np.array([0.0, 1.0, 0.0]), np.array([2, 2, 5]), 2).tolist() == [1.0, 2.0, 0.0]  # env reward + 1 in z'
    assert centroid_reward(np.array([0, 3, 3]), np.array([3, 3, 1])).tolist() == [-1.0, 0.0, -1.0]  # eq. 7.14


def test_sil_loss_by_hand():
    import torch

    from madrep.agents.sil import sil_loss

    loss, adv = sil_loss(torch.log(torch.tensor([0.5, 0.25])), torch.tensor([0.2, 1.0]), torch.tensor([1.0, 0.5]), torch.ones(2), 0.01)
    # only the first sample has R > V: (R - V)+ = 0.8; loss = mean(-log 0.5 * 0.8 + 0.01 * 0.5 * 0.64, 0)
    assert adv.tolist() == pytest.approx([0.8, 0.0])
    assert float(loss) == pytest.approx((np.log(2) * 0.8 + 0.0032) / 2, rel=1e-5)


@pytest.mark.parametrize("agent", ["skill-smdp", "sil", "ddqn-per"])
def test_small_agents_run(agent, tmp_path):
    from madrep.load import load_agent_run
    from madrep.train.agent import train_agent

    run = train_agent("KeyDoorGridWorld-v0", tmp_path / agent, AgentConfig(agent=agent, steps=600, seed=0, batch_size=16, learning_starts=50))
    r = load_agent_run(run.path)
    assert len(r.curve["step"]) == 6 and r.curve["length"].tolist() == [100.0] * 6  # 100-step episodes, none solved by chance
    assert r.summary["shortest_path_length"] == 21  # (1,1) -> key (8,8) -> door (8,1): 14 + 7
    if agent == "skill-smdp":  # centroids placed online once d_MAD has been trained, options between their regions
        assert len(r.option_graph["regions"]) >= 2 and len(r.option_graph["edges"]) >= 1


def test_agent_bad_input_is_one_line(tmp_path, capsys):
    from _partition_helpers import one_line_error

    assert "grid world" in one_line_error(capsys, ["train-agent", "--agent", "q", "--env", "MountainCarGoal-v0", "--steps", "10", "--out", str(tmp_path / "m")])
    assert "no such run directory" in one_line_error(capsys, ["eval", "agents", str(tmp_path / "missing")])


def test_train_agent_builds_the_world_twice(tmp_path, monkeypatch):
    """train_agent builds --env once for training and once, fresh, for the final evaluation (and the exact
    shortest path); transfer worlds once each; results as before (q, seed 0, 300 steps: 3 episodes of 100)."""
    import madrep.train.agent as agent_mod

    built: list[str] = []
    make = agent_mod.make_world

    def counting(env_id, env_kwargs=None):
        built.append(env_id)
        return make(env_id, env_kwargs)

    monkeypatch.setattr(agent_mod, "make_world", counting)
    run = agent_mod.train_agent("KeyDoorGridWorld-v0", tmp_path / "q", AgentConfig(agent="q", steps=300, seed=0))
    assert built == ["KeyDoorGridWorld-v0"] * 2
    s = json.loads((run.path / "summary.json").read_text())
    assert (s["episodes"], s["shortest_path_length"], s["greedy_return"]) == (3, 21, 0.0)
    built.clear()
    agent_mod.train_agent("NineRooms1-v0", tmp_path / "t", AgentConfig(agent="hrl-transfer", partition="known", steps=200, seed=0,
                                                                   pretrain_env="NineRooms0-v0", pretrain_steps=100,
                                                                   transfer="NineRooms2-v0", task_steps=100))
    assert sorted(built) == ["NineRooms0-v0", "NineRooms1-v0", "NineRooms1-v0", "NineRooms2-v0"]


def test_manager_epsilon_decays_per_env_step():
    """Table 6.1's manager decay 0.995 is applied once per iteration of Alg. 6.1 (env step) by default, down to
    0.005 (Table 5.1's last manager epsilon); 'option' decays it once per option choice instead."""
    from madrep.train.agent import build_agent, make_world, region_function

    env = make_world("FourRooms-v0")
    for per in ("step", "option"):
        cfg = AgentConfig(agent="hrl", partition="known", steps=300, seed=0, batch_size=16, hidden=(16,), manager_eps_per=per)
        agent = build_agent("hrl", env, cfg, 0, region_function("known", env)[0])
        chosen = []
        choose = agent.choose
        agent.choose = lambda z, greedy=False: chosen.append(z) or choose(z, greedy)  # noqa: E731
        agent.learn(env, 300, seed=0)
        n = 300 if per == "step" else len(chosen)
        assert agent.manager_eps.eps == pytest.approx(max(0.005, 0.995 ** n))
        assert per == "option" or len(chosen) < 300  # options run for several steps: the per-step decay is the faster one


def test_manager_ties_toward_the_least_visited_region():
    """--manager-ties visits: among equal-valued options the one into the region with the fewest env steps wins
    (the exploration option counts its own region); a better-valued option still wins; greedy play ignores counts."""
    from madrep.agents.common import greedy_fewest_ties
    from madrep.agents.hrl.manager import HRLAgent, target_visits
    from madrep.agents.hrl.smdp import EXPLORE, TaskSMDP

    src, dst = [0, 0, 0, 1], [EXPLORE, 1, 2, EXPLORE]
    assert target_visits(np.array([0, 1, 2]), src, dst, np.array([5, 3, 9])).tolist() == [5, 3, 9]  # o_0^e: its own region 0
    assert target_visits(np.array([0, 1, 2]), src, dst, np.array([2, 3])).tolist() == [2, 3, 0]  # region 2 never visited: 0
    rng = np.random.default_rng(0)
    count = lambda b: np.array([4, 0, 4])[b]  # noqa: E731
    assert greedy_fewest_ties(np.zeros(3), count, rng) == 1  # the fewest wins a tie
    assert greedy_fewest_ties(np.array([0.0, 0.0, 1.0]), count, rng) == 2  # a better value wins whatever the counts
    assert {greedy_fewest_ties(np.zeros(3), lambda b: np.array([4, 0, 0])[b], rng) for _ in range(40)} == {1, 2}  # a tie stays a tie

    m = TaskSMDP()
    for key in (0, 1, 2):
        m.region(key)
    k1, k2 = m.link(0, 1)[0], m.link(0, 2)[0]
    cfg = AgentConfig(agent="hrl", partition="known", manager_ties="visits")
    agent = HRLAgent(m, None, None, cfg, seed=0)
    agent.manager_eps.eps = 0.0
    agent.q, agent.visits = np.zeros(m.n_options), np.array([10, 2, 7])
    assert {agent.choose(0) for _ in range(20)} == {k1}
    agent.visits = np.array([1, 2, 7])
    assert {agent.choose(0) for _ in range(20)} == {0}  # o_0^e: the start region itself is the least visited
    agent.q[k2] = 0.5
    assert {agent.choose(0) for _ in range(20)} == {k2}
    agent.q[k2] = 0.0
    assert len({agent.choose(0, greedy=True) for _ in range(50)}) == 3  # greedy: random ties, as before
    agent.new_task()  # HRL-TRANSFER: values reset, the counts of the world's regions kept
    assert agent.visits.tolist() == [1, 2, 7] and agent.q.tolist() == [0.0] * m.n_options
