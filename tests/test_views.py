"""Views of a point maze (madrep.envs.views): the observation is not the state, the truth is the maze's."""
import json

import numpy as np
import pytest

from madrep.data.coords import Coords
from madrep.data.neighbours import step_scale, stitch_graph
from madrep.envs.pointmaze import cell_maze
from madrep.envs.views import ViewedTruth, maze_view, parse_view, view_dataset
from madrep.envs.world import resolve_world
from madrep.errors import BadInput


@pytest.fixture(scope="module")
def medium():
    return cell_maze("medium")


def test_view_names_shapes_and_errors(medium):
    assert parse_view("lift-29") == ("lift", 29) and parse_view("xy") == ("xy", 2)
    for name, shape, dtype in (("lift-29", (29,), np.float32), ("distract-6", (8,), np.float32), ("pixels-16", (16, 16, 3), np.uint8)):
        v = maze_view(name, medium)
        o = v(medium.observations)
        assert o.shape == (medium.n_states, *shape) and o.dtype == dtype == v.dtype and v.obs_shape == shape
    for bad in ("lift", "lift-2", "pixel-64", "xyz"):
        with pytest.raises(BadInput, match="view"):
            parse_view(bad)


def test_lift_is_smooth_injective_and_no_coordinate_is_a_position(medium):
    v = maze_view("lift-29", medium)
    p = np.random.default_rng(0).uniform(-3.5, 3.5, size=(3000, 2))
    o = v(p)
    np.testing.assert_array_equal(o, maze_view("lift-29", medium)(p))  # fixed: the same map everywhere
    step = np.random.default_rng(1).normal(0, 0.01, size=p.shape)
    stretch = np.linalg.norm(v(p + step) - o, axis=1) / np.linalg.norm(step, axis=1)
    assert 1.0 < np.percentile(stretch, 1) and np.percentile(stretch, 99) < 4 * np.percentile(stretch, 1)  # smooth, never flat
    far = np.linalg.norm(p[:, None] - p[None, :300], axis=-1) > 0.1
    assert np.linalg.norm(o[:, None] - o[None, :300], axis=-1)[far].min() > 0.05  # distinct positions stay distinct
    corr = np.corrcoef(np.concatenate([o, p], 1).T)[:29, 29:]
    assert np.abs(corr).max() < 0.95


def test_pixels_show_sub_pixel_moves_and_the_walls(medium):
    v = maze_view("pixels-32", medium)
    c = medium.observations[0].astype(np.float64)
    a, b = v(np.stack([c, c + [0.05, 0.0]]))
    assert 0 < np.abs(a.astype(int) - b.astype(int)).sum()  # a twentieth of a cell changes the frame
    wall_px = v.background(32)[0, 0]  # the top-left corner of every maze map is a wall
    np.testing.assert_array_equal(wall_px, [46, 52, 80])
    red = (a[..., 0] > 150) & (a[..., 1] < 120)
    assert 2 <= red.sum() <= 30  # the ball: a disc of radius 0.3 cells (4 px per cell)


def test_truth_through_a_view_is_the_mazes(medium):
    w = resolve_world("PointMaze_Medium-v3", {"view": "lift-29"})
    t = w.truth()
    assert isinstance(t, ViewedTruth) and t.observations.shape == (medium.n_states, 29)
    np.testing.assert_array_equal(t.distances, medium.distances)
    assert resolve_world("PointMaze_Medium-v3").truth().observations.shape == (medium.n_states, 2)
    with pytest.raises(BadInput, match="--at centres"):
        t.mad(t.observations[:2], t.observations[:2])


