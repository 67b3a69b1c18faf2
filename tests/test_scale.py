"""Scale-out (issue 15): --device on every network command, torchrun DDP with gloo, flat / memory-mapped data."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import madrep.envs as E
from madrep.cli import main
from madrep.envs.grid_walks import grid_random_walks
from madrep.data import load_dataset, write_dataset

ROOT = Path(__file__).resolve().parents[1]
ENV = "madrep/NineRooms0-v0"


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    env = E.make(ENV, random_start=True, goal=None, max_steps=30).unwrapped
    return write_dataset(grid_random_walks(env, 40, seed=0), tmp_path_factory.mktemp("scale") / "walks.hdf5", env_id=ENV)


@pytest.fixture(scope="module")
def goal(tmp_path_factory) -> dict:
    from _goal_helpers import build

    return build(tmp_path_factory.mktemp("goal"))  # an 8x8 multi-goal grid, its embedding, dynamics and GCSL runs


def _gap(a: dict, b: dict) -> float:
    """Largest absolute difference between two state dicts' floating-point tensors."""
    return max(float((a[k].float() - b[k].float()).abs().max()) for k in a if a[k].is_floating_point())


def _ok(argv: list[str], capsys) -> str:
    rc = main(argv)
    out = capsys.readouterr()
    assert rc == 0, out.err
    return out.out


def test_device_cpu_on_every_trainer_and_evaluator(tmp_path, data, goal, capsys):
    d, emb, comp = str(data), str(tmp_path / "emb"), str(tmp_path / "comp")
    cpu = ["--device", "cpu"]
    _ok(["train-embedding", d, "--out", emb, "--steps", "20", "--dim", "8", "--hidden", "16,16", "-q", *cpu], capsys)
    _ok(["train-dynamics", str(goal["data.hdf5"]), "--embedding", str(goal["emb"]), "--out", str(tmp_path / "dyn"),
         "--steps", "10", "--hidden", "16,16", "-q", *cpu], capsys)
    _ok(["train-gcsl", d, "--out", str(tmp_path / "gcsl"), "--steps", "10", "--hidden", "16,", "-q", *cpu], capsys)
    _ok(["train-compression", d, "--regions", "2", "--out", comp, "--steps", "10", "--restarts", "1", "-q", *cpu], capsys)
    for run in ("emb", "dyn", "gcsl", "comp"):
        cfg = json.loads((tmp_path / run / "config.json").read_text())
        assert (cfg["config"]["device"], cfg["device"]) == ("cpu", "cpu")
        assert all(t.device.type == "cpu" for t in load_file(tmp_path / run / "model.safetensors").values())
    g40 = "madrep/GridWorld40-v0"
    out = _ok(["eval", "mad", emb, "--env", ENV, "--pairs", "50", *cpu], capsys)
    assert "pearson" in out
    _ok(["eval", "plan-dist", "--embedding", str(goal["emb"]), "--dynamics", str(goal["dyn"]), "--env", g40, "--episodes", "2",
         "--n-sequences", "16", "--horizon", "2", "-q", *cpu], capsys)
    _ok(["eval", "gcsl", str(goal["gcsl"]), "--env", g40, "--episodes", "2", "-q", *cpu], capsys)
    _ok(["eval", "compare", "--env", g40, "--gcsl", str(goal["gcsl"]), "--episodes", "2", "-q", *cpu], capsys)
    _ok(["eval", "shaping", "--embedding", emb, "--env", "MountainCarGoal-v0", "--steps", "10", "--seeds", "1", "--force", *cpu], capsys)
    _ok(["eval", "partition", comp, "--env", ENV, *cpu], capsys)
    _ok(["eval", "partition", "--embedding", emb, "--dataset", d, "--distance-threshold", "3", *cpu], capsys)
    _ok(["eval", "bottleneck", "--embedding", emb, "--dataset", d, "--max-states", "20", *cpu], capsys)


