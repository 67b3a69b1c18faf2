"""Writers under stress: killed collects leave nothing at the destination and no temporaries after the
next write; two writers of one destination: one loses cleanly; the umask is honoured; reports never
overwrite a run's files; --overwrite never deletes what madrep did not write."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from madrep.cli import main

COLLECT = [sys.executable, "-m", "madrep", "collect", "--env", "madrep/GridWorld40-v0", "--policy", "random", "--max-steps", "50", "-q"]


def _env(tmp_path: Path) -> dict:
    return {**os.environ, "MINARI_DATASETS_PATH": str(tmp_path / "minari"), "MPLBACKEND": "Agg"}


def _leftovers(parent: Path, name: str) -> list[str]:
    return sorted(p.name for p in parent.glob(f".{name}*")) if parent.exists() else []


@pytest.mark.parametrize("fmt", ["hdf5", "minari"])
def test_killed_collect_leaves_nothing_and_the_next_write_cleans_up(tmp_path, fmt):
    out = tmp_path / ("data.hdf5" if fmt == "hdf5" else "ds")
    argv = [*COLLECT, "--episodes", "4000", "--out", str(out), "--format", fmt]
    killed = 0
    for delay in (1.5, 2.5, 3.5):  # interpreter start-up ~1 s, then collecting and writing for a few seconds
        proc = subprocess.Popen(argv, env=_env(tmp_path), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(delay)
        if proc.poll() is None:
            proc.send_signal(signal.SIGKILL)
            killed += 1
        proc.wait()
        if proc.returncode == 0:  # finished before the kill: a complete dataset; start over
            assert main(["datasets", "validate", str(out)]) == 0
            import shutil

            shutil.rmtree(out) if out.is_dir() else out.unlink()
        else:
            assert not out.exists(), f"half-written {out} after a kill at {delay} s"
    assert killed >= 1
    done = subprocess.run([*COLLECT, "--episodes", "20", "--out", str(out), "--format", fmt], env=_env(tmp_path), capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert _leftovers(out.parent, out.name) == [], "stale temporaries of the killed writers survived the next write"
    assert main(["datasets", "validate", str(out)]) == 0


def test_two_writers_of_one_run_one_loses_cleanly(tmp_path):
    data = tmp_path / "d.hdf5"
    assert subprocess.run([*COLLECT, "--episodes", "60", "--out", str(data)], env=_env(tmp_path)).returncode == 0
    run = tmp_path / "run"
    argv = [sys.executable, "-m", "madrep", "train-embedding", str(data), "--out", str(run), "--steps", "1500", "-q", "--overwrite"]
    procs = [subprocess.Popen([*argv, "--seed", str(s)], env=_env(tmp_path), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
             for s in (1, 2)]
    results = [(p.wait(), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [0, 2], results
    loser = next(err for rc, err in results if rc == 2)
    assert loser.count("\n") == 1 and "being written by another madrep process" in loser
    winner_seed = next(s for (rc, _), s in zip(results, (1, 2)) if rc == 0)
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["seed"] == winner_seed
    steps = [r for r in (run / "metrics.csv").read_text().splitlines()[1:]]
    assert len(steps) == 1500 // 250  # one writer's rows, not two
    import madrep

    madrep.load_embedding(run)  # the winner's weights match its summary


def test_umask_is_honoured(tmp_path):
    from madrep.atomic import write_json

    old = os.umask(0o022)
    try:
        write_json(tmp_path / "a.json", {"x": 1})
        assert (tmp_path / "a.json").stat().st_mode & 0o777 == 0o644
    finally:
        os.umask(old)


def test_report_never_overwrites_a_run_and_overwrite_never_deletes_foreign_folders(tmp_path, capsys):
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.data import write_dataset
    import madrep.envs as E
    from madrep.train import EmbeddingConfig, train_embedding

    ds = grid_random_walks(E.make("madrep/FourRooms-v0", random_start=True, goal=None, max_steps=12).unwrapped, 8, seed=0)
    src = write_dataset(ds, tmp_path / "d.hdf5")
    run = train_embedding(ds, tmp_path / "emb", EmbeddingConfig(steps=10, eval_every=10), progress=False)
    before = (run / "summary.json").read_text()
    assert main(["eval", "mad", str(run.path), "--env", "madrep/FourRooms-v0", "--pairs", "50", "--report", str(run / "summary.json")]) == 2
    assert "own summary.json" in capsys.readouterr().err and (run / "summary.json").read_text() == before
    assert main(["eval", "mad", str(run.path), "--env", "madrep/FourRooms-v0", "--report", str(tmp_path)]) == 2
    assert "is a directory" in capsys.readouterr().err
    foreign = tmp_path / "mine"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("keep me")
    for argv in (["train-embedding", str(src), "--out", str(foreign), "--overwrite", "--steps", "5", "-q"],
                 ["datasets", "convert", str(src), str(foreign), "--overwrite"]):
        assert main(argv) == 2
        assert capsys.readouterr().err.count("\n") == 1
        assert (foreign / "notes.txt").read_text() == "keep me"
    (tmp_path / "afile").write_text("x")
    assert main(["train-embedding", str(src), "--out", str(tmp_path / "afile"), "--steps", "5", "-q"]) == 2
    assert "existing file" in capsys.readouterr().err
    assert main(["train-embedding", str(src), "--out", str(tmp_path / ("n" * 300)), "--steps", "5", "-q"]) == 2
    assert "255 bytes" in capsys.readouterr().err


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.data import write_dataset
    import madrep.envs as E
    from madrep.train import EmbeddingConfig, train_embedding

    root = tmp_path_factory.mktemp("opts")
    ds = grid_random_walks(E.make("madrep/FourRooms-v0", random_start=True, goal=None, max_steps=12).unwrapped, 8, seed=0)
    src = write_dataset(ds, root / "d.hdf5", env_id="madrep/FourRooms-v0")
    from madrep.data import load_dataset

    train_embedding(load_dataset(src), root / "emb", EmbeddingConfig(steps=10, eval_every=10, dim=8, hidden=(16, 16)), progress=False)
    return root, str(src), str(root / "emb")


BAD_OPTIONS = [
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--lr", "nan"], "--lr"),
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--lr", "-1"], "--lr"),
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--weight-decay", "nan"], "--weight-decay"),
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--holdout", "1.0"], "--holdout"),
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--hidden", "-1,-1"], "--hidden"),
    (["train-dynamics", "{src}", "--embedding", "{emb}", "--out", "{out}", "--steps", "20", "--lr", "1e6", "-q"], "diverged"),
    (["train-gcsl", "{src}", "--out", "{out}", "--lr", "nan"], "--lr"),
    (["train-gcsl", "{src}", "--out", "{out}", "--holdout", "-0.5"], "--holdout"),
    (["train-gcsl", "{src}", "--out", "{out}", "--horizon", "0"], "--horizon"),
    (["train-gcsl", "{src}", "--out", "{out}", "--hidden", "0"], "--hidden"),
    (["train-gcsl", "{src}", "--out", "{out}", "--hidden", "a,b"], "comma-separated"),
    (["train-embedding", "{src}", "--out", "{out}", "--hidden", "0"], "--hidden"),
    (["train-agent", "--agent", "ddqn-per", "--env", "KeyDoor-v0", "--steps", "10", "--out", "{out}", "--hidden", "0"], "--hidden"),
    (["train-compression", "{src}", "--regions", "2", "--out", "{out}", "--w-h", "nan"], "--w-h"),
    (["train-compression", "{src}", "--regions", "2", "--out", "{out}", "--w-d", "nan"], "--w-d"),
    (["train-compression", "{src}", "--regions", "2", "--out", "{out}", "--lr", "1e6", "--steps", "50", "--restarts", "1", "-q"], "diverged"),
    (["train-compression", "{src}", "--regions", "2", "--out", "{out}", "--input-bins", "-7"], "--input-bins"),
    (["train-embedding", "{src}", "--out", "{out}", "--lr", "-1"], "--lr"),
    (["train-embedding", "{src}", "--out", "{out}", "--weight-decay", "nan"], "--weight-decay"),
    (["train-embedding", "{src}", "--out", "{out}", "--steps", "abc"], "--steps"),
    (["train-embedding", "{src}", "--out", "{out}", "--objective", "nope"], "--objective"),
    (["eval", "bottleneck", "--embedding", "{emb}", "--dataset", "{src}", "--max-states", "0"], "--max-states"),
    (["eval", "plan-dist", "--embedding", "{emb}", "--dynamics", "{emb}", "--env", "madrep/GridWorld40-v0", "--horizon", "0"], "--horizon"),
    (["eval", "shaping", "--embedding", "{emb}", "--env", "MountainCarGoal-v0", "--scale", "nan"], "--scale"),
    (["eval", "shaping", "--embedding", "{emb}", "--env", "MountainCarGoal-v0", "--steps", "10", "--seeds", "1"], "--force"),
    (["collect", "--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "2", "--out", "{out}.hdf5", "--lr", "nan"], "--lr"),
    (["collect", "--env", "madrep/GridWorld40-v0", "--episodes", "2", "--out", "{out}.hdf5", "--format", "npz"], "suffix"),
    (["collect", "--env", "madrep/GridWorld40-v0", "--episodes", "2", "--out", "{out}", "--env-kwargs", '{"random_start": "yes please"}'], "random_start"),
    (["collect", "--env", "madrep/GridWorld40-v0", "--episodes", "2", "--out", "madrep/../../escape-v0"], "'..'"),
]


@pytest.mark.parametrize("argv,needle", BAD_OPTIONS)
def test_bad_option_values_exit_2_naming_them(small, tmp_path, capsys, argv, needle):
    root, src, emb = small
    argv = [a.replace("{src}", src).replace("{emb}", emb).replace("{out}", str(tmp_path / "out")) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err, err
    assert not (tmp_path / "out" / "summary.json").exists()


@pytest.mark.parametrize("state", ["{}", "tensor", "wrong-shape"])
def test_resume_refuses_a_checkpoint_that_is_not_this_runs(small, tmp_path, capsys, state):
    import torch

    root, src, emb = small
    out = tmp_path / "run"
    assert main(["train-embedding", src, "--out", str(out), "--steps", "40", "--checkpoint-every", "20", "-q"]) == 0
    (out / "summary.json").unlink()
    bad = {"{}": {}, "tensor": torch.zeros(3), "wrong-shape": {"net": {"encoder.net.0.weight": torch.zeros(2, 2)}}}[state]
    torch.save(bad, out / "checkpoint.pt")
    assert main(["train-embedding", src, "--out", str(out), "--steps", "40", "--checkpoint-every", "20", "-q", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "checkpoint.pt" in err, err


def test_destinations_the_file_system_refuses_give_one_line(small, tmp_path, capsys, monkeypatch):
    root, src, emb = small
    (tmp_path / "plots-file").write_text("x")
    assert main(["eval", "mad", emb, "--env", "madrep/FourRooms-v0", "--pairs", "50", "--plots", str(tmp_path / "plots-file")]) == 2
    assert "--plots" in capsys.readouterr().err
    assert main(["eval", "mad", emb, "--env", "madrep/FourRooms-v0", "--pairs", "-5"]) == 2
    assert "--pairs" in capsys.readouterr().err
    # a read-only destination (root ignores file modes, so the refusal is simulated where madrep renames into place)
    import madrep.atomic

    def refuse(src_, dst_):
        raise PermissionError(13, "Permission denied", str(dst_))

    monkeypatch.setattr(madrep.atomic.os, "replace", refuse)
    assert main(["datasets", "convert", src, str(tmp_path / "ro.hdf5")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Permission denied" in err and "ro.hdf5" in err
    assert not (tmp_path / "ro.hdf5").exists() and not list(tmp_path.glob(".ro.hdf5.tmp-*"))


def test_train_dynamics_refuses_an_embedding_of_another_observation_shape(small, tmp_path, capsys):
    import numpy as np

    from madrep.data import write_dataset
    from madrep.data.dataset import Dataset

    root, src, emb = small
    eps = [{"observations": np.random.default_rng(e).random((6, 3)).astype(np.float32), "actions": np.zeros(5, np.int64),
            "rewards": np.zeros(5), "terminations": np.zeros(5, bool), "truncations": np.r_[np.zeros(4, bool), True]} for e in range(4)]
    other = write_dataset(Dataset.from_episodes(eps), tmp_path / "3d.hdf5")
    assert main(["train-dynamics", str(other), "--embedding", emb, "--out", str(tmp_path / "dyn"), "--steps", "5", "-q"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "observation shape (3,)" in err
