"""train_embedding / load_embedding / `madrep train-embedding`: accuracy at tiny budgets, determinism,
resume, safe loading and bad input."""
import json

import numpy as np
import pytest

import madrep
from madrep.cli import main
from madrep.envs.grid_walks import grid_random_walks
from madrep.data import write_dataset
from madrep.data.dataset import Dataset
from madrep.envs import worlds
from madrep.envs.grid import GridSpec, GridWorld
from madrep.envs.mad import grid_state_graph
from madrep.errors import BadInput, RunDirError
from madrep.train import EmbeddingConfig, train_embedding


def _grid(n=12, jitter=0.0):
    return GridWorld(GridSpec(layout=worlds.open_layout(n, n), max_steps=100), random_start=True, goal=None, jitter=jitter)


@pytest.fixture(scope="module")
def grid_data():
    env = _grid()
    return grid_random_walks(env, 100, seed=0), grid_state_graph(env)


@pytest.fixture(scope="module")
def grid_run(tmp_path_factory, grid_data):
    ds, graph = grid_data
    out = tmp_path_factory.mktemp("emb") / "run"
    train_embedding(ds, out, EmbeddingConfig(steps=300, eval_every=150, seed=0), eval_graph=graph, progress=False)
    return out


def _summary(run):
    return json.loads((run / "summary.json").read_text())


def test_default_reaches_high_pearson_on_small_grid(grid_run):
    s = _summary(grid_run)
    assert s["objective"] == "graph" and s["head"] == "maxmean"
    assert s["eval_pearson"] >= 0.99
    assert s["eval_ratio_cv"] <= 0.10
    rows = madrep.runs.RunDir(grid_run).read_metrics()
    assert [int(r["step"]) for r in rows] == [150, 300]
    assert float(rows[-1]["pairs_per_s"]) > 0 and float(rows[-1]["mse"]) < float(rows[0]["mse"]) * 1.5


def test_load_embedding_embed_and_distance(grid_run, grid_data):
    ds, graph = grid_data
    emb = madrep.load_embedding(grid_run)
    z = emb.embed(graph.observations)
    assert z.shape == (graph.n_states, 64) and z.dtype == np.float32
    d = emb.distance(graph.observations[:10], graph.observations[10:20])
    assert d.shape == (10,)
    one = emb.distance(graph.observations[0], graph.observations[10])
    assert np.isclose(one, d[0])
    assert np.allclose(emb.distance(graph.observations, graph.observations), 0.0, atol=1e-5)
    # queried between cells (never in the data): stays between its neighbours' answers
    mid = emb.distance(np.array([3.5, 3.0], np.float32), np.array([9.0, 9.0], np.float32))
    lo = emb.distance(np.array([[3.0, 3.0], [4.0, 3.0]], np.float32), np.array([9.0, 9.0], np.float32))
    assert lo.min() - 1.0 <= mid <= lo.max() + 1.0
    with pytest.raises(RunDirError, match="shape"):
        emb.embed(np.zeros((4, 3), np.float32))


def test_same_seed_same_weights(tmp_path, grid_data):
    ds, _ = grid_data
    cfg = dict(steps=30, eval_every=30)
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        train_embedding(ds, tmp_path / name, EmbeddingConfig(seed=seed, **cfg), progress=False)
    a, b, c = ((tmp_path / n / "model.safetensors").read_bytes() for n in "abc")
    assert a == b
    assert a != c


def test_resume_continues_bitwise(tmp_path, grid_data):
    ds, _ = grid_data
    cfg = EmbeddingConfig(steps=60, checkpoint_every=20, eval_every=20, seed=1, objective="thesis-ch8")
    train_embedding(ds, tmp_path / "full", cfg, progress=False)
    train_embedding(ds, tmp_path / "cut", cfg, progress=False, stop_at_step=45)  # interrupted after the step-40 checkpoint
    assert not (tmp_path / "cut" / "summary.json").exists() and (tmp_path / "cut" / "checkpoint.pt").exists()
    with pytest.raises(RunDirError, match="did not finish"):
        madrep.load_embedding(tmp_path / "cut")
    train_embedding(ds, tmp_path / "cut", cfg, progress=False, resume=True)
    assert (tmp_path / "full" / "model.safetensors").read_bytes() == (tmp_path / "cut" / "model.safetensors").read_bytes()
    steps = [int(r["step"]) for r in madrep.runs.RunDir(tmp_path / "cut").read_metrics()]
    assert steps == [20, 40, 60]
    with pytest.raises(RunDirError, match="already finished"):
        train_embedding(ds, tmp_path / "cut", cfg, progress=False, resume=True)