def _walks(maze, n=60, t=150, seed=0, speed=0.15):
    """Random walks of a point in the maze: steps of ``speed`` cells in a direction kept for a while
    (changed with probability 0.1 per step), moves into walls refused: a Dataset of (x, y)."""
    from madrep.collect.results import fixed_length_dataset

    rng = np.random.default_rng(seed)
    obs = np.zeros((n, t + 1, 2), np.float32)
    pos = maze.centre(maze.cells[rng.integers(maze.n_states, size=n)])
    angle = rng.uniform(0, 2 * np.pi, size=n)
    for k in range(t + 1):
        obs[:, k] = pos
        angle = np.where(rng.random(n) < 0.1, rng.uniform(0, 2 * np.pi, size=n), angle)
        nxt = pos + speed * np.stack([np.cos(angle), np.sin(angle)], 1)
        ok = maze.cell_of(nxt) >= 0
        pos = np.where(ok[:, None], nxt, pos)
        angle = np.where(ok, angle, rng.uniform(0, 2 * np.pi, size=n))
    return fixed_length_dataset(obs, np.zeros((n, t, 2), np.float32), {"policy": "walks"})


def test_exogenous_noise_coordinates_get_no_weight_and_lifts_one_unit(medium):
    ds = _walks(medium)
    xy = Coords(ds)
    np.testing.assert_array_equal(xy.weight, 1.0 / step_scale(ds))  # (x, y): the per-coordinate step units, as before
    noisy = Coords(view_dataset(ds, "distract-6", medium))
    assert noisy.dropped == 6 and (noisy.weight[2:] == 0).all()
    np.testing.assert_allclose(noisy.weight[:2], xy.weight)
    lift = Coords(view_dataset(ds, "lift-29", medium))
    assert lift.dropped == 0 and np.ptp(lift.weight) == 0  # one isotropic unit above 8 coordinates


def test_stitching_graph_through_views_matches_the_xy_graph(medium):
    from madrep.metrics import mad_metrics

    ds = _walks(medium)
    out = {}
    for name in ("xy", "lift-29", "distract-6", "pixels-24"):
        v = view_dataset(ds, name, medium)
        g = stitch_graph(v, np.random.default_rng(0), max_nodes=600, max_entries=1 << 18)
        t = ViewedTruth(medium, maze_view(name, medium))
        out[name] = mad_metrics(g.distances_between(t.observations, t.observations), t.distances)["pearson"]
        assert g.info["nodes"] == ("voxel" if name in ("xy", "distract-6") else "landmarks")
    assert out["xy"] > 0.92, out
    for name in ("lift-29", "distract-6", "pixels-24"):
        assert out[name] > out["xy"] - 0.03, out


def _learned(run, truth):
    from madrep.load import load_embedding
    from madrep.metrics import mad_metrics

    emb = load_embedding(run.path)
    return emb, mad_metrics(emb.pairwise(truth.observations), truth.distances)


def test_auto_steps_double_on_landmark_nodes(tmp_path, medium, monkeypatch):
    """--steps auto: 3000 on the (x, y) voxel graph, 6000 where the stitching graph's nodes are landmarks and the data
    hold at least LANDMARK_DATASET transitions (lowered here to this small dataset's size), 3000 on landmarks below it (the
    run stopped after one step records the resolved count)."""
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train import mad_embedding

    data = {name: view_dataset(_walks(medium, n=40), name, medium) for name in ("xy", "lift-29")}
    n = data["xy"].n_steps
    for threshold, name, steps in ((n, "xy", 3000), (n, "lift-29", 6000), (n + 1, "lift-29", 3000)):
        monkeypatch.setattr(mad_embedding, "LANDMARK_DATASET", threshold)
        run = train_embedding(data[name], tmp_path / f"{name}-{threshold}", EmbeddingConfig(), progress=False, stop_at_step=1)
        config = json.loads((run.path / "config.json").read_text())
        assert config["objective_resolved"] == "stitch" and config["config"]["steps"] == steps, (name, threshold, config["config"]["steps"])


