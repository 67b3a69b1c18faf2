"""Run directories: resume checks, tamper detection, weights that do not fit."""
from __future__ import annotations

import pytest
import torch

from madrep.envs.grid_walks import grid_random_walks
from madrep.envs.grid import GridSpec, GridWorld
from madrep.errors import RunDirError
from madrep.runs import WEIGHTS, RunDir


def _dataset():
    return grid_random_walks(GridWorld(GridSpec(layout=("#####", "#...#", "#####"), max_steps=10)), 5, seed=0)


def _finished(path, module):
    run = RunDir.create(path, kind="test", config={"lr": 1e-3}, dataset=_dataset(), seed=0)
    run.log_metrics({"step": 1, "loss": 0.5})
    run.write_summary({"loss": 0.5}, {WEIGHTS: run.save_weights(module.state_dict())})
    return run


def test_round_trip_resume_and_refusals(tmp_path):
    net = torch.nn.Linear(3, 2)
    _finished(tmp_path / "run", net)
    run = RunDir.open(tmp_path / "run", "test")
    loaded = run.load_into(torch.nn.Linear(3, 2))
    assert torch.equal(loaded.weight, net.weight) and run.read_metrics() == [{"step": "1", "loss": "0.5"}]
    assert run.read_config()["dataset"]["fingerprint"] == _dataset().fingerprint()
    with pytest.raises(RunDirError, match="kind is 'test'"):
        RunDir.open(tmp_path / "run", "embedding")
    with pytest.raises(RunDirError, match="already exists"):
        RunDir.create(tmp_path / "run", kind="test", config={"lr": 1e-3}, dataset=_dataset(), seed=0)
    with pytest.raises(RunDirError, match="'config' differs"):
        RunDir.create(tmp_path / "run", kind="test", config={"lr": 2e-3}, dataset=_dataset(), seed=0, resume=True)
    with pytest.raises(RunDirError, match="do not fit the recorded architecture"):
        run.load_into(torch.nn.Linear(4, 2))
    with open(tmp_path / "run" / WEIGHTS, "ab") as f:
        f.write(b"\0")
    with pytest.raises(RunDirError, match="sha256 does not match"):
        run.load_into(torch.nn.Linear(3, 2))


def test_a_dataset_file_is_recorded_by_its_absolute_path_and_resumes_by_another(tmp_path, monkeypatch):
    """A dataset named relatively is recorded absolutely (later commands run elsewhere find it); resuming with the
    same data named by another path is accepted, other data are not."""
    from madrep.data import load_dataset, write_dataset

    (tmp_path / "a").mkdir()
    write_dataset(_dataset(), tmp_path / "a" / "d.hdf5", format="hdf5")
    monkeypatch.chdir(tmp_path / "a")
    RunDir.create(tmp_path / "run", kind="test", config={"lr": 1e-3}, dataset=load_dataset("d.hdf5"), seed=0)
    recorded = RunDir.open(tmp_path / "run", "test", finished=False).read_config()["dataset"]["source"]
    assert recorded == str(tmp_path / "a" / "d.hdf5")
    monkeypatch.chdir(tmp_path)
    run = RunDir.create(tmp_path / "run", kind="test", config={"lr": 1e-3}, dataset=load_dataset("a/d.hdf5"), seed=0, resume=True)
    assert run._resumed
    other = grid_random_walks(GridWorld(GridSpec(layout=("#####", "#...#", "#####"), max_steps=10)), 6, seed=1)
    with pytest.raises(RunDirError, match="'dataset' differs"):
        RunDir.create(tmp_path / "run", kind="test", config={"lr": 1e-3}, dataset=other, seed=0, resume=True)


def test_unfinished_run_is_refused(tmp_path):
    RunDir.create(tmp_path / "run", kind="test", config={}, seed=0)
    with pytest.raises(RunDirError, match="did not finish"):
        RunDir.open(tmp_path / "run", "test")


@pytest.mark.parametrize("name", ["walks.hdf5", "walks.H5", "walks.npz"])
def test_a_run_named_like_a_dataset_file_is_refused(tmp_path, name):
    with pytest.raises(RunDirError, match="a run directory is a folder; this name ends like a dataset file"):
        RunDir.create(tmp_path / name, kind="test", config={}, seed=0)
    assert list(tmp_path.iterdir()) == []  # nothing made, no lock left behind


def test_a_run_killed_before_it_wrote_anything_is_no_obstacle(tmp_path):
    """A process killed during its setup leaves only a temporary of its config.json: the next run there (with or
    without --overwrite) removes it instead of refusing a directory that "is not a madrep run"."""
    dead = tmp_path / "run"
    dead.mkdir()
    (dead / ".config.json.tmp-999999999-x1.json").write_text("")  # no process has this pid
    run = RunDir.create(dead, kind="test", config={"lr": 1e-3}, dataset=_dataset(), seed=0)
    assert sorted(p.name for p in run.path.iterdir()) == ["config.json"]
