"""OGBench manipulation (cube, scene, puzzle) as goal-task worlds: ids, episode lengths and tasks as
ogbench has them, OGBench's success rule on states built to succeed and not, seeded resets, and a tiny
run end to end through `madrep eval plan-dist` / `eval gcsl` / `eval compare` on one task; bad tasks and
runs or datasets of another env get one line and exit 2."""
from __future__ import annotations

import json

import numpy as np
import pytest

from madrep.errors import BadInput

pytest.importorskip("ogbench")
pytest.importorskip("mujoco")

ENV = "cube-single-play-v0"


def test_ids_worlds_and_registered_lengths():
    import gymnasium as gym
    import ogbench.manipspace  # noqa: F401

    from madrep.envs.ogbench_manip import SUITES, is_ogbench_manip, parse_id
    from madrep.envs.world import resolve_world

    assert parse_id("puzzle-3x3-noisy-v0") == ("puzzle-3x3", "noisy", None) and parse_id("ogbench/scene-v0") == ("scene", None, None)
    assert not is_ogbench_manip("cube-triple-play-v0") and not is_ogbench_manip("pointmaze-medium-navigate-v0")
    with pytest.raises(BadInput, match="not an OGBench manipulation env"):
        parse_id("cube-single-stitch-v0")
    w = resolve_world(ENV)
    assert (w.kind, w.has_tasks, w.continuous, w.ogbench) == ("manipulation", True, False, ("cube-single", "play", None))
    with pytest.raises(BadInput, match="no ground-truth MAD"):
        w.truth()
    assert resolve_world("pointmaze-medium-navigate-v0").kind == "ogbench"  # the point mazes keep theirs
    # OGBench's episode lengths (docs/environments.md) and five tasks per suite
    assert [gym.spec(f"{s}-v0").max_episode_steps for s in SUITES] == [200, 500, 750, 500, 500]
    with pytest.raises(BadInput, match="tasks 1-5, got 6"):
        w.goal_env(6)


def _built_to_succeed(env, suite: str, task: int) -> None:
    """Put the unwrapped env's objects in task ``task``'s goal state (arm and velocities as they are)."""
    u = env.unwrapped
    info = u.task_infos[task - 1]
    qpos, qvel = u.data.qpos.copy(), np.zeros_like(u.data.qvel)
    if suite.startswith("puzzle"):
        u.set_state(qpos, qvel, info["goal_button_states"])
        return
    goal = info["goal"] if suite == "scene" else {"block_xyzs": info["goal_xyzs"]}
    for i, xyz in enumerate(goal["block_xyzs"]):
        a = u.model.joint(f"object_joint_{i}").qposadr[0]
        qpos[a:a + 7] = [*xyz, 1.0, 0.0, 0.0, 0.0]
    if suite == "scene":
        qpos[u.model.joint("drawer_slide").qposadr[0]] = goal["drawer_pos"]
        qpos[u.model.joint("window_slide").qposadr[0]] = goal["window_pos"]
        u.set_state(qpos, qvel, goal["button_states"])
    else:
        u.set_state(qpos, qvel)


@pytest.mark.parametrize("env_id, task, dim, unmet", [(ENV, 4, 28, 1), ("scene-play-v0", 3, 40, 4), ("puzzle-3x3-play-v0", 1, 55, 6)])
def test_success_rule_fires_on_a_state_built_to_succeed(env_id, task, dim, unmet):
    from madrep.envs.goal_env import reached, true_distance
    from madrep.envs.world import resolve_world

    env = resolve_world(env_id).goal_env(task)
    obs, info = env.reset(seed=0)
    goal = info["goal"]
    assert obs.shape == goal.shape == (dim,) and obs.dtype == goal.dtype == np.float32 and not np.array_equal(obs, goal)
    o, r, term, trunc, info = env.step(np.zeros(5, np.float32))  # the task's start: not a success
    assert (info["is_success"], term, r, info["goal_distance"]) == (False, False, 0.0, unmet)
    assert not reached(env, term, info, true_distance(env, o, info, goal))
    _built_to_succeed(env, resolve_world(env_id).ogbench[0], task)
    o, r, term, trunc, info = env.step(np.zeros(5, np.float32))
    assert (info["is_success"], term, r, info["goal_distance"]) == (True, True, 1.0, 0.0)
    assert reached(env, term, info, true_distance(env, o, info, goal))
    if env_id == ENV:  # the goal observation is that of the goal state: the cube's coordinates (obs 19:22) agree
        assert np.abs(o[19:22] - goal[19:22]).max() < 0.05
    env.close()