@pytest.mark.parametrize("name", ["lift-29", "pixels-16"])
def test_auto_learns_through_a_view_and_answers_unseen_observations(tmp_path, medium, name):
    """auto picks stitch above 8 coordinates and on frames (landmark nodes); frames get the pca encoder, whose
    projection is saved with the weights (not in config.json); scored at views of cell centres never seen."""
    from madrep.train import EmbeddingConfig, train_embedding

    ds = view_dataset(_walks(medium, n=80), name, medium)
    run = train_embedding(ds, tmp_path / name, EmbeddingConfig(steps=500, eval_every=500), progress=False)
    config = json.loads((run.path / "config.json").read_text())
    assert config["objective_resolved"] == "stitch"
    assert config["arch"]["encoder"] == ("pca" if name.startswith("pixels") else "mlp")
    assert (run.path / "config.json").stat().st_size < 200_000
    emb, m = _learned(run, ViewedTruth(medium, maze_view(name, medium)))
    assert m["pearson"] > 0.9, m
    assert np.isfinite(emb.distance(ds.observations[:5], ds.observations[5:10])).all()
    if name.startswith("pixels"):  # many frames at once: the bulk projection, equal to the network's forward()
        import torch

        bulk = emb.embed_t(ds.observations[:2000])
        with torch.no_grad():
            one = torch.cat([emb.net.embed(torch.as_tensor(ds.observations[k : k + 100])) for k in range(0, 2000, 100)])
        assert len(ds.observations) >= 2000 and torch.allclose(bulk, one, atol=1e-4)


def test_frames_are_projected_through_sparse_differences_as_the_dense_product(medium, monkeypatch):
    """project_rows: frames of one background go sparse (x_0 @ M + (x - x_0) @ M) and equal the dense product; busy
    frames, a single frame and floats take the dense product; the pca encoder's bulk table and embed_t agree with
    its forward()."""
    import scipy.sparse
    import torch

    from madrep.projection import project_rows
    from madrep.models.encoders import ProjectionFeatures

    rng = np.random.default_rng(0)
    frames = maze_view("pixels-24", medium)(rng.uniform(medium.observations.min(0), medium.observations.max(0), (300, 2)))
    mat = rng.normal(size=(24 * 24 * 3, 5)).astype(np.float32)
    dense = frames.reshape(300, -1).astype(np.float64) @ mat
    calls, real_csr = [], scipy.sparse.csr_matrix
    monkeypatch.setattr(scipy.sparse, "csr_matrix", lambda *a, **k: calls.append(1) or real_csr(*a, **k))
    out = project_rows(frames, mat, chunk_bytes=4 * 24 * 24 * 3 * 64)  # chunks of 64 frames: 5 chunks
    assert len(calls) == 5 and out.dtype == np.float32
    np.testing.assert_allclose(out, dense, rtol=1e-5, atol=1e-3)
    noise = rng.integers(0, 256, (50, 24 * 24 * 3), dtype=np.uint8)  # every pixel differs: dense
    calls.clear()
    np.testing.assert_allclose(project_rows(noise, mat), noise.astype(np.float64) @ mat, rtol=1e-5, atol=1e-2)
    np.testing.assert_allclose(project_rows(frames[:1], mat), dense[:1], rtol=1e-5, atol=1e-3)
    np.testing.assert_allclose(project_rows(frames.astype(np.float32) / 255, mat), dense / 255, rtol=1e-4, atol=1e-4)
    assert calls == []
    axes = torch.as_tensor(rng.normal(size=(24 * 24 * 3, 5)), dtype=torch.float32)
    f = ProjectionFeatures(torch.rand(24 * 24 * 3), axes, torch.rand(5) + 0.5, scale=1 / 255)
    want = f(torch.as_tensor(frames)).numpy()
    np.testing.assert_allclose(f.table(frames).numpy(), want, rtol=1e-4, atol=1e-4)


def test_frame_ids_are_exact_without_sorting_the_frames(monkeypatch):
    """Repeats of wide rows (frames) are found by hashing; a hash collision falls back to exact byte ids."""
    import madrep.data.samplers as S

    rng = np.random.default_rng(0)
    frames = rng.integers(0, 3, size=(3000, 8, 8, 3)).astype(np.uint8)
    frames[100:200] = frames[0]
    frames[300] = frames[7]
    ids, first = S.observation_ids(frames)
    assert len(first) == 3000 - 100 - 1 and (ids[100:200] == ids[0]).all() and ids[300] == ids[7]
    np.testing.assert_array_equal(frames[first[ids]], frames)  # every frame is its node's first frame
    calls = []
    monkeypatch.setattr(S, "_byte_ids", lambda flat: calls.append(1) or ("exact", None))
    monkeypatch.setattr(np.random, "default_rng", lambda *a, **k: type("R", (), {"integers": lambda self, *a, **k: np.zeros(192, np.uint64)})())
    assert S.observation_ids(frames) == ("exact", None) and calls == [1]  # every hash equal: collisions, exact path


