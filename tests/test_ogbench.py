"""OGBench point mazes: maps and tasks as ogbench has them, the cell truth in OGBench's frame, the
regenerated datasets (OGBench's procedure, npz round trip), the five-task evaluation, and a tiny
end-to-end run in which Plan-Dist beats a random policy."""
from __future__ import annotations

import numpy as np
import pytest

from madrep.envs.ogbench_maze import MAPS, TASKS, next_cell_table, ogbench_cell_maze, parse_id, vertex_cells
from madrep.errors import BadInput

ogbench = pytest.importorskip("ogbench")
pytest.importorskip("mujoco")


def _env(maze: str):
    from madrep.envs.ogbench_maze import make_ogbench_env

    return make_ogbench_env(maze).unwrapped


def test_ogbench_env_leaves_no_xml_in_the_temporary_directory(tmp_path, monkeypatch):
    """OGBench's MazeEnv writes its maze XML with mkstemp and keeps it; madrep's envs remove it once loaded."""
    import tempfile

    from madrep.envs.ogbench_maze import make_task_env

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    env = make_task_env("pointmaze-medium-navigate-v0", 1)
    obs, _ = env.reset(seed=0)
    env.step(np.zeros(2, np.float32))
    assert list(tmp_path.iterdir()) == [] and tempfile.tempdir == str(tmp_path) and obs.shape == (2,)


@pytest.mark.parametrize("maze", ["medium", "large", "giant"])
def test_maps_tasks_and_frame_match_ogbench(maze):
    env = _env(maze)
    assert np.array_equal(env.maze_map, np.array(MAPS[maze]))
    assert [(t["init_ij"], t["goal_ij"]) for t in env.task_infos] == TASKS[maze]
    cm = ogbench_cell_maze(maze)
    assert np.allclose(cm.observations, [env.ij_to_xy(tuple(c)) for c in cm.cells])
    rng = np.random.default_rng(0)
    xy = cm.observations[rng.integers(cm.n_states, size=300)] + rng.uniform(-1.99, 1.99, size=(300, 2))
    assert [tuple(cm.cells[k]) for k in cm.cell_of(xy)] == [env.xy_to_ij(p) for p in xy]
    # the oracle subgoal of OGBench, tie order included, for every (cell, goal) pair of a sample
    nxt = next_cell_table(cm)
    for a, b in rng.integers(cm.n_states, size=(60, 2)):
        sub, bfs = env.get_oracle_subgoal(cm.observations[a], cm.observations[b])
        assert np.allclose(cm.observations[nxt[a, b]], sub)
        assert bfs[tuple(cm.cells[a])] == cm.distances[a, b]


def test_cell_truth_numbers_and_ids():
    cm = ogbench_cell_maze("medium")
    d = [cm.mad(np.array(cm.centre(np.array(i))), np.array(cm.centre(np.array(g)))) for i, g in TASKS["medium"]]
    assert np.allclose(d, [10, 10, 6, 10, 8])
    assert cm.n_states == 26 and len(vertex_cells(cm)) == 21
    assert ogbench_cell_maze("giant").n_states == 86
    assert parse_id("pointmaze-giant-stitch-v0") == ("giant", "stitch", None)
    from madrep.envs.world import resolve_world

    world = resolve_world("pointmaze-large-navigate-v0")
    assert world.continuous and world.has_tasks and world.kind == "ogbench" and world.ogbench == ("large", "navigate", None)
    assert world.truth().frame == (-4.0, 4.0, -4.0, 4.0)
    with pytest.raises(BadInput, match="pointmaze-"):
        parse_id("pointmaze-huge-navigate-v0")


def test_wall_rule_is_exact():
    """Where the sphere touches no wall after the move, a MuJoCo step leaves the point where it is."""
    import mujoco

    from madrep.collect.ogbench import maze_model, touching_wall

    cm = ogbench_cell_maze("medium")
    model, env = maze_model("medium")
    d = mujoco.MjData(model)
    rng = np.random.default_rng(1)
    xy = cm.observations[rng.integers(cm.n_states, size=400)] + rng.uniform(-1.6, 1.6, size=(400, 2))
    touch = touching_wall(xy, cm)
    moved = []
    for p in xy:
        d.qpos[:] = p
        d.qvel[:] = 0
        mujoco.mj_step(model, d, nstep=5)
        moved.append(np.abs(d.qpos - p).max())
    moved = np.array(moved)
    assert 50 < touch.sum() < 350
    assert moved[~touch].max() == 0.0 and (moved[touch] > 0).mean() > 0.95
    env.close()