def test_resets_repeat_with_the_seed_and_the_task_is_a_reset_option():
    from madrep.envs.world import resolve_world

    w = resolve_world(ENV)
    a, b = w.goal_env(1), w.goal_env(3)
    oa, ia = a.reset(seed=7, options={"task_id": 3})
    ob, ib = b.reset(seed=7)
    assert np.array_equal(oa, ob) and np.array_equal(ia["goal"], ib["goal"])  # the settling actions are seeded too
    oc, ic = b.reset(seed=8)
    assert not np.array_equal(ic["goal"], ib["goal"])
    # task 3 of cube-single: the cube starts at (0.50, 0) and its goal is (0.35, 0): obs 19:22 = (xyz - (0.425, 0, 0)) * 10
    assert np.allclose(ob[19:21], [0.75, 0.0], atol=0.11) and np.allclose(ib["goal"][19:21], [-0.75, 0.0], atol=0.05)
    with pytest.raises(BadInput, match="tasks 1-5, got 0"):
        a.reset(seed=0, options={"task_id": 0})
    a.close()
    b.close()


@pytest.mark.parametrize("env_id", [ENV, "scene-play-v0", "puzzle-3x3-play-v0"])
def test_a_replica_runs_the_episodes_of_a_new_env(env_id):
    """The envs in lockstep are one built env and its copies (copy_env): a copy of a used env runs as a new one."""
    from madrep.envs.world import resolve_world

    def run(env, seed):  # the start, the goal, then (observation, reward, goal distance) of 40 random steps
        o, info = env.reset(seed=seed)
        out = [np.append(o, [0, 0]), np.append(info["goal"], [0, 0])]
        for a in np.random.default_rng(seed).uniform(-1, 1, size=(40, 5)).astype(np.float32):
            o, r, term, trunc, info = env.step(a)
            out.append(np.append(o, [r, info["goal_distance"]]))
        return np.stack(out)

    w = resolve_world(env_id)
    used = w.goal_env(3)
    run(used, 1)
    copy, fresh = used.replica(), w.goal_env(3)
    c, u = copy.env.unwrapped, used.env.unwrapped
    assert c.model is not u.model and c.data is not u.data and c._ik._data is not u._ik._data  # nothing stepped is shared
    assert copy.spec.max_episode_steps == fresh.spec.max_episode_steps and type(c) is type(u)
    for seed in (5, 6):
        a, b = run(copy, seed), run(fresh, seed)
        assert np.array_equal(a, b) and not np.array_equal(a[0], a[1])
    assert np.array_equal(run(used, 5), run(fresh, 5))
    for env in (used, copy, fresh):
        env.close()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """A tiny dataset of random actions in cube-single (6 episodes of 40 steps, madrep's writer), an embedding,
    a dynamics model and a GCSL policy trained for 20 steps each."""
    import torch

    from madrep.data import Dataset, load_dataset, write_dataset
    from madrep.envs.world import resolve_world
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.dynamics import DynamicsConfig, train_dynamics
    from madrep.train.gcsl import GCSLConfig, train_gcsl

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("manip")
    env = resolve_world(ENV).goal_env(1)
    rng = np.random.default_rng(0)
    episodes = []
    for e in range(6):
        o, _ = env.reset(seed=100 + e)
        obs, acts = [o], rng.uniform(-1, 1, size=(40, 5)).astype(np.float32)
        for a in acts:
            obs.append(env.step(a)[0])
        episodes.append({"observations": np.stack(obs), "actions": acts, "rewards": np.zeros(40), "terminations": np.zeros(40, bool),
                         "truncations": np.eye(40, dtype=bool)[-1]})
    env.close()
    data = write_dataset(Dataset.from_episodes(episodes), root / "cube.hdf5", format="hdf5", env_id=ENV)
    ds = load_dataset(data)
    assert ds.metadata["env_id"] == ENV and ds.obs_shape == (28,) and ds.n_steps == 240
    out = {k: root / k for k in ("emb", "dyn", "gcsl")}
    train_embedding(ds, out["emb"], EmbeddingConfig(steps=20, eval_every=20, dim=8, hidden=(16, 16)), progress=False)
    train_dynamics(ds, out["dyn"], DynamicsConfig(embedding=str(out["emb"]), steps=20, hidden=(16,), log_every=20), progress=False)
    train_gcsl(ds, out["gcsl"], GCSLConfig(steps=20, hidden=(16,), log_every=20), progress=False)
    return {k: str(v) for k, v in out.items()} | {"data": str(data)}


def _one_line(capsys, argv: list[str]) -> str:
    from madrep.cli import main

    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and err.startswith("madrep: error: ") and "Traceback" not in err, (rc, err)
    return err