def test_bad_frames_and_mismatched_views_get_one_line(tmp_path, medium, capsys):
    """A frames dataset cut short (rows or bytes), frame encoders or --augment on vectors, frames too small for a
    network and an embedding scored through another view: one line on stderr and exit 2 each, nothing written."""
    from dataclasses import replace

    import h5py

    from madrep.cli import main
    from madrep.data import write_dataset

    ds = view_dataset(_walks(medium, n=6, t=20), "pixels-16", medium)
    good, bad = tmp_path / "px.hdf5", tmp_path / "cut.hdf5"
    write_dataset(ds, good, format="hdf5", env_id="PointMaze_Medium-v3", env_kwargs={"view": "pixels-16"})
    write_dataset(ds, bad, format="hdf5", env_id="PointMaze_Medium-v3", env_kwargs={"view": "pixels-16"})
    with h5py.File(bad, "a") as f:
        frames = f["observations"][:50]
        del f["observations"]
        f["observations"] = frames
    vec = tmp_path / "lift.hdf5"
    write_dataset(view_dataset(_walks(medium, n=6, t=20), "lift-29", medium), vec, format="hdf5", env_id="PointMaze_Medium-v3",
                  env_kwargs={"view": "lift-29"})
    assert main(["train-embedding", str(good), "--steps", "5", "--out", str(tmp_path / "emb"), "-q"]) == 0
    capsys.readouterr()
    cases = [
        (["train-embedding", str(bad), "--steps", "5", "--out", str(tmp_path / "x1"), "-q"], "observations: 50 rows"),
        (["train-embedding", str(vec), "--encoder", "cnn", "--steps", "5", "--out", str(tmp_path / "x2"), "-q"], "--encoder cnn"),
        (["eval", "mad", str(tmp_path / "emb"), "--env", "PointMaze_Medium-v3", "--env-kwargs", '{"view": "lift-29"}'], "shape"),
    ]
    cut = tmp_path / "truncated.hdf5"  # the file's last bytes lost (a copy cut short)
    cut.write_bytes(good.read_bytes()[:-20000])
    small = tmp_path / "px8.hdf5"  # frames of 8 x 8 pixels: too small for DrQ's unpadded convolutions
    write_dataset(replace(ds, observations=np.ascontiguousarray(ds.observations[:, :8, :8])), small, format="hdf5")
    cases += [
        (["train-embedding", str(cut), "--steps", "5", "--out", str(tmp_path / "x3"), "-q"], "unreadable HDF5"),
        (["train-embedding", str(vec), "--augment", "shift", "--steps", "5", "--out", str(tmp_path / "x4"), "-q"], "--augment shift"),
        (["train-gcsl", str(vec), "--encoder", "impala", "--steps", "5", "--out", str(tmp_path / "x5"), "-q"], "--encoder impala"),
        (["train-compression", str(vec), "--encoder", "cnn-thesis", "-k", "2", "--steps", "5", "--out", str(tmp_path / "x6"), "-q"], "needs frames"),
        (["train-compression", str(small), "--encoder", "drq", "-k", "2", "--steps", "5", "--out", str(tmp_path / "x7"), "-q"], "at least 15 x 15"),
    ]
    for argv, words in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("madrep: error:") and words in err[0], err
    assert not any((tmp_path / f"x{k}").exists() for k in range(1, 8))


