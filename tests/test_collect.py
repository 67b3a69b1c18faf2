"""``madrep collect``: round trips through the data layer, interruption safety, bad input, seeds."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import madrep.envs as menvs
from madrep.cli import main
from madrep.collect import collect, grid_random_walks
from madrep.collect.core import CollectConfig
from madrep.data import load_dataset

ARRAYS = ("observations", "actions", "rewards", "terminations", "truncations", "step_offsets")
TINY_DDQN = {"learning_starts": 50, "batch_size": 16, "hidden": (16,)}
NINE_ROOMS_WALKS = {"random_start": True, "max_steps": 100, "goal": None}


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir()) if parent.exists() else []


def test_grid_random_walks_round_trip_bit_for_bit(tmp_path):
    res = collect("madrep/NineRooms0-v0", tmp_path / "walks", CollectConfig(policy="random", episodes=30, seed=3), env_kwargs=NINE_ROOMS_WALKS, progress=False)
    ds = load_dataset(res.path)
    env = menvs.make("madrep/NineRooms0-v0", **NINE_ROOMS_WALKS).unwrapped
    ref = grid_random_walks(env, 30, 3)  # the same batched walks, produced independently
    for name in ARRAYS:
        a, b = getattr(ds, name), getattr(ref, name)
        assert a.dtype == b.dtype and a.shape == b.shape, name
        np.testing.assert_array_equal(a, b, err_msg=name)
    assert ds.n_episodes == 30 and ds.n_steps == 3000 and res.summary["steps"] == 3000
    meta = ds.metadata
    assert meta["env_id"] == "madrep/NineRooms0-v0" and meta["policy"] == "random" and meta["seed"] == 3
    assert meta["env_kwargs"] == NINE_ROOMS_WALKS and meta["episodes"] == 30
    np.testing.assert_array_equal(meta["episode_returns"], ds.episode_returns())


def test_ddqn_collect_round_trip_and_metadata(tmp_path):
    res = collect("CartPole-v1", tmp_path / "cp", CollectConfig(policy="ddqn", episodes=8, seed=1), progress=False, agent_options=TINY_DDQN)
    ds = load_dataset(res.path)
    assert ds.fingerprint() == res.summary["fingerprint"]
    assert ds.n_episodes == 8 and ds.actions.dtype == np.int64 and ds.observations.dtype == np.float32
    assert ds.observations.shape == (ds.n_steps + 8, 4)
    meta = ds.metadata
    assert meta["policy"] == "ddqn" and meta["env_id"] == "CartPole-v1" and meta["seed"] == 1
    assert meta["agent_config"]["hidden"] == [16] and meta["agent_config"]["per"] is True
    assert meta["agent_config"]["learning_starts"] == 50
    np.testing.assert_allclose(meta["episode_returns"], ds.episode_returns())
    np.testing.assert_array_equal(ds.rewards, 1.0)  # env rewards are recorded, unshaped
    last = ds.step_offsets[1:] - 1
    assert np.all(ds.terminations[last] | ds.truncations[last])
    inner = np.setdiff1d(np.arange(ds.n_steps), last)
    assert not (ds.terminations[inner] | ds.truncations[inner]).any()
    # a second, identical collect reproduces the dataset exactly
    again = collect("CartPole-v1", tmp_path / "again", CollectConfig(policy="ddqn", episodes=8, seed=1), progress=False, agent_options=TINY_DDQN)
    assert again.summary["fingerprint"] == res.summary["fingerprint"]


def test_mountaincar_ddqn_preset_under_user_overrides():
    from madrep.agents.presets import agent_config

    base = agent_config("ddqn")
    for env_id in ("MountainCar-v0", "madrep/MountainCarGoal-v0"):
        cfg = agent_config("ddqn", None, env_id)
        assert (cfg.lr, cfg.gamma, cfg.hidden, cfg.train_freq, cfg.per) == (4e-3, 0.98, (256, 256), 16, False)
    over = agent_config("ddqn", {"lr": 1e-4, "gamma": None}, "MountainCar-v0")
    assert over.lr == 1e-4 and over.gamma == 0.98  # the user's value wins, None keeps the preset
    assert agent_config("ddqn", None, "CartPole-v1") == base and agent_config("ddpg", None, "MountainCar-v0") == agent_config("ddpg")


def test_vector_random_collect_is_seeded_and_well_formed(tmp_path):
    a = collect("CartPole-v1", tmp_path / "a", CollectConfig(policy="random", episodes=120, seed=4), progress=False)
    b = collect("CartPole-v1", tmp_path / "b", CollectConfig(policy="random", episodes=120, seed=4), progress=False)
    c = collect("CartPole-v1", tmp_path / "c", CollectConfig(policy="random", episodes=120, seed=5), progress=False)
    assert a.summary["fingerprint"] == b.summary["fingerprint"] != c.summary["fingerprint"]
    ds = load_dataset(a.path)
    assert ds.n_episodes == 120
    assert 15 < ds.episode_lengths.mean() < 30  # random CartPole lasts ~22 steps
    np.testing.assert_array_equal(ds.rewards, 1.0)  # no NEXT_STEP reset steps leaked in
    # consecutive observations within an episode follow CartPole's dynamics: |Δx| ≤ τ·|ẋ| + slack
    obs = ds.observations
    idx = ds.step_obs_index()
    assert np.abs(obs[idx + 1, 0] - obs[idx, 0]).max() < 0.1
    assert ds.metadata["n_envs"] == 16


def test_ddpg_collect_pendulum_actions_in_bounds(tmp_path):
    opts = {"learning_starts": 100, "batch_size": 16, "hidden": "16"}
    res = collect("Pendulum-v1", tmp_path / "pd.hdf5", CollectConfig(policy="ddpg", episodes=2, format="hdf5", seed=0), progress=False, agent_options=opts)
    ds = load_dataset(res.path)
    assert ds.actions.shape == (400, 1) and ds.actions.dtype == np.float32
    assert np.abs(ds.actions).max() <= 2.0 and ds.truncations.sum() == 2
    assert ds.metadata["agent_config"]["actor_hidden"] == [16] and ds.metadata["agent_config"]["noise"] == "gaussian"


def test_goal_task_random_collect(tmp_path):
    res = collect("madrep/MountainCarGoal-v0", tmp_path / "mc", CollectConfig(policy="random", episodes=3, seed=0, max_steps=50), progress=False)
    ds = load_dataset(res.path)
    assert ds.n_episodes == 3 and ds.n_steps == 150 and ds.metadata["max_steps"] == 50


def test_keyboard_interrupt_midway_leaves_no_dataset(tmp_path, monkeypatch):
    from gymnasium.envs.classic_control.cartpole import CartPoleEnv

    calls = {"n": 0}
    real_step = CartPoleEnv.step

    def step(self, action):
        calls["n"] += 1
        if calls["n"] == 300:
            raise KeyboardInterrupt
        return real_step(self, action)

    monkeypatch.setattr(CartPoleEnv, "step", step)
    out = tmp_path / "sub" / "ds"
    with pytest.raises(KeyboardInterrupt):
        collect("CartPole-v1", out, CollectConfig(policy="ddqn", episodes=500, seed=0), progress=False, agent_options=TINY_DDQN)
    assert calls["n"] == 300
    assert not out.exists() and _leftovers(out.parent) == []


def test_sigint_to_cli_leaves_no_dataset_only_its_checkpoint(tmp_path):
    out = tmp_path / "ds"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "madrep", "collect", "--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "100000",
         "--out", str(out), "--seed", "0", "--learning-starts", "50", "--batch-size", "16", "--hidden", "16,", "--checkpoint-every", "0.2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # background shells ignore SIGINT
    )
    deadline = time.monotonic() + 60
    while not (tmp_path / ".ds.partial" / "checkpoint.pt").exists() and time.monotonic() < deadline:
        time.sleep(0.02)  # until learning is under way: its first checkpoint
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    # the episode in progress ends, its checkpoint is written (madrep.collect.partial), exit 128 + SIGINT
    assert proc.returncode == 130, err
    assert re.fullmatch(r"madrep: stopped at episode \d+ of 100000; continue with --resume", err.strip().splitlines()[-1])
    assert not out.exists() and _leftovers(tmp_path) == [".ds.partial"]
    assert sorted(p.name for p in (tmp_path / ".ds.partial").iterdir()) == ["checkpoint.pt", "config.json"]


@pytest.mark.parametrize("argv, needle", [
    (["--env", "NoSuchEnv-v0", "--episodes", "2"], "--env"),
    (["--env", "madrep/NoSuchWorld-v0", "--episodes", "2"], "unknown env"),
    (["--env", "CartPole-v1", "--policy", "sarsa", "--episodes", "2"], "--policy"),
    (["--env", "Pendulum-v1", "--policy", "ddqn", "--episodes", "2"], "discrete"),
    (["--env", "CartPole-v1", "--policy", "ddpg", "--episodes", "2"], "continuous"),
    (["--env", "CartPole-v1", "--episodes", "0"], "--episodes"),
    (["--env", "CartPole-v1", "--episodes", "2", "--env-kwargs", "{bad"], "--env-kwargs"),
    (["--env", "CartPole-v1", "--episodes", "2", "--env-kwargs", '{"nope": 1}'], "--env-kwargs"),
    (["--env", "CartPole-v1", "--episodes", "2", "--format", "csv"], "--format"),
    (["--env", "CartPole-v1", "--episodes", "2", "--lr", "0.1"], "agent options"),
    (["--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "2", "--lr", "-1"], "--lr"),
    (["--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "2", "--noise", "ou"], "'noise'"),
    (["--env", "Pendulum-v1", "--policy", "ddpg", "--episodes", "2", "--noise", "pink"], "--noise"),
    (["--env", "CartPole-v1", "--policy", "ddqn", "--episodes", "2", "--agent-config", '{"nope": 1}'], "'nope'"),
    (["--env", "CartPole-v1", "--episodes", "2", "--max-steps", "0"], "--max-steps"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, argv, needle):
    out = tmp_path / "never"
    rc = main(["collect", *argv, "--out", str(out), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1 and err.startswith("madrep: error: ") and needle in err, err
    assert not out.exists()


def test_existing_destination_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "ds.hdf5"
    args = ["collect", "--env", "CartPole-v1", "--episodes", "3", "--out", str(out), "--format", "hdf5", "--quiet"]
    assert main(args + ["--seed", "1"]) == 0
    first = load_dataset(out).fingerprint()
    capsys.readouterr()
    assert main(args + ["--seed", "2"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert load_dataset(out).fingerprint() == first
    assert main(args + ["--seed", "2", "--overwrite"]) == 0
    printed = capsys.readouterr().out
    assert "Steps / s" in printed and str(out) in printed
    assert load_dataset(out).fingerprint() != first


def test_cli_same_seed_same_fingerprint(tmp_path):
    fps = []
    for name in ("x", "y"):
        out = tmp_path / name
        assert main(["collect", "--env", "madrep/NineRooms0-v0", "--episodes", "20", "--out", str(out), "--seed", "7",
                     "--env-kwargs", '{"random_start": true, "max_steps": 50, "goal": null}', "--quiet"]) == 0
        fps.append(load_dataset(out).fingerprint())
    assert fps[0] == fps[1]


def test_help_lists_options_and_defaults(capsys, monkeypatch):
    monkeypatch.setenv("COLUMNS", "200")
    assert main(["collect", "--help"]) == 0
    out = capsys.readouterr().out
    for opt in ("--env", "--policy", "--episodes", "--out", "--seed", "--format", "--env-kwargs", "--max-steps",
                "--overwrite", "--quiet", "--lr", "--gamma", "default: random", "else minari"):
        assert opt in out, opt
