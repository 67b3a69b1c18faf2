"""Stop and resume: each command is stopped by SIGTERM at a seeded random moment (a subprocess, signalled once
its first checkpoint is on disk), then continued with ``--resume`` (in process); its final files equal an
uninterrupted run's byte for byte (CPU, one thread): weights sha256, metrics rows, summary, dataset fingerprint."""
from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from madrep.cli import main

sys.path.insert(0, str(Path(__file__).parent))
from _goal_helpers import small_grid  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
STOPPED = re.compile(r"^madrep: stopped at (step|state|episode) (\d+) of (\d+); continue with --resume$")


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """A grid dataset (and a jittered copy, every observation distinct), a tiny embedding of each."""
    from madrep.data import Dataset, load_dataset, write_dataset
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.train import EmbeddingConfig, train_embedding

    torch.set_num_threads(1)
    root = tmp_path_factory.mktemp("resume")
    ds = grid_random_walks(small_grid(), 120, seed=0)
    write_dataset(ds, root / "d.hdf5", format="hdf5")
    noisy = Dataset(**{k: getattr(ds, k) for k in ("actions", "rewards", "terminations", "truncations", "step_offsets")},
                    observations=ds.observations + np.random.default_rng(0).normal(0, 0.3, ds.observations.shape).astype(np.float32),
                    metadata=dict(ds.metadata))
    write_dataset(noisy, root / "noisy.hdf5", format="hdf5")
    cfg = EmbeddingConfig(objective="thesis-ch8", head="l1", bins=0, dim=16, hidden=(32,), steps=50, batch=64, eval_every=50, seed=0)
    train_embedding(load_dataset(root / "d.hdf5"), root / "emb", cfg, progress=False)
    train_embedding(load_dataset(root / "noisy.hdf5"), root / "emb_noisy", cfg, progress=False)
    return root


def sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def stop_then_resume(args: list[str], out: Path, seed: int, progress: str = "checkpoint.pt",
                     before_resume: Any = None) -> tuple[int, int]:
    """Run ``madrep ARGS --out OUT`` in a subprocess, SIGTERM it a seeded random moment after ``OUT/progress``
    appears, check the one-line message and exit 143, then ``--resume`` in process; (step stopped at, of)."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "madrep", *args, "--out", str(out), "--checkpoint-every", "0.05", "-q"],
                            stderr=subprocess.PIPE, text=True, env=env)
    marker = out / progress if not progress.startswith("/") else Path(progress)
    deadline = time.monotonic() + 60
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(np.random.default_rng(seed).uniform(0.0, 0.1))
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    lines = err.strip().splitlines()
    assert proc.returncode == 143, err[-2000:]
    m = STOPPED.match(lines[-1])
    assert m, lines[-1]
    step, total = int(m.group(2)), int(m.group(3))
    assert 0 < step < total
    if before_resume is not None:
        before_resume()
    assert main([*args, "--out", str(out), "--resume", "--checkpoint-every", "0.05", "-q"]) == 0
    return step, total


def same_run(a: Path, b: Path, weights: str = "model.safetensors") -> None:
    assert sha(a / weights) == sha(b / weights)
    assert (a / "summary.json").read_bytes() == (b / "summary.json").read_bytes()
    if (a / "metrics.csv").exists():
        assert (a / "metrics.csv").read_text() == (b / "metrics.csv").read_text()
        assert len((a / "metrics.csv").read_text().splitlines()) >= 3  # header + rows before and after the stop
    assert not (b / "checkpoint.pt").exists()


TRAINERS = {
    "dynamics": ["train-dynamics", "{root}/d.hdf5", "--embedding", "{root}/emb", "--steps", "300", "--batch-size", "64"],
    "gcsl": ["train-gcsl", "{root}/d.hdf5", "--steps", "300", "--batch-size", "64", "--hidden", "32,32", "--tvp"],
    "compression": ["train-compression", "{root}/d.hdf5", "--steps", "100", "--restarts", "2", "--batch-size", "16", "--regions", "4"],
}


@pytest.mark.parametrize("name", sorted(TRAINERS))
def test_trainer_stopped_by_sigterm_resumes_to_the_same_files(world, tmp_path, name):
    args = [a.format(root=world) for a in TRAINERS[name]]
    assert main([*args, "--out", str(tmp_path / "ref"), "-q"]) == 0
    step, total = stop_then_resume(args, tmp_path / "cut", seed=sorted(TRAINERS).index(name))
    same_run(tmp_path / "ref", tmp_path / "cut")
    rows = (tmp_path / "cut" / "metrics.csv").read_text().splitlines()
    assert len(rows) == len(set(rows))  # no row logged twice across the stop


def test_partition_scan_stopped_by_sigterm_resumes_to_the_same_centroids(world, tmp_path):
    args = ["train-partition", f"{world}/noisy.hdf5", "--embedding", f"{world}/emb_noisy", "--distance-threshold", "0.05"]
    assert main([*args, "--out", str(tmp_path / "ref"), "-q"]) == 0
    n_regions = json.loads((tmp_path / "ref" / "summary.json").read_text())["n_regions"]
    assert n_regions > 100
    step, total = stop_then_resume(args, tmp_path / "cut", seed=7)
    assert total == 3000  # distinct observations scanned
    same_run(tmp_path / "ref", tmp_path / "cut", weights="centroids.safetensors")


def test_resume_of_a_finished_run_or_a_changed_option_is_one_line(world, tmp_path, capsys):
    """A finished run is not resumed, nor one with other options; one killed before its first checkpoint
    starts again without the metric rows it had logged."""
    args = [a.format(root=world) for a in TRAINERS["gcsl"]]
    args[args.index("--steps") + 1] = "260"
    run = tmp_path / "g"
    assert main([*args, "--out", str(run), "-q"]) == 0
    files = {name: (run / name).read_bytes() for name in ("model.safetensors", "metrics.csv", "summary.json")}
    assert len(files["metrics.csv"].splitlines()) == 3
    capsys.readouterr()
    assert main([*args, "--out", str(run), "--resume", "-q"]) == 2
    assert "run already finished" in capsys.readouterr().err
    (run / "summary.json").unlink()
    changed = [*args[:-1], "30"] if args[-1] != "--tvp" else [*args, "--lr", "1e-3"]
    assert main([*changed, "--out", str(run), "--resume", "-q"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cannot resume, 'config' differs" in err[0]
    assert main([*args, "--out", str(run), "--resume", "-q"]) == 0  # no checkpoint: from step 1, the old rows dropped
    assert {name: (run / name).read_bytes() for name in files} == files


COLLECTORS = {
    "ddqn": ["collect", "--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "12", "--seed", "1", "--learning-starts", "50",
             "--batch-size", "16", "--hidden", "16,"],
    "ddpg": ["collect", "--env", "Pendulum-v1", "--policy", "ddpg", "--episodes", "10", "--max-steps", "25", "--seed", "0", "--learning-starts", "50",
             "--batch-size", "16", "--hidden", "16,"],
    "ogbench": ["collect", "--env", "pointmaze-medium-navigate-v0", "--policy", "ogbench", "--episodes", "3000", "--max-steps", "120"],  # ~1 s of collecting: the signal lands mid-run
}


@pytest.mark.parametrize("name", sorted(COLLECTORS))
def test_collector_stopped_by_sigterm_resumes_to_the_same_dataset(tmp_path, name, capsys):
    from madrep.data import load_dataset

    if name == "ogbench":
        pytest.importorskip("ogbench")
    args = COLLECTORS[name]
    assert main([*args, "--out", str(tmp_path / "ref.hdf5"), "-q"]) == 0
    out = tmp_path / "cut.hdf5"

    def refusals() -> None:  # the checkpoint is neither ignored nor continued with other options
        capsys.readouterr()
        assert main([*args, "--out", str(out), "-q"]) == 2
        assert "an unfinished collection to" in capsys.readouterr().err
        other = [*args[:args.index("--seed")], "--seed", "9", *args[args.index("--seed") + 2:]] if "--seed" in args else [*args, "--seed", "9"]
        assert main([*other, "--out", str(out), "--resume", "-q"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "cannot resume, 'seed' differs" in err[0]

    step, total = stop_then_resume(args, out, seed=11 + sorted(COLLECTORS).index(name), progress=str(tmp_path / ".cut.hdf5.partial" / "checkpoint.pt"),
                                   before_resume=refusals)
    ref, cut = load_dataset(tmp_path / "ref.hdf5"), load_dataset(out)
    assert cut.fingerprint() == ref.fingerprint()
    assert cut.n_episodes == total and 0 < step < total
    assert ref.metadata.get("episode_returns") == cut.metadata.get("episode_returns")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.hdf5", "ref.hdf5"]  # the checkpoint directory is gone


def test_point_maze_navigate_stopped_in_process_resumes_to_the_same_dataset(tmp_path):
    """The scripted point-maze collector, stopped by a SIGTERM to this process a seeded random moment after
    its first checkpoint (no subprocess: a no-op handler stands behind GracefulStop's for a late signal)."""
    import threading

    from madrep.collect import collect
    from madrep.collect.core import CollectConfig
    from madrep.stopping import Stopped

    pytest.importorskip("gymnasium_robotics")
    cfg = CollectConfig(policy="navigate", episodes=40, max_steps=100, n_envs=4, checkpoint_every=0.0)  # 10 batches: a stop lands
    ref = collect("PointMaze_UMaze-v3", tmp_path / "ref.hdf5", cfg, progress=False)
    marker = tmp_path / ".cut.hdf5.partial" / "checkpoint.pt"
    delay = np.random.default_rng(5).uniform(0.0, 0.05)

    def signal_after_first_checkpoint() -> None:
        while not marker.exists():
            time.sleep(0.005)
        time.sleep(delay)
        os.kill(os.getpid(), signal.SIGTERM)

    old = signal.signal(signal.SIGTERM, lambda *a: None)
    try:
        cut = tmp_path / "cut.hdf5"
        from dataclasses import replace

        threading.Thread(target=signal_after_first_checkpoint, daemon=True).start()
        with pytest.raises(Stopped) as e:
            collect("PointMaze_UMaze-v3", cut, replace(cfg, checkpoint_every=0.05), progress=False)
        assert e.value.what == "episode" and e.value.step % 4 == 0 and 0 < e.value.step < 40  # a batch boundary
        assert not cut.exists()
        res = collect("PointMaze_UMaze-v3", cut, cfg, progress=False, resume=True)
    finally:
        signal.signal(signal.SIGTERM, old)
    assert res.summary["fingerprint"] == ref.summary["fingerprint"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.hdf5", "ref.hdf5"]


def test_truncate_metrics_by_restart_then_step(tmp_path):
    """Compression's rows are keyed (restart, step): a checkpoint at restart 1, step 100 keeps restart 0's rows."""
    from madrep.runs import RunDir

    run = RunDir(tmp_path)
    for r in (0, 1):
        for s in (100, 200):
            run.log_metrics({"restart": r, "step": s, "loss": r + s / 1000})
    run.truncate_metrics((1, 100), step_key=("restart", "step"))
    assert (tmp_path / "metrics.csv").read_text().splitlines() == ["restart,step,loss", "0,100,0.1", "0,200,0.2", "1,100,1.1"]
    run.truncate_metrics(150)
    assert (tmp_path / "metrics.csv").read_text().splitlines() == ["restart,step,loss", "0,100,0.1", "1,100,1.1"]