def test_ogbench_collection_through_a_view_is_the_same_trajectories(tmp_path):
    """``collect --policy ogbench --env-kwargs '{"view": ...}'``: the xy run of the same seed, seen through the view."""
    pytest.importorskip("ogbench")
    from madrep.collect.ogbench import collect_ogbench_dataset
    from madrep.data import load_dataset
    from madrep.envs.ogbench_maze import ogbench_cell_maze

    kw = dict(seed=3, format="hdf5", max_steps=30, overwrite=False, n_envs=4)
    xy = load_dataset(collect_ogbench_dataset("pointmaze-medium-navigate-v0", 4, tmp_path / "xy.hdf5", **kw).path)
    lift = load_dataset(collect_ogbench_dataset("pointmaze-medium-navigate-v0", 4, tmp_path / "l.hdf5", view="lift-29", **kw).path)
    assert lift.observations.shape == (xy.n_steps + xy.n_episodes, 29) and lift.metadata["env_kwargs"] == {"view": "lift-29"}
    np.testing.assert_array_equal(lift.observations, maze_view("lift-29", ogbench_cell_maze("medium"))(xy.observations))
    np.testing.assert_array_equal(lift.actions, xy.actions)


def test_large_frames_are_rendered_into_a_scratch_file_and_written_in_slices(tmp_path, monkeypatch):
    """Frames from ``SCRATCH_MIN_BYTES`` up are rendered into a memory-mapped file beside the destination and
    copied into the dataset in slices of ``WRITE_CHUNK_BYTES``: the same bytes as in memory, the file gone after."""
    pytest.importorskip("ogbench")
    import madrep.data.flat as flat
    import madrep.data.scratch as scratch
    from madrep.collect.ogbench import collect_ogbench_dataset
    from madrep.data import load_dataset
    from madrep.envs.ogbench_maze import ogbench_cell_maze

    kw = dict(seed=3, format="hdf5", max_steps=30, overwrite=False, n_envs=4, view="pixels-16")
    small = collect_ogbench_dataset("pointmaze-medium-navigate-v0", 4, tmp_path / "a" / "m.hdf5", **kw)
    made = []
    real = scratch.np.memmap
    monkeypatch.setattr(scratch, "SCRATCH_MIN_BYTES", 1)
    monkeypatch.setattr(flat, "WRITE_CHUNK_BYTES", 16 * 16 * 3 * 7)  # 7 frames per slice
    monkeypatch.setattr(scratch.np, "memmap", lambda *a, **k: made.append(a[0]) or real(*a, **k))
    big = collect_ogbench_dataset("pointmaze-medium-navigate-v0", 4, tmp_path / "b" / "m.hdf5", **kw)
    assert len(made) == 1 and made[0].startswith(str(tmp_path / "b" / ".m.hdf5.")) and not any((tmp_path / "b").glob(".m.hdf5.*"))
    a, b = load_dataset(small.path), load_dataset(big.path)
    assert b.observations.shape == (124, 16, 16, 3) and big.summary["fingerprint"] == small.summary["fingerprint"]
    np.testing.assert_array_equal(b.observations, a.observations)
    xy = load_dataset(collect_ogbench_dataset("pointmaze-medium-navigate-v0", 4, tmp_path / "xy.hdf5", **{**kw, "view": "xy"}).path)
    np.testing.assert_array_equal(b.observations, maze_view("pixels-16", ogbench_cell_maze("medium"))(xy.observations))


def test_goal_episodes_through_a_view_see_frames_and_record_positions():
    """An OGBench task env seen through pixels: frames and a frame goal for the agent, (x, y) in the episode record."""
    pytest.importorskip("ogbench")
    from madrep.envs.ogbench_maze import ogbench_cell_maze
    from madrep.eval.rollouts import run_goal_episodes

    world = resolve_world("pointmaze-medium-navigate-v0", {"view": "pixels-16"})
    view = maze_view("pixels-16", ogbench_cell_maze("medium"))
    env = world.goal_env(2)
    obs, info = env.reset(seed=5)
    assert obs.shape == (16, 16, 3) and obs.dtype == np.uint8 and env.observation_space.shape == (16, 16, 3)
    np.testing.assert_array_equal(obs, view(info["position"][None])[0])
    np.testing.assert_array_equal(info["goal"], view(info["goal_position"][None])[0])
    o2, *_, info2 = env.step(np.array([1.0, 0.0]))
    assert info2["position"][0] > info["position"][0] and not np.array_equal(o2, obs)  # moved right, the frame changed
    env.close()
    seen = []

    def act(o, g, _):
        seen.append(o.shape)
        return np.tile([1.0, 0.0], (len(o), 1))

    eps = run_goal_episodes(lambda: world.goal_env(2), act, 2, seed=5, parallel=2)
    assert seen[0] == (2, 16, 16, 3)
    assert eps[0].observations.shape[1:] == (2,) and eps[0].goal.shape == (2,)  # positions, not frames
    np.testing.assert_allclose(eps[0].observations[0], info["position"])
    assert all(0.0 <= e.final_distance < 40 for e in eps)


