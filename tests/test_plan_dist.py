"""Plan-Dist (Algorithm 8.1): beats a random policy on a small multi-goal grid, the batched prefix-tree
scores equal the per-sequence unroll, box actions are discretised, and `madrep eval plan-dist` runs end
to end, is deterministic and refuses mismatched runs and envs."""
import json
import shutil

import numpy as np
import pytest
import torch

from _goal_helpers import build, random_actor, small_grid
from madrep.cli import main
from madrep.algorithms.plan_dist import PlanDistConfig, discretise_actions, load_planner
from madrep.data.actions import ActionSpec
from madrep.eval.rollouts import goal_metrics, run_goal_episodes


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    return build(tmp_path_factory.getbasetemp() / "goal_runs")


def test_plan_dist_beats_random_on_small_grid(runs):
    planner = load_planner(runs["emb"], runs["dyn"], PlanDistConfig(n_sequences=256, horizon=6), seed=0)
    plan = goal_metrics(run_goal_episodes(small_grid, planner.act, 24, seed=100))
    rand = goal_metrics(run_goal_episodes(small_grid, random_actor(0), 24, seed=100))
    assert plan["success_rate"] >= 0.9 and plan["success_rate"] >= rand["success_rate"] + 0.4, (plan, rand)
    assert plan["mean_path_length"] < 0.6 * rand["mean_path_length"]
    assert plan["mean_final_distance"] < rand["mean_final_distance"]
    assert plan["mean_return"] > rand["mean_return"]


def test_tree_scores_equal_reference_unroll(runs):
    planner = load_planner(runs["emb"], runs["dyn"], PlanDistConfig(n_sequences=300, horizon=7))
    obs = np.array([[1, 1], [5, 3], [8, 8]], np.float32)
    goal = np.array([[8, 8], [2, 7], [1, 1]], np.float32)
    z, zg = planner.embedding.embed_t(obs), planner.embedding.embed_t(goal)
    idx = torch.randint(4, (3 * 300, 7), generator=torch.Generator().manual_seed(0))
    tree = planner.tree_scores(z, zg, idx)
    ref = planner.reference_scores(z, zg, idx)
    assert torch.allclose(tree, ref, rtol=1e-4, atol=1e-3)
    # the chosen first action moves towards the goal in the true grid
    a = planner.plan(z, zg)
    moves = np.array([[0, -1], [0, 1], [-1, 0], [1, 0]])
    before = np.abs(goal - obs).sum(1)
    after = np.abs(goal - (obs + moves[a])).sum(1)
    assert (after < before).all(), a


def test_box_actions_are_discretised_per_dimension():
    grid = discretise_actions(ActionSpec(False, low=[-2.0, 0.0], high=[2.0, 1.0]), 3)
    assert grid.shape == (9, 2)
    assert set(np.unique(grid[:, 0])) == {-2.0, 0.0, 2.0} and set(np.unique(grid[:, 1])) == {0.0, 0.5, 1.0}
    assert (discretise_actions(ActionSpec(True, n=4), 5) == np.arange(4)).all()


def _plan_cli(runs, tmp_path, name, *extra):
    report = tmp_path / f"{name}.json"
    rc = main(["eval", "plan-dist", "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]), "--env",
               "madrep/GridWorld40-v0", "--episodes", "3", "--n-sequences", "64", "--horizon", "3", "--report",
               str(report), "-q", *extra])
    return rc, report


def test_cli_plan_dist_end_to_end_and_deterministic(runs, tmp_path, capsys):
    rc, rep = _plan_cli(runs, tmp_path, "a", "--plots", str(tmp_path / "plots"), "--seed", "4")
    assert rc == 0
    out = capsys.readouterr().out
    assert "success_rate" in out and "Plan-Dist" in out
    a = json.loads(rep.read_text())
    for k in ("success_rate", "mean_final_distance", "mean_path_length", "mean_return"):
        assert isinstance(a[k], float)
    assert len(a["episodes"]) == 3 and all(1 <= e["path_length"] <= 50 for e in a["episodes"])
    assert a["mean_path_length"] == pytest.approx(np.mean([e["path_length"] for e in a["episodes"]]))
    npz = np.load(tmp_path / "plots" / "trajectories.npz")
    assert npz["obs_offsets"][-1] == len(npz["observations"]) == sum(e["path_length"] + 1 for e in a["episodes"])
    assert (tmp_path / "plots" / "trajectories.png").stat().st_size > 1000
    rc, rep_b = _plan_cli(runs, tmp_path, "b", "--seed", "4")
    assert rc == 0 and json.loads(rep_b.read_text())["episodes"] == a["episodes"]


