"""One rule for a run evaluated on another environment (madrep.eval.env_rule.check_env): refused with one line
unless --force, by every evaluator; the observation shapes must match even with --force."""
from __future__ import annotations

import pytest

from madrep.cli import main
from madrep.envs import make
from madrep.envs.grid_walks import grid_random_walks
from madrep.errors import RunDirError
from madrep.eval.env_rule import check_env, made_on

MADE_ON, OTHER = "madrep/EmptyGridWorld-v0", "madrep/NineRooms0-v0"


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """An embedding, a dynamics model, a GCSL policy and a compression run, all made on EmptyGridWorld (2-d observations)."""
    from madrep.data import write_dataset
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.compression import CompressionConfig, train_compression
    from madrep.train.dynamics import DynamicsConfig, train_dynamics
    from madrep.train.gcsl import GCSLConfig, train_gcsl

    root = tmp_path_factory.mktemp("envrule")
    ds = grid_random_walks(make(MADE_ON, random_start=True, goal=None, max_steps=12).unwrapped, 8, seed=0)
    ds.metadata["env_id"] = MADE_ON
    data = write_dataset(ds, root / "empty.hdf5", env_id=MADE_ON)
    out = {k: root / k for k in ("emb", "dyn", "gcsl", "comp")}
    train_embedding(ds, out["emb"], EmbeddingConfig(steps=20, eval_every=20, dim=8, hidden=(16, 16)), progress=False)
    train_dynamics(ds, out["dyn"], DynamicsConfig(embedding=str(out["emb"]), steps=20, hidden=(16,), log_every=20), progress=False)
    train_gcsl(ds, out["gcsl"], GCSLConfig(steps=20, hidden=(16,), log_every=20), progress=False)
    train_compression(ds, out["comp"], CompressionConfig(n_regions=2, steps=20, batch=8, restarts=1), progress=False)
    return {k: str(v) for k, v in out.items()}, str(data)


def _evaluators(r: dict, data: str, env: str) -> dict[str, list[str]]:
    return {
        "mad": ["eval", "mad", r["emb"], "--env", env, "--pairs", "20"],
        "bottleneck": ["eval", "bottleneck", "--embedding", r["emb"], "--env", env, "--top-k", "3", "--pairs", "50"],
        "partition-embedding": ["eval", "partition", "--embedding", r["emb"], "--dataset", data, "--distance-threshold", "3", "--env", env],
        "partition-compression": ["eval", "partition", r["comp"], "--env", env],
        "plan-dist": ["eval", "plan-dist", "--embedding", r["emb"], "--dynamics", r["dyn"], "--env", env, "--episodes", "1", "-q"],
        "gcsl": ["eval", "gcsl", r["gcsl"], "--env", env, "--episodes", "1", "-q"],
        "compare": ["eval", "compare", "--env", env, "--gcsl", r["gcsl"], "--episodes", "1", "-q"],
        "shaping": ["eval", "shaping", "--embedding", r["emb"], "--env", env, "--steps", "5", "--seeds", "1"],
    }


def _one_line(capsys, argv: list[str]) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, (argv, rc, err)
    assert err.count("\n") == 1 and err.startswith("madrep: error: ") and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("evaluator", list(_evaluators({k: "" for k in ("emb", "dyn", "gcsl", "comp")}, "", "")))
def test_every_evaluator_refuses_a_run_of_another_env(runs, capsys, evaluator):
    r, data = runs
    err = _one_line(capsys, _evaluators(r, data, OTHER)[evaluator])
    assert f"made on {MADE_ON}, not on --env {OTHER}" in err and "--force" in err, err


def test_force_evaluates_it_and_the_same_env_needs_no_force(runs, capsys):
    r, data = runs
    assert main([*_evaluators(r, data, OTHER)["mad"], "--force"]) == 0
    out = capsys.readouterr().out
    assert f"{OTHER}" in out and "pearson" in out
    assert main(_evaluators(r, data, MADE_ON)["mad"]) == 0
    assert "pearson" in capsys.readouterr().out
    goal_env = "madrep/GridWorld40-v0"  # a goal-reaching world, also not the runs' own
    _one_line(capsys, _evaluators(r, data, goal_env)["gcsl"])
    assert main([*_evaluators(r, data, goal_env)["gcsl"], "--force"]) == 0
    assert "success_rate" in capsys.readouterr().out


def test_force_never_passes_another_observation_shape(runs, capsys):
    """KeyDoorGridWorld observes (x, y, key): 3 numbers, the runs take 2."""
    r, data = runs
    for name in ("mad", "gcsl", "bottleneck", "partition-compression"):
        err = _one_line(capsys, [*_evaluators(r, data, "madrep/KeyDoorGridWorld-v0")[name], "--force"])
        assert "observation shape (3,)" in err and "(2,)" in err, (name, err)


def test_the_rule_itself():
    run = {"dataset": {"env_id": "madrep/MountainCarGoal-v0"}}
    check_env("r", run, "MountainCar-v0", (2,), (2,))  # the same task: a goal wrapper is no other env
    check_env("r", {"dataset": {"env_id": None}}, OTHER, (2,), (2,))  # unrecorded: made on any
    check_env("r", {"env_id": MADE_ON}, OTHER, (2,), (2,), force=True)
    with pytest.raises(RunDirError, match="made on madrep/EmptyGridWorld-v0"):
        check_env("r", {"env_id": MADE_ON, "dataset": None}, OTHER, (2,), (2,))
    with pytest.raises(RunDirError, match=r"observation shape \(3,\)"):
        check_env("r", run, "MountainCar-v0", (3,), (2,), force=True)
    assert made_on({"env_id": "a-v0", "dataset": {"env_id": "b-v0"}}) == "a-v0"  # an agent run records its own env
    assert made_on({"dataset": {"env_id": "b-v0"}}) == "b-v0" and made_on({}) is None