@pytest.fixture(scope="module")
def pixels_file(tmp_path_factory, medium):
    """A tiny frames dataset (6 walks of 20 steps through pixels-16), written in the flat HDF5 layout."""
    from madrep.data import write_dataset

    path = tmp_path_factory.mktemp("px") / "px.hdf5"
    write_dataset(view_dataset(_walks(medium, n=6, t=20), "pixels-16", medium), path, format="hdf5",
                  env_id="PointMaze_Medium-v3", env_kwargs={"view": "pixels-16"})
    return path


def test_frames_are_memory_mapped_and_train_as_in_memory(tmp_path, pixels_file):
    """A frames file is read as a read-only np.memmap (flat HDF5 and a Minari dataset's flat companion), and a frame
    network trains on it to the same bytes as on the frames read into memory; the evaluation agrees too."""
    from madrep.data import load_dataset, write_dataset
    from madrep.load import load_embedding
    from madrep.train import EmbeddingConfig, train_embedding

    mapped, loaded = load_dataset(pixels_file, mmap=True), load_dataset(pixels_file, mmap=False)
    assert isinstance(mapped.observations, np.memmap) and not mapped.observations.flags.writeable
    assert not isinstance(loaded.observations, np.memmap) and mapped.observations.dtype == np.uint8
    np.testing.assert_array_equal(np.asarray(mapped.observations), loaded.observations)
    write_dataset(loaded, tmp_path / "px-minari", format="minari", env_id="PointMaze_Medium-v3")
    assert isinstance(load_dataset(tmp_path / "px-minari", mmap=True).observations, np.memmap)
    cfg = EmbeddingConfig(encoder="cnn-s4", augment="shift", objective="td-regression", steps=4, batch=16, dim=8, hidden=(16,), eval_every=4)
    train_embedding(loaded, tmp_path / "r", cfg, progress=False)
    train_embedding(mapped, tmp_path / "m", cfg, progress=False)
    assert (tmp_path / "m" / "model.safetensors").read_bytes() == (tmp_path / "r" / "model.safetensors").read_bytes()
    a, b = load_embedding(tmp_path / "m"), load_embedding(tmp_path / "r")
    np.testing.assert_array_equal(a.embed(mapped.observations[:40]), b.embed(loaded.observations[:40]))