def test_cli_refuses_other_embedding_and_mismatched_env(runs, tmp_path, capsys):
    other = tmp_path / "emb2"
    shutil.copytree(runs["emb"], other)
    summ = json.loads((other / "summary.json").read_text())
    from safetensors.torch import load_file, save_file

    from madrep.runs import sha256_file

    t = load_file(str(other / "model.safetensors"))
    k = next(iter(t))
    t[k] = t[k] + 0.01
    save_file(t, str(other / "model.safetensors"))
    summ["weights_sha256"]["model.safetensors"] = sha256_file(other / "model.safetensors")
    (other / "summary.json").write_text(json.dumps(summ))
    rc = main(["eval", "plan-dist", "--embedding", str(other), "--dynamics", str(runs["dyn"]), "--env", "madrep/GridWorld40-v0"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "trained on embedding" in err
    rc = main(["eval", "plan-dist", "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]), "--env", "AcrobotGoal-v0"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "observation shape" in err
    rc = main(["eval", "plan-dist", "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]), "--env", "NoSuchEnv-v9"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "NoSuchEnv-v9" in err


def test_plan_dist_reaches_fetch_reach_goals_from_random_data(tmp_path):
    """FetchReach (gripper position, box actions discretised): tiny budgets, still most goals."""
    pytest.importorskip("gymnasium_robotics")
    from madrep.collect import collect
    from madrep.collect.core import CollectConfig
    from madrep.data import load_dataset
    from madrep.envs.world import resolve_world
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.dynamics import DynamicsConfig, train_dynamics

    torch.set_num_threads(1)
    res = collect("madrep/FetchReachXYZGoal-v0", tmp_path / "data.hdf5", CollectConfig(episodes=40, seed=0, format="hdf5"), progress=False)
    ds = load_dataset(res.path)
    train_embedding(ds, tmp_path / "emb", EmbeddingConfig(steps=800, eval_every=800), progress=False)
    train_dynamics(ds, tmp_path / "dyn", DynamicsConfig(embedding=str(tmp_path / "emb"), steps=1500, log_every=1500), progress=False)
    planner = load_planner(tmp_path / "emb", tmp_path / "dyn", PlanDistConfig(n_sequences=256, horizon=5, bins=3), seed=0)
    env_fn = resolve_world("madrep/FetchReachXYZGoal-v0").goal_env
    plan = goal_metrics(run_goal_episodes(env_fn, planner.act, 8, seed=100))
    rng = np.random.default_rng(0)
    rand = goal_metrics(run_goal_episodes(env_fn, lambda o, g, r: rng.uniform(-1, 1, (len(o), 4)).astype(np.float32), 8, seed=100))
    assert plan["success_rate"] >= 0.75 and plan["success_rate"] >= rand["success_rate"] + 0.5, (plan, rand)
    assert plan["mean_final_distance"] < 0.5 * rand["mean_final_distance"]


def test_cli_waypoints_from_the_embeddings_dataset_and_a_named_one(runs, tmp_path, capsys):
    """--waypoints K builds the landmark graph from the embedding run's own dataset (or --waypoint-data) and is recorded."""
    rc, rep = _plan_cli(runs, tmp_path, "w", "--waypoints", "30", "--waypoint-radius", "4", "--seed", "4")
    assert rc == 0
    a = json.loads(rep.read_text())
    assert a["waypoints"] == 30 and a["waypoint_radius"] == 4.0 and len(a["episodes"]) == 3
    rc, rep = _plan_cli(runs, tmp_path, "w2", "--waypoints", "30", "--waypoint-data", str(runs["data.hdf5"]), "--seed", "4")
    assert rc == 0 and json.loads(rep.read_text())["waypoints"] == 30
    capsys.readouterr()
    rc, _ = _plan_cli(runs, tmp_path, "w3", "--waypoints", "30", "--waypoint-data", str(tmp_path / "missing.hdf5"))
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "missing.hdf5" in err
    rc, _ = _plan_cli(runs, tmp_path, "w4", "--waypoints", "1")
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--waypoints" in err and "at least 2" in err


def test_waypoint_data_of_another_env_or_empty_is_refused(runs, tmp_path, capsys):
    """--waypoint-data refuses (exit 2, one line naming the file) a dataset of another env_id than the embedding's
    own dataset when both are known, and an empty one; the same env_id (or an unknown one) is accepted."""
    import h5py

    from madrep.algorithms.plan_dist import waypoint_graph
    from madrep.data import Dataset, write_dataset
    from madrep.errors import BadInput
    from madrep.load import load_embedding

    rng = np.random.default_rng(0)
    obs = rng.integers(0, 8, (11, 2)).astype(np.float32)
    tiny = Dataset(obs, rng.integers(0, 4, 10), np.zeros(10), np.zeros(10, bool), np.r_[np.zeros(9, bool), True], np.array([0, 10]))
    other = write_dataset(tiny, tmp_path / "other.hdf5", format="hdf5", env_id="madrep/FourRooms-v0")
    same = write_dataset(tiny, tmp_path / "same.hdf5", format="hdf5", env_id="madrep/GridWorld40-v0")
    empty = tmp_path / "empty.hdf5"
    with h5py.File(empty, "w") as f:  # flat layout, 0 episodes
        f.attrs["madrep_layout"], f.attrs["madrep_metadata"] = "flat-v1", "{}"
        for k, v in {"observations": np.zeros((0, 2), np.float32), "actions": np.zeros(0, np.int64), "rewards": np.zeros(0),
                     "terminations": np.zeros(0, bool), "truncations": np.zeros(0, bool), "step_offsets": np.zeros(1, np.int64)}.items():
            f[k] = v
    emb = load_embedding(runs["emb"])
    emb.config = {**emb.config, "dataset": {**emb.config["dataset"], "env_id": "madrep/GridWorld40-v0"}}
    with pytest.raises(BadInput, match=r"other\.hdf5: --waypoint-data: env_id madrep/FourRooms-v0, but embedding .* madrep/GridWorld40-v0"):
        waypoint_graph(emb, PlanDistConfig(waypoints=5, waypoint_data=str(other)))
    assert len(waypoint_graph(emb, PlanDistConfig(waypoints=5, waypoint_data=str(same))).landmarks) == 5
    with pytest.raises(BadInput, match=r"empty\.hdf5: --waypoint-data: empty dataset"):
        waypoint_graph(emb, PlanDistConfig(waypoints=5, waypoint_data=str(empty)))
    capsys.readouterr()
    rc, _ = _plan_cli(runs, tmp_path, "e", "--waypoints", "5", "--waypoint-data", str(empty))
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "empty.hdf5" in err
    # the fixture's run records no env_id for its dataset: any env_id is then accepted
    assert len(waypoint_graph(load_embedding(runs["emb"]), PlanDistConfig(waypoints=4, waypoint_data=str(other))).landmarks) == 4


def test_plan_dist_with_waypoints_still_reaches_goals_on_small_grid(runs):
    cfg = PlanDistConfig(n_sequences=256, horizon=6, waypoints=40, waypoint_radius=3.0)
    planner = load_planner(runs["emb"], runs["dyn"], cfg, seed=0)
    assert planner.waypoints is not None and len(planner.waypoints.landmarks) == 40
    plan = goal_metrics(run_goal_episodes(small_grid, planner.act, 24, seed=100))
    rand = goal_metrics(run_goal_episodes(small_grid, random_actor(0), 24, seed=100))
    assert plan["success_rate"] >= 0.9 and plan["mean_path_length"] < 0.6 * rand["mean_path_length"], (plan, rand)


def test_auto_waypoints_follow_the_embedding_runs_dataset(tmp_path):
    """--waypoints auto: 2000 landmarks when the run's own dataset is at hand and holds >= 500 000 transitions,
    and then N = 256 sequences; otherwise no waypoints and N = 1024. Explicit values are kept."""
    from types import SimpleNamespace

    from madrep.algorithms.configs import PlanDistConfig
    from madrep.algorithms.plan_dist import resolve_auto

    data = tmp_path / "big.hdf5"
    data.write_bytes(b"")

    def run(n_steps, source=str(data)):
        return SimpleNamespace(config={"dataset": {"source": source, "n_steps": n_steps}})

    auto = PlanDistConfig()
    assert (auto.waypoints, auto.n_sequences) == (-1, 0)  # the words auto
    got = resolve_auto(auto, run(1_000_000))
    assert (got.waypoints, got.n_sequences) == (2000, 256)
    assert (resolve_auto(auto, run(499_999)).waypoints, resolve_auto(auto, run(499_999)).n_sequences) == (0, 1024)
    gone = resolve_auto(auto, run(1_000_000, str(tmp_path / "gone.hdf5")))
    assert (gone.waypoints, gone.n_sequences) == (0, 1024)
    assert resolve_auto(PlanDistConfig(), SimpleNamespace(config={})).waypoints == 0  # a run that records no dataset
    kept = resolve_auto(PlanDistConfig(waypoints=0, n_sequences=64), run(1_000_000))
    assert (kept.waypoints, kept.n_sequences) == (0, 64)
    assert resolve_auto(PlanDistConfig(waypoints=300), run(10)).n_sequences == 256