def test_tampered_or_missing_weights_are_refused(tmp_path, grid_run, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(grid_run, run)
    w = run / "model.safetensors"
    data = bytearray(w.read_bytes())
    data[-5] ^= 0xFF
    w.write_bytes(bytes(data))
    with pytest.raises(RunDirError, match="sha256"):
        madrep.load_embedding(run)
    assert main(["eval", "mad", str(run), "--env", "madrep/EmptyGridWorld-v0"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "sha256" in err
    w.unlink()
    with pytest.raises(RunDirError, match="missing"):
        madrep.load_embedding(run)


def test_asymmetric_head_beats_l1_on_cliff_walking(tmp_path):
    env = worlds.CliffWalking(random_start=True, max_steps=100, goal=None)
    ds, graph = grid_random_walks(env, 200, seed=0), grid_state_graph(env)
    res = {}
    for head in ("maxmean", "l1"):
        train_embedding(ds, tmp_path / head, EmbeddingConfig(steps=200, eval_every=200, head=head), eval_graph=graph, progress=False)
        res[head] = _summary(tmp_path / head)
    assert res["maxmean"]["eval_spearman"] > res["l1"]["eval_spearman"]
    assert res["maxmean"]["eval_ratio_cv"] < res["l1"]["eval_ratio_cv"]
    assert res["maxmean"]["eval_pearson"] >= 0.95


def test_thesis_objectives_run_and_learn(tmp_path, grid_data):
    ds, graph = grid_data
    for obj, steps in (("thesis-ch8", 100), ("thesis-ch7", 100), ("thesis-ch7-wide", 250)):
        train_embedding(ds, tmp_path / obj, EmbeddingConfig(steps=steps, eval_every=steps, objective=obj), eval_graph=graph, progress=False)
        s = _summary(tmp_path / obj)
        canonical = {"thesis-ch8": "td-regression", "thesis-ch7": "td-discounted", "thesis-ch7-wide": "td-discounted"}[obj]
        assert s["objective"] == canonical and s["eval_pearson"] > 0.8, (obj, s)
    # QRL (the fallback for observations without repeats or groups), with the local tie constraint
    train_embedding(ds, tmp_path / "qrl", EmbeddingConfig(steps=150, eval_every=150, objective="qrl", qrl_tie=0.25), eval_graph=graph, progress=False)
    s = _summary(tmp_path / "qrl")
    assert s["objective"] == "qrl" and s["eval_pearson"] > 0.8, s
    assert _summary(tmp_path / "thesis-ch7-wide")["head"] == "widenorm"
    assert _summary(tmp_path / "thesis-ch8")["head"] == "l1"


def test_cli_end_to_end_and_bad_input(tmp_path, grid_data, capsys):
    ds, _ = grid_data
    src = write_dataset(ds, tmp_path / "grid.h5", format="hdf5")
    rc = main(["train-embedding", str(src), "--out", str(tmp_path / "run"), "--steps", "40", "--eval-every", "20", "--seed", "2", "-q"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "objective" in out and "graph" in out
    cfg = json.loads((tmp_path / "run" / "config.json").read_text())
    assert cfg["config"]["steps"] == 40 and cfg["seed"] == 2 and cfg["dataset"]["fingerprint"].startswith("sha256:")
    assert cfg["arch"]["obs_shape"] == [2] and len(cfg["input_stats"]["mean"]) == 2
    # existing run refused without --overwrite
    assert main(["train-embedding", str(src), "--out", str(tmp_path / "run"), "--steps", "40", "-q"]) == 2
    assert "already exists" in capsys.readouterr().err

    # a dataset of one-step episodes carries no pair beyond d = 1
    one = Dataset.from_episodes([{"observations": np.array([[0, 0], [1, 0]], np.float32), "actions": np.zeros(1, np.int64),
                                  "rewards": np.zeros(1), "terminations": np.array([False]), "truncations": np.array([True])}] * 5)
    p1 = write_dataset(one, tmp_path / "one.h5", format="hdf5")
    assert main(["train-embedding", str(p1), "--out", str(tmp_path / "r1"), "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "single step" in err
    assert main(["train-embedding", str(src), "--out", str(tmp_path / "r2"), "--head", "nope", "-q"]) == 2
    assert "head" in capsys.readouterr().err


def test_diverging_training_stops_with_one_line(tmp_path, grid_data):
    ds, _ = grid_data
    bad = Dataset(observations=ds.observations.copy(), actions=ds.actions, rewards=ds.rewards, terminations=ds.terminations,
                  truncations=ds.truncations, step_offsets=ds.step_offsets)
    bad.observations[3, 0] = np.nan
    with pytest.raises(BadInput, match="not finite"):
        train_embedding(bad, tmp_path / "nan", EmbeddingConfig(steps=10), progress=False)
    with pytest.raises(BadInput, match="diverged"):
        train_embedding(ds, tmp_path / "div", EmbeddingConfig(steps=200, lr=1e12, lr_decay=False, objective="thesis-ch7"), progress=False)


def test_divergence_is_read_at_logging_and_names_the_first_bad_step(tmp_path, grid_data, monkeypatch):
    """The loss is not read every step (no device sync per step): a non-finite loss is found at the next
    logging or checkpoint step, reported with the step it first appeared at, before anything is saved."""
    from madrep.train.objectives import TDDiscounted

    ds, _ = grid_data
    orig = TDDiscounted.loss

    def loss(self, model, batch, step):
        value, logged = orig(self, model, batch, step)
        return (value * float("nan") if step in (7, 8) else value), logged

    monkeypatch.setattr(TDDiscounted, "loss", loss)
    cfg = EmbeddingConfig(objective="td-discounted", steps=40, eval_every=20, checkpoint_every=10)
    with pytest.raises(BadInput, match=r"training diverged: loss is nan at step 7 \(try a smaller --lr\)"):
        train_embedding(ds, tmp_path / "d", cfg, progress=False)
    assert not any((tmp_path / "d" / f).exists() for f in ("checkpoint.pt", "model.safetensors", "summary.json"))
    metrics = tmp_path / "d" / "metrics.csv"  # step 20 never logged
    assert not metrics.exists() or metrics.read_text().count("\n") <= 1


def test_jittered_observations_two_rooms(tmp_path):
    """No observation repeats; the embedding is queried at noise-free cell centres it never saw."""
    layout = worlds.put(worlds.open_layout(11, 8), {(6, y): "#" for y in range(1, 9) if y != 4})
    kw = dict(random_start=True, goal=None)
    env = GridWorld(GridSpec(layout=layout, max_steps=100), jitter=0.3, **kw)
    ds = grid_random_walks(env, 100, seed=0)
    graph = grid_state_graph(GridWorld(GridSpec(layout=layout, max_steps=100), **kw))
    train_embedding(ds, tmp_path / "j", EmbeddingConfig(steps=300, eval_every=300), eval_graph=graph, progress=False)
    s = _summary(tmp_path / "j")
    cfg = json.loads((tmp_path / "j" / "config.json").read_text())
    assert cfg["repeat_ratio"] < 0.01 and cfg["observation_groups"]["n_groups"] == graph.n_states
    assert s["objective"] == "graph" and s["eval_pearson"] >= 0.98 and s["eval_ratio_cv"] <= 0.15
    # across the wall: cells (5, 1) and (7, 1) are 2 apart in input space but 8 steps apart (through the door at (6, 4))
    emb = madrep.load_embedding(tmp_path / "j")
    assert emb.distance(np.array([5.0, 1.0], np.float32), np.array([7.0, 1.0], np.float32)) > 6.0


def test_auto_on_sparse_walks_uses_thesis_ch8_with_raw_inputs(tmp_path):
    """Few short walks on an open 20x20 grid: observed paths are detours, so auto falls back."""
    from madrep.data.samplers import action_coverage

    env = _grid(20)
    ds, graph = grid_random_walks(env, 30, seed=0, max_steps=30), grid_state_graph(env)
    assert action_coverage(ds) < 0.9 and action_coverage(grid_random_walks(env, 300, seed=0)) == 1.0
    train_embedding(ds, tmp_path / "auto", EmbeddingConfig(steps=600, eval_every=600), eval_graph=graph, progress=False)
    train_embedding(ds, tmp_path / "graph", EmbeddingConfig(steps=600, eval_every=600, objective="graph"), eval_graph=graph, progress=False)
    auto, forced = _summary(tmp_path / "auto"), _summary(tmp_path / "graph")
    cfg = json.loads((tmp_path / "auto" / "config.json").read_text())
    assert auto["objective"] == "td-regression" and cfg["arch"]["bins"] == 0
    assert auto["eval_pearson"] >= 0.97 and auto["eval_pearson"] > forced["eval_pearson"] + 0.1


def test_auto_on_continuous_states_uses_thesis_ch8(tmp_path):
    """A 2-D point mass moved by box actions in [-1, 1]^2: no observation repeats, and the learned
    distance follows the number of steps needed, the L-inf distance (rounded up)."""
    rng = np.random.default_rng(0)
    eps = []
    for _ in range(60):
        a = rng.uniform(-1, 1, size=(25, 2)).astype(np.float32)
        s = np.clip(rng.uniform(1, 7, size=2) + np.concatenate([[0, 0], *a.cumsum(0)]).reshape(-1, 2), 0, 8)
        eps.append({"observations": s.astype(np.float32), "actions": a, "rewards": np.zeros(25),
                    "terminations": np.zeros(25, bool), "truncations": np.r_[np.zeros(24, bool), True]})
    ds = Dataset.from_episodes(eps)
    train_embedding(ds, tmp_path / "auto", EmbeddingConfig(steps=800, eval_every=800), progress=False)
    cfg = json.loads((tmp_path / "auto" / "config.json").read_text())
    assert _summary(tmp_path / "auto")["objective"] == "td-regression" and cfg["arch"]["bins"] == 0
    emb = madrep.load_embedding(tmp_path / "auto")
    i, j = rng.integers(len(ds.observations), size=(2, 2000))
    x, y = ds.observations[i], ds.observations[j]
    d = np.asarray(emb.distance(x, y))
    assert np.corrcoef(d, np.abs(x - y).max(1))[0, 1] >= 0.9


def test_rooms_in_a_one_way_cycle(tmp_path):
    """Going back means going all the way round: the default (graph, two max-mean groups) keeps it."""
    import madrep.envs as E

    graph = E.exact_mad("OneWayRooms-v0", random_start=True, goal=None)
    ds = grid_random_walks(E.make("OneWayRooms-v0", random_start=True, goal=None, max_steps=100).unwrapped, 300, seed=1)
    run = train_embedding(ds, tmp_path / "r", EmbeddingConfig(steps=2000, eval_every=2000), eval_graph=graph, progress=False)
    s = run.read_summary()
    assert s["objective"] == "graph" and run.read_config()["arch"]["head_groups"] == 2
    assert s["eval_pearson"] >= 0.99 and s["eval_ratio_cv"] <= 0.06, s


def test_auto_steps_follow_the_datasets_size():
    """--steps auto: 3000 gradient steps, 6000 for stitch on landmark nodes from 100 000 transitions on, 8000 from 500 000
    transitions on (OGBench's 1M-step navigate data)."""
    from madrep.train import EmbeddingConfig
    from madrep.train.mad_embedding import auto_steps

    def ds(n):
        return Dataset(observations=np.zeros((n + 1, 1), np.float32), actions=np.zeros(n, np.int64), rewards=np.zeros(n),
                       terminations=np.zeros(n, bool), truncations=np.zeros(n, bool), step_offsets=np.array([0, n]))

    assert EmbeddingConfig().steps == 0  # the word auto
    assert auto_steps(ds(499_999)) == 3000 and auto_steps(ds(500_000)) == 8000 and auto_steps(ds(30_000)) == 3000
    assert auto_steps(ds(99_999), landmarks=True) == 3000 and auto_steps(ds(100_000), landmarks=True) == 6000
    assert auto_steps(ds(500_000), landmarks=True) == 8000