@pytest.mark.parametrize("encoder", ["cnn", "cnn-s4", "cnn-thesis", "drq", "impala"])
def test_each_frame_encoder_trains_every_image_command_and_eval_mad_runs(tmp_path, pixels_file, encoder, capsys):
    """--encoder NAME [--augment shift] serves train-embedding, train-dynamics (on that embedding), train-gcsl and
    train-compression on frames, and eval mad scores the embedding at the frames of the cell centres."""
    from madrep.cli import main
    from madrep.load import load_compression, load_gcsl

    aug = ["--augment", "shift"] if encoder in ("cnn-s4", "drq") else []
    emb, report = tmp_path / "emb", tmp_path / "mad.json"
    assert main(["train-embedding", str(pixels_file), "--encoder", encoder, *aug, "--objective", "td-regression", "--steps", "3",
                 "--batch-size", "16", "--hidden", "16", "--dim", "8", "--out", str(emb), "-q"]) == 0
    config = json.loads((emb / "config.json").read_text())
    assert config["arch"]["encoder"] == encoder and config["arch"]["augment"] == ("shift" if aug else "none")
    assert main(["eval", "mad", str(emb), "--env", "PointMaze_Medium-v3", "--env-kwargs", '{"view": "pixels-16"}',
                 "--report", str(report)]) == 0
    m = json.loads(report.read_text())
    assert -1.0 <= m["pearson"] <= 1.0 and m["ratio_cv"] > 0
    assert main(["train-dynamics", str(pixels_file), "--embedding", str(emb), "--steps", "3", "--batch-size", "16",
                 "--out", str(tmp_path / "dyn"), "-q"]) == 0
    assert main(["train-gcsl", str(pixels_file), "--encoder", encoder, *aug, "--steps", "3", "--batch-size", "16", "--hidden", "16,",
                 "--holdout", "0", "--out", str(tmp_path / "gcsl"), "-q"]) == 0
    gcsl = load_gcsl(tmp_path / "gcsl")
    frames = np.asarray(json.loads((emb / "config.json").read_text())["arch"]["obs_shape"])
    obs = np.zeros((3, *frames), np.uint8)
    assert gcsl.config["arch"]["encoder"] == encoder and gcsl.act(obs, obs).shape == (3, 2)
    assert main(["train-compression", str(pixels_file), "--encoder", encoder, *aug, "--regions", "3", "--steps", "3", "--batch-size", "8",
                 "--restarts", "1", "--out", str(tmp_path / "comp"), "-q"]) == 0
    comp = load_compression(tmp_path / "comp")
    assert comp.arch["encoder"] == encoder and set(comp.region(obs).tolist()) <= {0, 1, 2}
    capsys.readouterr()


def test_local_units_by_hand():
    """Each node's fast step (99th percentile of its steps' lengths, nodes of >= 20 steps), averaged over its nearest
    nodes, relative to the median node, square-rooted; a node of too few steps takes its neighbours' unit, or 1 alone."""
    from madrep.data.neighbours import local_units

    lengths = np.r_[np.arange(1, 21), 2 * np.arange(1, 21), np.full(5, 100)].astype(np.float64)
    node = np.r_[np.zeros(20), np.ones(20), np.full(5, 2)].astype(np.int64)
    centres = np.array([[0.0], [1.0], [3.0]])
    # fast steps: index floor(0.99 * 19) = 18 of the sorted lengths: 19 and 38; node 2 has 5 steps, too few
    np.testing.assert_allclose(local_units(lengths, node, centres, 0), np.sqrt([19 / 28.5, 38 / 28.5, 1.0]))
    # with the nearest other node: node 0 and 1 average (19 + 38) / 2 = 28.5, node 2 takes node 1's 38
    np.testing.assert_allclose(local_units(lengths, node, centres, 1), np.sqrt([1.0, 1.0, 38 / 28.5]))


def _room_walks(n: int = 100, t: int = 200) -> np.ndarray:
    """(n, t + 1, 2) positions of n walks at one speed (0.1) in an open 10 x 10 room, turning at random, seed 0."""
    rng = np.random.default_rng(0)
    obs, pos, angle = np.zeros((n, t + 1, 2)), rng.uniform(0, 10, (n, 2)), rng.uniform(0, 2 * np.pi, n)
    for k in range(t + 1):
        obs[:, k] = pos
        angle = np.where(rng.random(n) < 0.1, rng.uniform(0, 2 * np.pi, n), angle)
        nxt = pos + 0.1 * np.stack([np.cos(angle), np.sin(angle)], 1)
        ok = ((nxt >= 0) & (nxt <= 10)).all(1)
        pos, angle = np.where(ok[:, None], nxt, pos), np.where(ok, angle, rng.uniform(0, 2 * np.pi, n))
    return obs


