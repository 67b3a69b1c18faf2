"""Continuous states: stitching graph, point-maze / one-way / MountainCar truths, the stitch objective."""
from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
import torch

import madrep
from madrep.data import Dataset
from madrep.data.neighbours import StitchPairSampler, stitch_graph, stitched_edges, voxel_nodes
from madrep.envs.continuous import ContinuousOneWayMaze
from madrep.errors import BadInput, RunDirError
from madrep.envs.mountaincar_truth import forward_min_time, mountaincar_step
from madrep.envs.pointmaze import U_MAZE, bfs_next_cell, cell_maze, free_space_geodesic
from madrep.metrics import asymmetry, mad_metrics
from madrep.train.mad_embedding import EmbeddingConfig, train_embedding


def _episodes(trajs: list[np.ndarray]) -> Dataset:
    eps = []
    for x in trajs:
        t = len(x) - 1
        eps.append({"observations": np.asarray(x, np.float32), "actions": np.zeros((t, 1), np.float32), "rewards": np.zeros(t),
                    "terminations": np.zeros(t, bool), "truncations": np.r_[np.zeros(t - 1, bool), True]})
    return Dataset.from_episodes(eps)


# ----------------------------------------------------------------------------- graph
def test_voxel_nodes_and_relative_stitching_radius():
    x = np.array([[0.1, 0.1], [0.2, 0.3], [1.5, 0.2], [0.4, 1.6]])
    node, centres = voxel_nodes(x, 1.0)
    assert node[0] == node[1] and len(set(node)) == 3
    np.testing.assert_allclose(centres[node[0]], [0.15, 0.2])
    # one edge 0 -> 1 of length 4 from (0, 0); node 2 at distance 1.5 is within 0.5 * 4, node 3 at 3 is not
    c = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 1.5], [0.0, -3.0]])
    s, d = stitched_edges(np.array([0]), np.array([1]), c, stitch=0.5)
    assert sorted(zip(s.tolist(), d.tolist())) == [(2, 1)]


def test_stitching_links_trajectories_and_stays_directed():
    """Two rightward runs on parallel lines 0.2 steps apart: the graph links them forwards only."""
    a = np.stack([np.arange(10.0), np.zeros(10)], 1)
    b = np.stack([np.arange(10.0) + 0.3, np.full(10, 0.2)], 1)
    ds = _episodes([a, b])
    g = stitch_graph(ds, np.random.default_rng(0), voxel=0.25, stitch=0.5, scale=np.ones(2))
    d = g.distances_between(np.array([[0.0, 0.0], [9.3, 0.2]]), np.array([[9.3, 0.2], [0.0, 0.0]]))
    assert np.isfinite(d[0, 0]) and 8.5 <= d[0, 0] <= 10.5  # a -> end of b through stitches, ~ its length
    assert np.isinf(d[1, 1])  # end of b -> start of a: nothing moves left
    i, j, t = StitchPairSampler(g, np.random.default_rng(1), ds.obs_episode(), ds.obs_offsets).sample(4000)
    fin = np.isfinite(t)
    assert fin.mean() > 0.4 and (t[fin] >= 0).all()
    dx = ds.observations[j, 0] - ds.observations[i, 0]
    assert (dx[fin & (t > 1.5)] > 0).all()  # finite targets always point right


# ----------------------------------------------------------------------------- truths
def test_point_maze_cell_truth_matches_gymnasium_robotics_layout():
    m = cell_maze(U_MAZE)
    assert m.n_states == 7 and m.distances.max() == 6
    # gymnasium-robotics: cell (1, 1) of the U maze is at (-1, 1)
    np.testing.assert_allclose(m.centre(np.array([1, 1])), [-1.0, 1.0])
    assert m.cell_of(np.array([[-1.2, 0.9], [0.0, 0.0], [9.0, 9.0]])).tolist()[1:] == [-1, -1]
    assert m.mad(m.centre(np.array([1, 1])), m.centre(np.array([3, 1]))) == 6
    nxt = bfs_next_cell(m)
    a, b = m.cell_of(m.centre(np.array([1, 1]))), m.cell_of(m.centre(np.array([3, 1])))
    assert m.distances[nxt[a, b], b] == 5