def test_collect_ogbench_procedure_and_npz_round_trip(tmp_path):
    from madrep.collect import collect
    from madrep.collect.core import CollectConfig
    from madrep.collect.ogbench import collect_ogbench
    from madrep.data import load_dataset, write_dataset

    cm = ogbench_cell_maze("medium")
    ds = collect_ogbench("pointmaze-medium-stitch-v0", 40, 200, seed=0)
    obs = ds.observations.reshape(40, 201, 2)
    assert np.all(cm.mad(obs[:, 0], obs[:, -1]) == 4)  # stitch: a trip 4 cells long, and the point stays
    steps = np.linalg.norm(np.diff(obs, axis=1), axis=-1)
    assert 0.17 < steps.mean() < 0.21 and steps.max() <= 0.2 * np.sqrt(2) + 1e-5
    nav = collect_ogbench("pointmaze-medium-navigate-v0", 8, 1000, seed=0)
    assert nav.n_steps == 8000 and np.all(cm.cell_of(nav.observations) >= 0)
    # OGBench's real env agrees on where a step takes the point (same model, same step rule)
    res = collect("pointmaze-medium-navigate-v0", tmp_path / "d.hdf5", CollectConfig(policy="ogbench", episodes=3, max_steps=50))
    back = load_dataset(res.path)
    assert back.metadata["env_id"] == "pointmaze-medium-navigate-v0" and back.n_steps == 150
    path = write_dataset(back, tmp_path / "d.npz")
    npz = np.load(path)
    assert npz["observations"].shape == (153, 2) and npz["terminals"].sum() == 3
    from ogbench.utils import load_dataset as ogbench_load

    theirs = ogbench_load(str(path))  # OGBench's own reader: 50 transitions per trajectory, next_observations shifted
    assert theirs["observations"].shape == (150, 2) and np.array_equal(theirs["next_observations"][:49], back.observations[1:50])
    again = load_dataset(path)
    assert np.array_equal(again.observations, back.observations) and np.array_equal(again.actions, back.actions)
    with pytest.raises(BadInput, match="ogbench"):
        collect("pointmaze-medium-navigate-v0", tmp_path / "e.hdf5", CollectConfig(policy="random", episodes=2))


@pytest.mark.slow
def test_tiny_end_to_end_plan_dist_beats_random(tmp_path):
    """A small regenerated dataset, short training, one task: Plan-Dist succeeds where random actions do not."""
    import torch

    from madrep.algorithms.configs import PlanDistConfig
    from madrep.collect.ogbench import collect_ogbench
    from madrep.data import write_dataset
    from madrep.data.actions import ActionSpec
    from madrep.eval.episodes import GoalEvalConfig, evaluate_policy
    from madrep.eval.plan_dist import evaluate_plan_dist
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.dynamics import DynamicsConfig, train_dynamics

    torch.set_num_threads(1)
    ds = collect_ogbench("pointmaze-medium-navigate-v0", 80, 400, seed=0)
    data = write_dataset(ds, tmp_path / "d.hdf5", env_id="pointmaze-medium-navigate-v0")
    train_embedding(ds, tmp_path / "emb", EmbeddingConfig(steps=400), progress=False)
    train_dynamics(ds, tmp_path / "dyn", DynamicsConfig(embedding=str(tmp_path / "emb"), steps=800), progress=False)
    run = GoalEvalConfig(episodes=4, tasks=(5,), seed=0)
    m = evaluate_plan_dist(tmp_path / "emb", tmp_path / "dyn", "pointmaze-medium-navigate-v0",
                           PlanDistConfig(n_sequences=256, horizon=10), run, report=tmp_path / "r.json")
    rng = np.random.default_rng(0)
    rand = evaluate_policy(lambda o, g, r: rng.uniform(-1, 1, size=(len(o), 2)).astype(np.float32), "pointmaze-medium-navigate-v0",
                           tmp_path / "dyn", (2,), ActionSpec(False, 0, [-1.0, -1.0], [1.0, 1.0]), run, method="random")
    assert m["task5_success_rate"] >= 0.75 and m["success_rate"] == m["task5_success_rate"]
    assert rand["success_rate"] <= 0.25 < m["success_rate"]
    import json

    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["success_rate"] == m["success_rate"] and rep["per_task"][0]["task"] == "task5" and data.exists()


def _point_planner(search: str, **kw):
    """Plan-Dist on an exact toy: latent = position, rho(z, a) = z + 0.2 a (a ReLU net built by hand), L1 distance."""
    import torch

    from madrep.algorithms.configs import PlanDistConfig
    from madrep.algorithms.plan_dist import PlanDist
    from madrep.data.actions import ActionSpec
    from madrep.load import Dynamics
    from madrep.models.dynamics import TransitionModel

    model = TransitionModel(2, 2, False, hidden=(4, 4)).eval()
    with torch.no_grad():
        first, second = model.hidden
        first.weight.zero_(); first.bias.zero_(); second.bias.zero_(); model.out.bias.zero_()
        first.weight[:, 2:] = torch.tensor([[1.0, 0], [-1, 0], [0, 1], [0, -1]])  # [a, -a] of each coordinate
        second.weight.copy_(torch.eye(4))
        model.out.weight.copy_(0.2 * torch.tensor([[1.0, -1, 0, 0], [0, 0, 1, -1]]))

    class _L1:
        device = torch.device("cpu")

        def distance_t(self, zs, zg):
            return (zs - zg).abs().sum(-1)

    spec = ActionSpec(False, 0, [-1.0, -1.0], [1.0, 1.0])
    return PlanDist(_L1(), Dynamics(None, model, spec, {}, (2,), {}), PlanDistConfig(search=search, **kw), seed=0)


@pytest.mark.parametrize("search", ["bins", "shooting", "cem"])
def test_continuous_searches_head_for_the_goal(search):
    import torch

    planner = _point_planner(search, n_sequences=128, horizon=5, elites=16)
    z = torch.tensor([[0.0, 0.0], [3.0, 1.0]])
    goal = torch.tensor([[5.0, -5.0], [-4.0, 1.0]])
    a = planner.plan(z, goal)
    assert a.shape == (2, 2) and np.all(np.abs(a) <= 1.0)
    assert a[0, 0] > 0.25 and a[0, 1] < -0.25 and a[1, 0] < -0.25  # toward the goal on every axis where it lies
    if search == "bins":  # the exact scores of the bins search equal the plain unroll
        idx = torch.randint(25, (2 * 8, 5), generator=torch.Generator().manual_seed(1))
        assert torch.allclose(planner.tree_scores(z, goal, idx), planner.reference_scores(z, goal, idx), atol=1e-4)