def test_local_units_undo_a_views_stretch():
    """Walks at one speed in an open room seen through a conformal map whose stretch grows 3.5x across it: with one unit
    the stretched side looks far (Pearson 0.89 against the room's distances); the square root of the local unit undoes
    half of the stretch's log (0.97), the full unit all of it (0.99: one speed, nothing to confuse with the stretch)."""
    from madrep.collect.results import fixed_length_dataset
    from madrep.metrics import mad_metrics

    obs = _room_walks()
    n, t = obs.shape[0], obs.shape[1] - 1

    def view(p):  # exp(z / 8): an isotropic stretch exp(x / 8) / 8
        z = np.exp((p[..., 0] + 1j * p[..., 1]) / 8)
        return np.stack([z.real, z.imag], -1).astype(np.float32)

    ds = fixed_length_dataset(view(obs), np.zeros((n, t, 2), np.float32), {"policy": "walks"})
    q = np.stack(np.meshgrid(np.arange(0.5, 10), np.arange(0.5, 10)), -1).reshape(-1, 2)
    truth = np.linalg.norm(q[:, None] - q[None], axis=-1)
    got = {}
    for units in (0, 32):
        g = stitch_graph(ds, np.random.default_rng(0), nodes="landmarks", max_nodes=600, max_entries=1 << 18, unit_neighbours=units)
        got[units] = mad_metrics(g.distances_between(view(q), view(q)), truth)
        assert g.info["unit_neighbours"] == units
    assert got[0]["pearson"] < 0.92 and got[0]["ratio_cv"] > 0.2, got
    assert got[32]["pearson"] > 0.955 and got[32]["ratio_cv"] < 0.65 * got[0]["ratio_cv"], got


def test_directional_lengths_by_hand():
    """An edge's length in the fast step along it: the 99th percentile (floor index) of |step . u| over the steps near
    its source whose direction is within |cos| > 0.8 of it (at least 10 of them), NaN where fewer point its way."""
    from madrep.data.neighbours import directional_lengths

    steps = np.r_[np.c_[np.arange(1, 13), np.zeros(12)], np.c_[np.zeros(12), np.full(12, 100.0)]]  # 12 along x, 12 along y
    centres = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 2.0], [3.0, 3.0]])
    s, d = np.array([0, 1, 0, 0]), np.array([1, 0, 2, 3])
    got = directional_lengths(steps, np.zeros(len(steps), np.int64), centres, s, d)  # every step starts in node 0
    # x-edges: lengths 1..12, index floor(0.99 * 11) = 10 -> 11 (node 1's own neighbourhood holds node 0's steps too);
    # the y-edge: 100; the diagonal edge: |cos| = 0.71 for every step, none counts
    np.testing.assert_allclose(got[:3], [1 / 11, 1 / 11, 2 / 100])
    assert np.isnan(got[3])


def test_directional_lengths_undo_an_anisotropic_view():
    """The same walks seen through a linear map that stretches one direction 4x (then rotated): one unit per node
    cannot undo it (Pearson 0.80 against the room's distances, ratio CV 0.33); the fast step along each edge undoes
    most of it (0.91, 0.21). Not all: the steps within |cos| > 0.8 of an edge include longer ones nearer the stretched
    direction, whose projections make the edge look shorter."""
    from madrep.collect.results import fixed_length_dataset
    from madrep.data.neighbours import stitch_graph
    from madrep.metrics import mad_metrics

    c, s_ = np.cos(0.5), np.sin(0.5)
    a = np.array([[c, -s_], [s_, c]]) @ np.diag([4.0, 1.0])
    view = lambda p: (p @ a.T).astype(np.float32)
    obs = _room_walks()
    ds = fixed_length_dataset(view(obs), np.zeros((obs.shape[0], obs.shape[1] - 1, 2), np.float32), {"policy": "walks"})
    q = np.stack(np.meshgrid(np.arange(0.5, 10), np.arange(0.5, 10)), -1).reshape(-1, 2)
    truth = np.linalg.norm(q[:, None] - q[None], axis=-1)
    got = {}
    for directional in (False, True):
        g = stitch_graph(ds, np.random.default_rng(0), nodes="landmarks", max_nodes=600, max_entries=1 << 18, unit_neighbours=32,
                         directional=directional)
        assert g.info["directional"] == directional
        got[directional] = mad_metrics(g.distances_between(view(q), view(q)), truth)
    assert got[False]["pearson"] < 0.85 and got[True]["pearson"] > 0.9, got
    assert got[True]["ratio_cv"] < 0.7 * got[False]["ratio_cv"], got