def test_free_space_geodesic_by_hand():
    corridor = [[1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [1, 1, 1, 1, 1]]
    np.testing.assert_allclose(free_space_geodesic(corridor), [[0, 1, 2], [1, 0, 1], [2, 1, 0]], atol=1e-9)  # straight: exact
    m = cell_maze(U_MAZE)
    d = free_space_geodesic(U_MAZE)
    a, b = (int(m.cell_of(m.centre(np.array(rc)))) for rc in ([1, 2], [2, 3]))
    # (1, 2) -> (2, 3) passes the corner (1.5, 2.5) of wall cell (2, 2) on its straight line: two tangents of
    # sqrt(0.5 - 0.1^2) = 0.7 to the ball's circle around the corner and an arc of 0.1 (pi - 2 acos(0.1 / sqrt(0.5)))
    by_hand = 2 * 0.7 + 0.1 * (np.pi - 2 * np.arccos(0.1 / np.sqrt(0.5)))
    assert d[a, b] == pytest.approx(by_hand, rel=0.015) and m.distances[a, b] == 2
    assert free_space_geodesic(U_MAZE, radius=0.0)[a, b] == pytest.approx(np.sqrt(2), rel=0.01)  # a point grazes the corner
    assert (d <= m.distances + 1e-9).all() and np.allclose(d, d.T)  # it never counts more than cell BFS
    assert m.geodesic() is m.geodesic()  # computed once
    assert cell_maze(U_MAZE, scale=0.15).geodesic() is None  # a ball of 0.1 fills more than half of a cell of 0.15
    from madrep.envs.ogbench_maze import ogbench_cell_maze

    ogb = ogbench_cell_maze("medium")  # OGBench's ball: radius 0.7 in cells of 4, a wider margin than gymnasium's 0.1 in 1
    assert ogb.ball / ogb.scale == pytest.approx(0.175)
    assert (ogb.geodesic() >= free_space_geodesic(ogb, radius=0.1) - 1e-9).all()
    with pytest.raises(BadInput, match="resolution"):
        free_space_geodesic(U_MAZE, resolution=4)
    with pytest.raises(BadInput, match="radius"):
        free_space_geodesic(U_MAZE, radius=0.6)


def test_continuous_one_way_gates_hold():
    env = ContinuousOneWayMaze(noise=0.0)
    rng = np.random.default_rng(0)
    gate = np.array([[5.0, 1.0]])  # the '>' cell
    assert np.allclose(env.move(gate, np.array([2]), rng), gate)  # left is refused inside the gate
    assert env.move(gate, np.array([3]), rng)[0, 0] == 5.25
    assert np.allclose(env.move(np.array([[5.6, 1.0]]), np.array([2]), rng), [[5.6, 1.0]])  # no way back in
    t = env.truth()
    assert asymmetry(t.distances, np.isfinite(t.distances)) > 0.3 and np.isfinite(t.distances).all()


def test_mountaincar_dynamics_and_dp_truth():
    env = gym.make("MountainCar-v0").unwrapped
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        s = np.array(env.state, dtype=float)
        a = int(rng.integers(3))
        env.step(a)
        p, v = mountaincar_step(s[:1], s[1:], np.array([a]))
        np.testing.assert_allclose([p[0], v[0]], env.state, atol=1e-12)
    src = np.array([[-0.5, 0.0], [-0.9, 0.0], [-0.3, 0.03]])
    goals = np.array([[-0.5, 0.0], [-0.3, 0.03], [0.0, 0.0]])
    d = forward_min_time(src, goals, refine=4)
    assert d[0, 0] == 0 and 10 < d[0, 1] < 200 and d[1, 1] > 0
    d2 = forward_min_time(src, goals, refine=8)
    assert np.all(d2 <= d + 1) and np.all(np.abs(d2 - d) <= 0.1 * d + 2)  # finer cells: no longer, converging
    # the time is near what a bang-bang control with one switch achieves from [-0.5, 0] into the box of [-0.3, 0.03]
    half = 0.02 * np.array([1.8, 0.14])
    t = int(d2[0, 1])
    best = np.inf
    for switch in range(0, t + 7):
        for first, second in ((0, 2), (2, 0)):
            p, v = np.array([-0.5]), np.array([0.0])
            for k in range(t + 6):
                p, v = mountaincar_step(p, v, np.array([first if k < switch else second]))
                if abs(p[0] + 0.3) <= half[0] and abs(v[0] - 0.03) <= half[1]:
                    best = min(best, k + 1)
                    break
    assert best >= t - 1 and best <= t + 6, (best, t)


def test_forward_search_counts_steps_on_a_line():
    """On x' = x + a - 1 (a in 0, 1, 2) with cells of 1, the first entry into cell k from 0 is |k| steps."""
    from madrep.algorithms.min_time import forward_search

    depth, rep = forward_search(np.array([[0.0]]), lambda x, a: x + (a - 1)[:, None], 3, np.array([-10.0]), np.array([1.0]), (21,),
                                keep_states=True)
    assert depth[0].tolist() == [abs(k) for k in range(-10, 11)]
    # a state that is not expandable stops the search there (a one-way wall at +3)
    depth, _ = forward_search(np.array([[0.0]]), lambda x, a: x + (a - 1)[:, None], 3, np.array([-10.0]), np.array([1.0]), (21,),
                              expandable=lambda x, c: x[:, 0] < 3)
    assert depth[0, 13] == 3 and depth[0, 14] == -1 and depth[0, 0] == 10


# ----------------------------------------------------------------------------- learning
def test_stitch_learns_a_continuous_one_way_world(tmp_path):
    env = ContinuousOneWayMaze()
    ds = env.batch_random_walks(400, seed=0, max_steps=60)
    truth = env.truth()
    run = train_embedding(ds, tmp_path / "ow", EmbeddingConfig(steps=700, eval_every=700), eval_graph=truth, progress=False)
    s = json.loads((run.path / "summary.json").read_text())
    assert s["objective"] == "stitch" and s["head"] == "maxmean" and s["stitch_asymmetry"] > 0.1
    emb = madrep.load_embedding(run.path)
    pred = emb.pairwise(truth.observations)
    m = mad_metrics(pred, truth.distances)
    assert m["pearson"] >= 0.9 and m["ratio_cv"] <= 0.2, m
    assert asymmetry(pred, np.isfinite(truth.distances)) > 0.2  # no symmetric shortcut
    # distances come out in (fast) steps: moves of 1/4 cell, so at least about 3 per cell
    assert 2.0 < np.median(pred[truth.distances > 0] / truth.distances[truth.distances > 0]) < 8.0


def test_stitch_on_a_dead_end_point_maze(tmp_path):
    pytest.importorskip("gymnasium_robotics")
    from madrep.collect.pointmaze import collect_point_maze

    ds = collect_point_maze("small-dead-ends", "navigate", 60, 150, seed=0)
    truth = cell_maze("small-dead-ends")
    run = train_embedding(ds, tmp_path / "pm", EmbeddingConfig(steps=800, eval_every=800), eval_graph=truth, progress=False)
    s = json.loads((run.path / "summary.json").read_text())
    assert s["objective"] == "stitch" and s["head"] == "l1"
    assert s["eval_pearson"] >= 0.97 and s["eval_ratio_cv"] <= 0.15, s
    from madrep.envs.world import resolve_world
    from madrep.eval.mad import MadEvalConfig
    from madrep.eval.mad_continuous import evaluate_continuous

    world = resolve_world("x", {"maze": "small-dead-ends"})
    out = evaluate_continuous(madrep.load_embedding(run.path), world, MadEvalConfig(reference="graph"), dataset=ds)
    assert out["reference_pearson"] >= 0.97 and out["euclidean_pearson"] < out["pearson"]
    # cell centres: the ratio CV split into its drift with the distance and the rest (law of total variance)
    assert 0 < out["ratio_cv_trend"] < out["ratio_cv"] and 0 < out["ratio_cv_within"] < out["ratio_cv"], out
    assert out["ratio_cv_trend"] ** 2 + out["ratio_cv_within"] ** 2 == pytest.approx(out["ratio_cv"] ** 2, rel=1e-6)
    # the ball's geometry beside cell BFS: the geodesic itself, and the learned distance scored against it
    geo = world.truth().geodesic()
    assert out["geodesic_ratio_cv"] == pytest.approx(mad_metrics(geo, truth.distances)["ratio_cv"])
    assert out["vs_geodesic_pearson"] >= 0.95 and 0 < out["vs_geodesic_ratio_cv"] < 0.3, out


def test_auto_keeps_td_regression_on_wide_continuous_states(tmp_path):
    """12-D observations: no stitching graph (too many coordinates to link by neighbourhoods)."""
    rng = np.random.default_rng(0)
    trajs = [np.cumsum(rng.normal(size=(21, 12)), 0) for _ in range(30)]
    run = train_embedding(_episodes(trajs), tmp_path / "wide", EmbeddingConfig(steps=50, eval_every=50), progress=False)
    assert json.loads((run.path / "summary.json").read_text())["objective"] == "td-regression"


def test_stitch_finalize_rescales_to_steps():
    from madrep.models import build_mad_net
    from madrep.train.stitch import Stitch

    arch = {"obs_shape": [2], "encoder": "mlp", "dim": 8, "hidden": 16, "layers": 1, "bins": 0, "head": "l1",
            "head_groups": 1, "head_alpha": 0.75, "live": [True, True], "scale": 1.0}
    net = build_mad_net(arch)
    x = torch.randn(5, 2)
    before = net(x, x.flip(0)).detach()
    obj = Stitch.__new__(Stitch)
    obj.target_scale = 7.0
    obj.finalize(net)
    torch.testing.assert_close(net(x, x.flip(0)).detach(), 7.0 * before, rtol=1e-5, atol=1e-5)


def test_eval_mad_continuous_bad_input(tmp_path, capsys):
    from madrep.cli import main
    from madrep.errors import BadInput
    from madrep.envs.world import resolve_world
    from madrep.eval.mad import MadEvalConfig
    from madrep.eval.mad_continuous import evaluate_continuous

    with pytest.raises(BadInput):
        evaluate_continuous(None, resolve_world("PointMaze_Medium-v3"), MadEvalConfig(at="sideways"))
    with pytest.raises(BadInput):
        resolve_world("PointMaze_Nowhere-v3").truth()
    assert main(["eval", "mad", str(tmp_path / "nope"), "--env", "PointMaze_Medium-v3"]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_stitch_loss_by_hand():
    """Stitch.loss = loss_graph on targets / target_scale: (d - t)^2 / t, d^2 where t = 0, far push where no path."""
    from madrep.losses import loss_graph
    from madrep.train.stitch import graph_asymmetry

    d = torch.tensor([2.0, 1.0, 0.5, 3.0])
    t = torch.tensor([1.0, 4.0, 0.0, float("inf")])
    d_far = 5.0
    by_hand = ((2 - 1) ** 2 / 1 + (1 - 4) ** 2 / 4 + 0.5**2 + (5 - 3) ** 2 / 5) / 4
    assert abs(float(loss_graph(d, t, d_far)) - by_hand) < 1e-6

    class G:  # two sources 0 and 1: t(0 -> 1) = 1, t(1 -> 0) = 3: asymmetry |1 - 3| / 2 = 1
        sources = np.array([0, 1])
        dist_from = np.array([[0.0, 1.0], [3.0, 0.0]], np.float32)
    assert abs(graph_asymmetry(G) - 1.0) < 1e-9


def test_stitch_objective_loss_is_the_graph_loss_on_scaled_targets():
    from madrep.models import build_mad_net
    from madrep.losses import loss_graph
    from madrep.train.objectives import DataFacts, PairModel
    from madrep.train.stitch import Stitch

    a = np.stack([np.arange(30.0), np.zeros(30)], 1)
    b = np.stack([np.arange(30.0)[::-1], np.full(30, 0.2)], 1)
    ds = _episodes([a, b])
    cfg = EmbeddingConfig(steps=1)
    obj = Stitch(cfg, ds, np.random.default_rng(0), DataFacts(ds, cfg.graph_min_repeat))
    arch = {"obs_shape": [2], "encoder": "mlp", "dim": 8, "hidden": 16, "layers": 1, "bins": 0, "head": "l1",
            "head_groups": 1, "head_alpha": 0.75, "live": [True, True], "scale": 1.0}
    net = build_mad_net(arch)
    info = obj.setup(net)
    assert info["target_scale"] == pytest.approx(float(np.nanmax(np.where(np.isfinite(obj.graph.dist_from), obj.graph.dist_from, np.nan))) / 100)
    i, j, t = np.array([0, 5, 40]), np.array([10, 3, 45]), np.array([4.0, np.inf, 2.0])
    obj.pairs.sample = lambda batch: (i, j, t)
    model = PairModel(net, torch.as_tensor(ds.observations), net.encoder)
    loss, _ = obj.loss(model, 3, 1)
    want = loss_graph(model.dist(i, j), torch.as_tensor(t / obj.target_scale, dtype=torch.float32), obj.d_far)
    assert float(loss) == pytest.approx(float(want), rel=1e-6)


def test_collect_cli_point_maze_navigate_and_mountaincar_random_start(tmp_path):
    pytest.importorskip("gymnasium_robotics")
    from madrep.cli import main
    from madrep.data import load_dataset

    out = tmp_path / "pm.hdf5"
    assert main(["collect", "--env", "PointMaze_UMaze-v3", "--policy", "navigate", "--episodes", "2", "--max-steps", "30",
                 "--format", "hdf5", "--out", str(out), "--quiet"]) == 0
    ds = load_dataset(str(out))
    assert ds.observations.shape == (62, 2) and ds.n_episodes == 2
    assert (cell_maze(U_MAZE).cell_of(ds.observations) >= 0).all()  # never inside a wall
    mc = tmp_path / "mc.hdf5"
    assert main(["collect", "--env", "MountainCar-v0", "--policy", "random-start", "--episodes", "5", "--max-steps", "40",
                 "--format", "hdf5", "--out", str(mc), "--quiet"]) == 0
    m = load_dataset(str(mc))
    assert m.n_episodes == 5 and m.observations.shape[1] == 2 and (m.observations[:, 0] >= -1.2).all()
    assert main(["collect", "--env", "CartPole-v1", "--policy", "random-start", "--episodes", "1", "--format", "hdf5",
                 "--out", str(tmp_path / "x.hdf5")]) == 2


def test_min_time_learns_mountaincar_from_random_starts(tmp_path):
    """auto picks min-time on MountainCar (full state, drift-dominated moves, discrete actions); on a tiny
    budget it lands far above td-regression (measured on these data: Pearson 0.56 with its max-mean head, 0.70 with
    --head iqe, td-regression -0.28). With the tables capped at 48 x 3000 entries the targets go to 3000 random
    columns of the 25 016 observations (Pearson 0.61)."""
    from madrep.collect.mountaincar import mountaincar_random_starts
    from madrep.envs.mountaincar_truth import forward_min_time

    ds = mountaincar_random_starts(300, steps=100, seed=0)
    run = train_embedding(ds, tmp_path / "mc", EmbeddingConfig(steps=600, eval_every=600, min_time_sources=48, min_time_model_steps=800,
                                                                 graph_max_entries=48 * 3000), progress=False)
    s = json.loads((run.path / "summary.json").read_text())
    assert s["objective"] == "min-time" and s["head"] == "maxmean"
    mt = s["min_time"]
    assert (mt["sources"] + mt["dead_sources"], mt["goals"] + mt["dead_goals"], mt["columns"]) == (48, 48, 3000)
    assert mt["sources"] >= 40 and mt["goals"] >= 40  # searches that die at once are dropped, the rest kept
    info = json.loads((run.path / "config.json").read_text())
    assert "min_time" in json.dumps(info)
    emb = madrep.load_embedding(run.path)
    assert s["distance_cap"] == mt["largest"] + 1 == emb.cap  # d_far, in steps
    rng = np.random.default_rng(0)
    o = ds.observations
    src, dst = o[rng.choice(len(o), 60, replace=False)], o[rng.choice(len(o), 20, replace=False)]
    pred = emb.distance(src[:, None], dst[None])
    raw = emb.net.head(torch.as_tensor(emb.embed(src)[:, None]), torch.as_tensor(emb.embed(dst)[None])).numpy()
    np.testing.assert_allclose(pred, np.minimum(raw, emb.cap), rtol=1e-6)
    m = mad_metrics(pred, forward_min_time(src, dst, refine=4))
    assert m["pearson"] >= 0.45, m
    # a summary with a broken cap is refused by the loader, naming the file
    bad = json.loads((run.path / "summary.json").read_text())
    bad["distance_cap"] = "far"
    (run.path / "summary.json").write_text(json.dumps(bad))
    with pytest.raises(RunDirError, match=r"summary.json: field distance_cap: expected a number, got \"far\""):
        madrep.load_embedding(run.path)
    s["distance_cap"] = mt["largest"] + 1
    (run.path / "summary.json").write_text(json.dumps(s))
    from madrep.eval.mad import MadEvalConfig, evaluate_mad

    r = evaluate_mad(run.path, "MountainCar-v0", None, MadEvalConfig(grid_sources=24, grid_goals=6), dataset=ds)
    assert (r["protocol"], r["n_src"], r["n_dst"]) == ("dataset", 24, 6) and r["pearson"] > 0.3, r


def test_min_time_step_model_uses_its_own_generator():
    """The step model is initialised and trained from local generators: the global torch RNG is left as it
    was, the same seed gives the same model, and its initial weights are nn.Linear's default ones under
    torch.manual_seed(seed) (what it drew from the global generator before)."""
    from madrep.train.min_time import fit_step_model, step_net

    rng = np.random.default_rng(0)
    x, a = rng.normal(size=(200, 2)), rng.integers(0, 3, 200)
    dx = 0.1 * x + 0.05 * (a[:, None] - 1)
    torch.manual_seed(123)
    state = torch.get_rng_state().clone()
    p1 = fit_step_model(x, a, dx, 3, steps=30, seed=5, hidden=16, batch=64)
    assert torch.equal(torch.get_rng_state(), state)
    p2 = fit_step_model(x, a, dx, 3, steps=30, seed=5, hidden=16, batch=64)
    p3 = fit_step_model(x, a, dx, 3, steps=30, seed=6, hidden=16, batch=64)
    assert np.array_equal(p1(x, 1), p2(x, 1)) and np.abs(p1(x, 1) - p3(x, 1)).max() > 1e-4
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(5)
        ref = torch.nn.Sequential(torch.nn.Linear(5, 16), torch.nn.ReLU(), torch.nn.Linear(16, 16), torch.nn.ReLU(), torch.nn.Linear(16, 2))
    for w, r in zip(step_net(2, 3, 16, 5).state_dict().values(), ref.state_dict().values()):
        assert torch.equal(w, r)


def test_min_time_refuses_continuous_actions(tmp_path):
    from madrep.data import Dataset
    from madrep.errors import BadInput

    rng = np.random.default_rng(0)
    ds = Dataset(observations=rng.normal(size=(22, 2)).astype(np.float32), actions=rng.normal(size=(20, 2)).astype(np.float32),
                 rewards=np.zeros(20), terminations=np.zeros(20, bool), truncations=np.r_[np.zeros(9, bool), True, np.zeros(9, bool), True],
                 step_offsets=np.array([0, 10, 20]))
    with pytest.raises(BadInput, match="min-time needs one discrete action"):
        train_embedding(ds, tmp_path / "r", EmbeddingConfig(objective="min-time", steps=5), progress=False)
    assert not (tmp_path / "r").exists()  # the refused run leaves nothing behind: no config.json, no folder
    (tmp_path / "mine").mkdir()  # a folder the user made stays, empty
    with pytest.raises(BadInput, match="min-time needs one discrete action"):
        train_embedding(ds, tmp_path / "mine", EmbeddingConfig(objective="min-time", steps=5), progress=False)
    assert (tmp_path / "mine").is_dir() and not any((tmp_path / "mine").iterdir())


@pytest.mark.parametrize("kw", [{"truth_refine": ["a"]}, {"truth_refine": 5}, {"truth_refine": [0]}, {"truth_tol": -1}])
def test_mountaincar_truth_options_are_checked(kw):
    from madrep.envs.world import resolve_world
    from madrep.errors import BadInput

    with pytest.raises(BadInput, match="--env-kwargs: truth_"):
        resolve_world("MountainCar-v0", kw).truth()


def test_min_time_spread_sample_covers_the_corners():
    """spread_sample: k distinct sorted rows; spread 0 is the plain random draw it replaced; with spread 0.5
    half are farthest-point samples, so the sparse corners of a density-weighted cloud are all covered."""
    from madrep.train.min_time import spread_sample

    rng = np.random.default_rng(0)
    x = np.concatenate([rng.normal(0, 1, (5000, 2)), np.array([[9.0, 9.0], [-9.0, 9.0], [9.0, -9.0], [-9.0, -9.0]])])
    plain = spread_sample(x, 64, np.random.default_rng(3), 0.0)
    assert np.array_equal(plain, np.sort(np.random.default_rng(3).choice(len(x), 64, replace=False)))
    s = spread_sample(x, 64, np.random.default_rng(3), 0.5)
    assert len(s) == 64 and len(np.unique(s)) == 64 and np.all(np.diff(s) > 0)
    assert set(range(5000, 5004)) <= set(s.tolist())  # every corner point is among the farthest-point half
    assert not set(range(5000, 5004)) <= set(plain.tolist())
    assert np.array_equal(s, spread_sample(x, 64, np.random.default_rng(3), 0.5))  # seeded


def test_min_time_spread_is_a_fraction():
    """--min-time-spread above 1 is refused by the config check (an inclusive maximum), before any run exists."""
    from madrep.config import check_config
    from madrep.errors import BadInput

    check_config(EmbeddingConfig(min_time_spread=1.0))
    with pytest.raises(BadInput, match=r"--min-time-spread: must be at most 1, got 1.5"):
        check_config(EmbeddingConfig(min_time_spread=1.5))


def test_mountaincar_truth_refuses_states_of_another_world():
    """Observations outside MountainCar's (position, velocity) box (a point-maze dataset, say) are refused in one
    line instead of failing inside the search (a goal there has no cell to enter)."""
    from madrep.envs.truth import MountainCarTruth
    from madrep.errors import BadInput

    ok = np.array([[-0.5, 0.0], [0.2, 0.01]])
    with pytest.raises(BadInput, match=r"goal observation \[9.4, 15.7\] is not a \(position, velocity\)"):
        MountainCarTruth().matrix(ok, np.array([[9.4, 15.7]]))
    with pytest.raises(BadInput, match="source observation"):
        MountainCarTruth().matrix(np.zeros((2, 3)), ok)


def test_gymnasium_robotics_mazes_leave_no_xml_in_the_temporary_directory(tmp_path, monkeypatch):
    """gymnasium-robotics writes /tmp/ant_maze<time>.xml per maze env and keeps it; madrep's makers build in a private folder."""
    import tempfile

    from madrep.collect.pointmaze import make_point_maze
    from madrep.envs import make_env
    from madrep.envs.goal_tasks import import_robotics

    import_robotics("envs.maze.point_maze", "PointMazeEnv")  # registers PointMaze_*-v3
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    envs = [make_env("PointMaze_Medium-v3"), make_point_maze("medium")]
    for env in envs:
        obs, _ = env.reset(seed=0)
        env.step(np.zeros(2, np.float32))
    assert list(tmp_path.iterdir()) == [] and tempfile.tempdir == str(tmp_path)
    assert envs[0].observation_space["observation"].shape == (4,)



def test_min_time_drops_searches_that_die_at_once():
    """A source whose search enters under half the columns (its step model left the searched cells at the
    start) would teach "no path" from a state that has one: such rows are dropped."""
    from madrep.train.min_time import UNREACHED, live_rows

    u = UNREACHED
    table = np.array([[3, 5, u, 7], [u, u, u, 0], [u, u, 4, 9], [1, 2, 3, 4]], np.uint16)
    assert live_rows(table).tolist() == [True, False, True, True]