def test_planner_and_loaders_on_a_named_device(goal):
    """The planner's tree rollouts run where the embedding lives; ``auto`` is the CPU on a machine without CUDA."""
    from madrep.algorithms.plan_dist import load_planner
    from madrep.device import resolve_device

    planner = load_planner(goal["emb"], goal["dyn"], seed=0, device="auto")
    want = "cuda" if torch.cuda.is_available() else "cpu"
    assert planner.device.type == planner.dynamics.model.z_mean.device.type == resolve_device("auto").type == want
    obs = np.array([[1.0, 1.0], [5.0, 2.0]], np.float32)
    a = planner.act(obs, obs[::-1].copy())
    assert a.shape == (2,) and a.dtype.kind == "i"


@pytest.mark.parametrize("argv", [
    ["train-embedding", "{d}", "--out", "{o}", "--steps", "5", "--device", "tpu"],
    ["train-gcsl", "{d}", "--out", "{o}", "--steps", "5", "--device", "cuda:x"],
    ["train-compression", "{d}", "--regions", "2", "--out", "{o}", "--steps", "5", "--device", "gpu"],
    ["train-embedding", "{d}", "--out", "{o}", "--steps", "5", "--device", "cpu", "--amp"],
    ["eval", "partition", "--embedding", "{o}", "--dataset", "{d}", "--distance-threshold", "3", "--device", "tpu"],
])
def test_bad_device_is_one_line_exit_2(tmp_path, data, capsys, argv):
    out = tmp_path / "run"
    if argv[0] == "eval":  # an existing embedding to evaluate
        assert main(["train-embedding", str(data), "--out", str(out), "--steps", "5", "--dim", "4", "--hidden", "8,8", "-q"]) == 0
        capsys.readouterr()
    rc = main([a.format(d=data, o=out) for a in argv])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and err.startswith("madrep: error: --") and ("--device" in err or "--amp" in err)
    if argv[0] != "eval":
        assert not out.exists()


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the message on a machine without CUDA")
def test_cuda_without_a_gpu_is_one_line_exit_2(tmp_path, data, capsys):
    rc = main(["train-embedding", str(data), "--out", str(tmp_path / "r"), "--steps", "5", "--device", "cuda"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and err.startswith("madrep: error: --device cuda: no CUDA device is available") and len(err.splitlines()) == 1


def test_two_gloo_processes(tmp_path, data):
    """torchrun --nproc-per-node 2: rank 0 alone writes the runs; one DDP step equals the averaged gradient of
    the two ranks' batches computed in one process (to 1e-5); stopped and resumed with 2 ranks equals the
    uninterrupted run (per-rank streams are checkpointed); a 2-rank checkpoint resumes in one process."""
    from madrep.data.dataset import Dataset  # noqa: F401
    from madrep.models import build_mad_net
    from madrep.runs import seed_everything
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train import distributed
    from madrep.train.mad_embedding import architecture, observation_stats
    from madrep.train.objectives import OBJECTIVES, DataFacts, PairModel, resolve_auto

    torchrun = Path(sys.executable).with_name("torchrun")
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{ROOT / 'tests'}", "OMP_NUM_THREADS": "1"}
    res = subprocess.run([str(torchrun), "--standalone", "--nproc-per-node", "2", str(ROOT / "tests" / "_ddp_script.py"),
                          str(data), str(tmp_path)], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    for run in ("one", "full", "split"):
        files = sorted(p.name for p in (tmp_path / run).iterdir())
        assert files == ["config.json", "metrics.csv", "model.safetensors", "summary.json"], files
        cfg, summary = (json.loads((tmp_path / run / f).read_text()) for f in ("config.json", "summary.json"))
        assert cfg["config"]["world_size"] == summary["world_size"] == 2 and summary["global_batch"] == cfg["global_batch"] == 128
    steps = [int(r.split(",")[0]) for r in (tmp_path / "split" / "metrics.csv").read_text().splitlines()[1:]]
    assert steps == [10, 20]  # one writer: no duplicated rows
    a, b = (load_file(tmp_path / r / "model.safetensors") for r in ("full", "split"))
    assert _gap(a, b) <= 1e-6

    # one DDP step = one AdamW step on the mean of the two ranks' losses (rank r's stream: rank_stream)
    ds = load_dataset(data)
    cfg = EmbeddingConfig(steps=1, batch=64, dim=8, hidden=(16, 16), seed=3, device="cpu")
    facts = DataFacts(ds, cfg.graph_min_repeat)
    name = resolve_auto(cfg, facts)
    stats = observation_stats(ds.observations)
    arch = architecture(cfg, ds, name, {}, True, stats, facts)
    nets, objectives = [], []
    for rank in (0, 1):
        rng = seed_everything(cfg.seed)
        objective = OBJECTIVES[name](cfg, ds, rng, facts)
        net = build_mad_net(arch, {k: torch.as_tensor(v, dtype=torch.float32) for k, v in stats.items()})
        objective.setup(net)
        distributed.rank_stream(rng, cfg.seed, distributed.Dist(rank, 2, rank))
        nets.append(net)
        objectives.append(objective)
    net = nets[0]
    model = PairModel(net, ds.observations, net.encoder.net, lambda x: net.encoder.features(x.reshape(len(x), -1).float()))
    loss = (objectives[0].loss(model, 64, 1)[0] + objectives[1].loss(model, 64, 1)[0]) / 2
    opt = torch.optim.AdamW(net.parameters(), lr=objectives[0].default_lr, weight_decay=cfg.weight_decay)
    loss.backward()
    opt.step()
    ddp = load_file(tmp_path / "one" / "model.safetensors")
    mine = {k: v.detach() for k, v in net.state_dict().items()}
    assert _gap(ddp, mine) <= 1e-5
    assert _gap(ddp, nets[1].state_dict()) > 1e-4  # it moved (nets[1] is the untouched initialisation)

    # the 2-rank checkpoint of "half" resumes in this single process (rank 0's stream, world size 1 from here on)
    half = tmp_path / "half"
    assert (half / "checkpoint.pt").exists() and not (half / "summary.json").exists()
    run = train_embedding(ds, half, EmbeddingConfig(steps=20, batch=64, dim=8, hidden=(16, 16), eval_every=10, checkpoint_every=10,
                                                    seed=3, device="cpu"), progress=False, resume=True)
    summary = run.read_summary()
    assert summary["world_size"] == 1 and summary["global_batch"] == 64
    assert json.loads((half / "config.json").read_text())["config"]["world_size"] == 2  # the run was created by 2 ranks
    c = load_file(half / "model.safetensors")
    assert 0 < _gap(a, c) < 1.0  # the same start, 10 steps on half the batch


def test_memory_mapped_training_matches_in_memory(tmp_path, data, monkeypatch):
    """A memory-mapped dataset whose input features are computed per batch (as on datasets too large for
    a feature table) trains to the same weights as the data read into memory with the table."""
    import madrep.train.mad_embedding as me
    from madrep.train import EmbeddingConfig, train_embedding

    cfg = EmbeddingConfig(steps=20, dim=8, hidden=(16, 16), eval_every=20, seed=1, device="cpu")
    train_embedding(load_dataset(data, mmap=False), tmp_path / "r", cfg, progress=False)
    mapped = load_dataset(data, mmap=True)
    assert isinstance(mapped.observations, np.memmap) and not mapped.observations.flags.writeable
    monkeypatch.setattr(me, "FEATURE_TABLE_BYTES", 0)
    train_embedding(mapped, tmp_path / "m", cfg, progress=False)
    assert (tmp_path / "m" / "model.safetensors").read_bytes() == (tmp_path / "r" / "model.safetensors").read_bytes()
    os.environ["MADREP_MMAP"] = "1"
    try:
        assert isinstance(load_dataset(data).actions, np.memmap)
    finally:
        del os.environ["MADREP_MMAP"]
    shutil.rmtree(tmp_path / "m")


def test_rank_seeds_never_collide_across_seeds_and_ranks():
    from madrep.train.distributed import Dist, rank_seed

    assert rank_seed(7, Dist()) == 7  # one process: the seed itself
    seeds = {rank_seed(s, Dist(rank=r, world_size=4)) for s in range(50) for r in range(4)}
    assert len(seeds) == 200  # the old seed * 1000 + rank gave seed 0 rank 1 the stream of seed 1 rank 0