def test_eval_plan_dist_and_gcsl_end_to_end_on_one_task(runs, tmp_path, capsys):
    from madrep.cli import main

    rep = tmp_path / "pd.json"
    argv = ["eval", "plan-dist", "--embedding", runs["emb"], "--dynamics", runs["dyn"], "--env", ENV, "--tasks", "2",
            "--episodes", "2", "--n-sequences", "16", "--horizon", "2", "--report", str(rep), "-q"]
    assert main(argv) == 0
    table = capsys.readouterr().out
    assert [ln.split()[:3] for ln in table.splitlines()[1:]] == [["Plan-Dist", "task2", "2"], ["Plan-Dist", "mean", "2"]]
    r = json.loads(rep.read_text())
    assert r["env_id"] == ENV and r["tasks"] == ["task2"] and r["episodes_per_task"] == 2 and r["n_episodes"] == 2
    (row,) = r["per_task"]
    assert row["task"] == "task2" and row["n_episodes"] == 2 and r["success_rate"] == row["success_rate"] == r["task2_success_rate"]
    assert 0.0 <= r["success_rate"] <= 1.0 and len(r["episodes"]) == 2
    for e in r["episodes"]:  # 200 steps unless the goal is reached; the final distance counts the unmet goals (one cube)
        assert (e["path_length"] < 200) == e["success"] == (e["final_distance"] == 0.0) and e["final_distance"] in (0.0, 1.0)
        assert len(e["goal"]) == 28
    grep = tmp_path / "gcsl.json"
    assert main(["eval", "gcsl", runs["gcsl"], "--env", ENV, "--tasks", "2,5", "--episodes", "1", "--report", str(grep), "-q"]) == 0
    capsys.readouterr()
    g = json.loads(grep.read_text())
    assert [t["task"] for t in g["per_task"]] == ["task2", "task5"] and g["n_episodes"] == 2
    assert g["success_rate"] == pytest.approx(np.mean([t["success_rate"] for t in g["per_task"]]))
    crep = tmp_path / "cmp.json"
    assert main(["eval", "compare", "--env", ENV, "--gcsl", runs["gcsl"], "--dataset", runs["data"], "--tasks", "5",
                 "--episodes", "1", "--report", str(crep), "-q"]) == 0
    assert [ln.split()[:2] for ln in capsys.readouterr().out.splitlines()[1:]] == [["GCSL", "task5"], ["GCSL", "mean"], ["dataset", "6"]]
    c = json.loads(crep.read_text())
    assert c["episodes"] == 1 and c["gcsl_per_task"][0]["task"] == "task5"
    assert c["gcsl_per_task"][0] == g["per_task"][1] and c["dataset_n_episodes"] == 6  # same seed, same episodes


def test_bad_task_and_another_env_get_one_line(runs, capsys):
    pd = ["eval", "plan-dist", "--embedding", runs["emb"], "--dynamics", runs["dyn"], "--episodes", "1", "-q"]
    err = _one_line(capsys, [*pd, "--env", ENV, "--tasks", "6"])
    assert "--tasks" in err and "tasks 1-5, got 6" in err
    err = _one_line(capsys, ["eval", "gcsl", runs["gcsl"], "--env", ENV, "--tasks", "0,2", "--episodes", "1", "-q"])
    assert "got 0,2" in err
    # a run made on cube-single, evaluated on cube-double (37-D states): refused, --force or not
    for extra in ([], ["--force"]):
        err = _one_line(capsys, [*pd, "--env", "cube-double-play-v0", *extra])
        assert "observation shape (37,)" in err and "(28,)" in err
    # eval compare's dataset row is of the dataset's env
    err = _one_line(capsys, ["eval", "compare", "--env", "puzzle-3x3-play-v0", "--dataset", runs["data"], "-q"])
    assert f"made on {ENV}, not on --env puzzle-3x3-play-v0" in err
    err = _one_line(capsys, ["eval", "mad", runs["emb"], "--env", ENV])
    assert "no ground-truth MAD" in err


def test_the_pool_of_task_envs_follows_the_memory_available():
    """50 envs in lockstep where they fit in half the available memory, fewer where not, never fewer than 1;
    the wanted number where a figure is unknown."""
    from madrep.eval.ogbench_tasks import pool_size

    assert pool_size(50, 40.0, 20000.0) == 50  # point-maze envs: tens of MB each
    assert pool_size(50, 370.0, 20000.0) == 28  # manipulation envs on a 24 GB machine: 1 + 10000 // 370
    assert pool_size(50, 370.0, 100.0) == 1
    assert pool_size(20, None, 100.0) == 20 and pool_size(20, 370.0, None) == 20 and pool_size(20, -5.0, 100.0) == 20
