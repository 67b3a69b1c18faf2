"""Stopping is a feature: `madrep train-agent` (every agent) and `madrep train-embedding`, stopped by SIGTERM at a
seeded random moment, write a checkpoint, print one line and exit 143; `--resume` then ends with the same files
as an uninterrupted run, byte for byte (CPU, one thread)."""
import json
import os
import re
import signal
import subprocess
import sys
import time
import zlib

import numpy as np
import pytest
import torch

from madrep import stopping
from madrep.cli import main
from madrep.data import write_dataset
from madrep.envs import worlds
from madrep.envs.grid import GridSpec, GridWorld
from madrep.envs.grid_walks import grid_random_walks
from madrep.runs import RunDir

STOPPED = re.compile(r"^madrep: stopped at step (\d+) of (\d+); continue with --resume$")
TIMING = ("wall_s", "env_steps_per_s")  # the summary's clock readings, the only fields that differ between runs

# each agent with a budget of a few hundred steps (several episodes), on the worlds it is meant for
AGENTS = {
    "q": ["--env", "NineRooms0-v0", "--steps", "1000"],
    "ddqn-per": ["--env", "NineRooms0-v0", "--steps", "300"],
    "hrl": ["--env", "NineRooms0-v0", "--steps", "300", "--partition", "known"],
    "hrl-transfer": ["--env", "NineRooms0-v0", "--steps", "200", "--partition", "known", "--pretrain-steps", "100",
                     "--task-steps", "150", "--transfer", "NineRooms0-v0"],
    "skill-smdp": ["--env", "NineRooms0-v0", "--steps", "300", "--train-every", "50", "--mad-updates", "3", "--q-replay", "5",
                   "--option-updates", "3"],
    "sil": ["--env", "NineRooms0-v0", "--steps", "300"],
    "sil-exp": ["--env", "NineRooms0-v0", "--steps", "300", "--transfer", "NineRooms0-v0", "--task-steps", "150"],
    "invariant-hrl": ["--env", "KeyDoorTreasure1-v0", "--steps", "1000"],
}


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def _seeded(name: str) -> np.random.Generator:
    return np.random.default_rng(zlib.crc32(name.encode()))


def _count_boundaries(monkeypatch) -> dict[str, int]:
    """Count the loop's checkpoint polls (one per episode boundary for the agents, one per step for train-embedding)."""
    seen = {"n": 0}
    real = stopping.GracefulStop.checkpoint_due

    def due(self, final=False):
        seen["n"] += 1
        return real(self, final)

    monkeypatch.setattr(stopping.GracefulStop, "checkpoint_due", due)
    return seen


def _signal_at(monkeypatch, k: int, signals: int = 1, checkpoint_at: int | None = None) -> None:
    """SIGTERM this process (``signals`` times) at the ``k``-th poll, i.e. while the loop runs; with ``checkpoint_at``,
    an ordinary checkpoint falls due at that earlier poll."""
    seen = {"n": 0}
    real = stopping.GracefulStop.checkpoint_due

    def due(self, final=False):
        seen["n"] += 1
        if seen["n"] == k:
            for _ in range(signals):
                os.kill(os.getpid(), signal.SIGTERM)
        if seen["n"] == checkpoint_at:
            return True
        return real(self, final)

    monkeypatch.setattr(stopping.GracefulStop, "checkpoint_due", due)


def _same_agent_run(a, b) -> None:
    for name in ("curve.csv", "option_graph.json"):
        assert (b / name).read_bytes() == (a / name).read_bytes(), name
    sa, sb = (json.loads((r / "summary.json").read_text()) for r in (a, b))
    assert {k: v for k, v in sa.items() if k not in TIMING} == {k: v for k, v in sb.items() if k not in TIMING}
    assert not (b / "checkpoint.pt").exists()


@pytest.mark.parametrize("agent", list(AGENTS))
def test_sigterm_then_resume_equals_an_uninterrupted_run(agent, tmp_path, monkeypatch, capsys):
    argv = ["train-agent", "--agent", agent, *AGENTS[agent], "--seed", "3"]
    seen = _count_boundaries(monkeypatch)
    assert main([*argv, "--out", str(tmp_path / "full")]) == 0
    n = seen["n"]
    assert n >= 3  # several episodes: a stop can fall between them
    k = int(_seeded(agent).integers(1, n))  # a seeded random episode boundary, never the last
    _signal_at(monkeypatch, k)
    capsys.readouterr()
    cut = tmp_path / "cut"
    assert main([*argv, "--out", str(cut)]) == 143
    line = capsys.readouterr().err.strip().splitlines()[-1]
    m = STOPPED.match(line)
    assert m, line
    step, total = int(m[1]), int(m[2])
    assert 0 < step < total == json.loads((tmp_path / "full" / "summary.json").read_text())["total_env_steps"]
    assert sorted(p.name for p in cut.iterdir()) == ["checkpoint.pt", "config.json"]  # nothing half-written, no summary
    assert RunDir(cut).load_checkpoint()["step"] <= step
    monkeypatch.undo()
    assert main([*argv, "--out", str(cut), "--resume"]) == 0
    _same_agent_run(tmp_path / "full", cut)


def test_second_signal_exits_at_once_and_keeps_the_last_checkpoint(tmp_path, monkeypatch, capsys):
    argv = ["train-agent", "--agent", "q", *AGENTS["q"], "--seed", "4"]
    assert main([*argv, "--out", str(tmp_path / "full")]) == 0
    _signal_at(monkeypatch, 4, signals=2, checkpoint_at=2)  # a checkpoint at the 2nd boundary, two signals at the 4th
    capsys.readouterr()
    cut = tmp_path / "cut"
    assert main([*argv, "--out", str(cut)]) == 143
    assert "stopped at" not in capsys.readouterr().err  # no checkpoint of the 4th boundary: the 2nd one stays
    ck = RunDir(cut).load_checkpoint()
    rows = (tmp_path / "full" / "curve.csv").read_text().splitlines()[1:]
    assert ck["step"] == int(rows[1].split(",")[0])  # the end of the 2nd episode
    assert not any(p.name.startswith(".checkpoint") for p in cut.iterdir())  # no temporary left beside it
    monkeypatch.undo()
    assert main([*argv, "--out", str(cut), "--resume"]) == 0
    _same_agent_run(tmp_path / "full", cut)


def test_resume_of_a_finished_agent_run_is_refused(tmp_path, capsys):
    argv = ["train-agent", "--agent", "q", "--env", "NineRooms0-v0", "--steps", "300", "--out", str(tmp_path / "r")]
    assert main(argv) == 0
    capsys.readouterr()
    assert main([*argv, "--resume"]) == 2
    assert capsys.readouterr().err.strip() == f"madrep: error: {tmp_path / 'r'}: run already finished (summary.json exists); nothing to resume"


def test_sigterm_to_a_real_process_then_resume(tmp_path):
    """The CLI in its own process: SIGTERM a seeded random moment after its first (time-based) checkpoint. 30 000 steps
    keep it training for a second or more after that checkpoint (2000 took 0.13 s on one machine: the signal came
    after the run had finished)."""
    steps = 30_000
    argv = ["train-agent", "--agent", "q", "--env", "NineRooms1-v0", "--steps", str(steps), "--seed", "5"]
    assert main([*argv, "--out", str(tmp_path / "full")]) == 0
    cut = tmp_path / "cut"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(os.path.dirname(os.path.abspath(__file__))), os.environ.get("PYTHONPATH", "")])}
    cmd = [sys.executable, "-m", "madrep", *argv, "--out", str(cut), "--threads", "1"]
    proc = subprocess.Popen([*cmd, "--checkpoint-every", "0.1"], stderr=subprocess.PIPE, text=True, env=env)
    while not (cut / "checkpoint.pt").exists() and proc.poll() is None:
        time.sleep(0.02)
    time.sleep(float(_seeded("real").uniform(0.0, 0.2)))
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 143, err
    m = STOPPED.match(err.strip().splitlines()[-1])
    assert m and 0 < int(m[1]) < int(m[2]) == steps, err
    done = subprocess.run([*cmd, "--resume"], capture_output=True, text=True, env=env, timeout=120)
    assert done.returncode == 0, done.stderr
    _same_agent_run(tmp_path / "full", cut)


@pytest.fixture(scope="module")
def walks(tmp_path_factory):
    env = GridWorld(GridSpec(layout=worlds.open_layout(8, 8), max_steps=50), random_start=True, goal=None)
    return str(write_dataset(grid_random_walks(env, 40, seed=0), tmp_path_factory.mktemp("ds") / "walks.hdf5", format="hdf5"))


def test_train_embedding_sigterm_then_resume(tmp_path, walks, monkeypatch, capsys):
    argv = ["train-embedding", walks, "--steps", "60", "--eval-every", "20", "--seed", "1", "--objective", "thesis-ch8", "--quiet"]
    assert main([*argv, "--out", str(tmp_path / "full")]) == 0
    k = int(_seeded("train-embedding").integers(1, 59))  # the poll after step k
    _signal_at(monkeypatch, k)
    capsys.readouterr()
    cut = tmp_path / "cut"
    assert main([*argv, "--out", str(cut)]) == 143
    assert capsys.readouterr().err.strip().splitlines()[-1] == f"madrep: stopped at step {k} of 60; continue with --resume"
    assert RunDir(cut).load_checkpoint()["step"] == k
    assert [int(r["step"]) for r in RunDir(cut).read_metrics()] == [s for s in (20, 40) if s <= k]
    monkeypatch.undo()
    assert main([*argv, "--out", str(cut), "--resume"]) == 0
    full, again = (RunDir(r) for r in (tmp_path / "full", cut))
    assert (cut / "model.safetensors").read_bytes() == (tmp_path / "full" / "model.safetensors").read_bytes()
    assert full.read_summary()["weights_sha256"] == again.read_summary()["weights_sha256"]
    # metrics.csv: the same rows, the same mean losses (the clock columns aside)
    assert [(r["step"], r["loss"]) for r in again.read_metrics()] == [(r["step"], r["loss"]) for r in full.read_metrics()]


def test_resume_refuses_another_world_and_a_foreign_checkpoint(tmp_path, monkeypatch, capsys):
    argv = ["train-agent", "--agent", "q", "--env", "NineRooms0-v0", "--steps", "1000", "--out", str(tmp_path / "r")]
    _signal_at(monkeypatch, 2)
    assert main(argv) == 143
    monkeypatch.undo()
    capsys.readouterr()
    other = [a if a != "NineRooms0-v0" else "NineRooms1-v0" for a in argv]
    assert main([*other, "--resume"]) == 2
    assert "cannot resume, 'env_id' differs from this command's ('NineRooms0-v0', not 'NineRooms1-v0')" in capsys.readouterr().err
    ck = RunDir(tmp_path / "r").load_checkpoint()
    ck["state"] = {"t": "object", "id": 0, "cls": "os:system", "state": {"t": "dict", "id": 1, "factory": None, "k": [], "v": []}}
    torch.save(ck, tmp_path / "r" / "checkpoint.pt")
    assert main([*argv, "--resume"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (f"madrep: error: {tmp_path / 'r' / 'checkpoint.pt'}: not a checkpoint of this run (class os:system is not one of "
                   "madrep's, torch.nn's, torch.optim's or gymnasium.spaces'); rerun with --overwrite"), err


def test_a_signal_after_the_last_episode_of_a_phase_stops_before_the_next(tmp_path, monkeypatch, capsys):
    """hrl-transfer: SIGTERM as pretraining ends (after its last episode boundary): the checkpoint is of the next
    phase, not yet begun; --resume begins it and ends as the uninterrupted run."""
    from madrep.agents.hrl.manager import HRLAgent

    argv = ["train-agent", "--agent", "hrl-transfer", *AGENTS["hrl-transfer"], "--seed", "6"]
    assert main([*argv, "--out", str(tmp_path / "full")]) == 0
    real = HRLAgent.learn
    calls = {"n": 0}

    def learn(self, *a, **kw):
        real(self, *a, **kw)
        calls["n"] += 1
        if calls["n"] == 1:  # pretraining done
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(HRLAgent, "learn", learn)
    capsys.readouterr()
    assert main([*argv, "--out", str(tmp_path / "cut")]) == 143
    assert capsys.readouterr().err.strip().splitlines()[-1] == "madrep: stopped at step 100 of 450; continue with --resume"
    ck = RunDir(tmp_path / "cut").load_checkpoint()
    assert (ck["phase"], ck["step"], ck["began"]) == (1, 0, False)
    monkeypatch.undo()
    assert main([*argv, "--out", str(tmp_path / "cut"), "--resume"]) == 0
    _same_agent_run(tmp_path / "full", tmp_path / "cut")


def test_snapshot_round_trip_keeps_shared_objects_views_layouts_and_generators(tmp_path):
    """madrep.agents.snapshot through torch.save / torch.load(weights_only=True): the graph comes back whole."""
    import collections

    from madrep.agents import snapshot

    net = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(net.parameters(), lr=0.1)
    net(torch.ones(1, 3)).sum().backward()
    opt.step()
    flat = np.arange(10.0)
    rng = np.random.default_rng(7)
    rng.random(3)
    fn = lambda x: x  # noqa: E731  (live: taken from the freshly built counterpart)
    obj = {"net": net, "opt": opt, "flat": flat, "w": flat[2:8].reshape(2, 3), "rng": rng, "rng_again": rng, "zero_d": np.array(5),
           "fortran": np.asfortranarray(np.arange(6.0).reshape(2, 3)), (1, "a"): b"\x00k", "od": collections.OrderedDict(x=np.float32(1.5)),
           "dd": collections.defaultdict(list, {3: [1]}), "fn": fn, "set": {1, 2}}
    torch.save(snapshot.pack(obj), tmp_path / "s.pt")
    back = snapshot.unpack(torch.load(tmp_path / "s.pt", weights_only=True), {"fn": fn})
    assert back["rng"] is back["rng_again"] and back["rng"].random() == rng.random()
    back["w"][0, 0] = -1.0  # still a view of its flat owner
    assert back["flat"][2] == -1.0 and flat[2] == 2.0
    assert back["zero_d"].shape == () and back["fortran"].flags.f_contiguous and back["fortran"].tolist() == obj["fortran"].tolist()
    assert back[(1, "a")] == b"\x00k" and back["od"]["x"].dtype == np.float32 and back["dd"][9] == [] and back["set"] == {1, 2}
    assert back["fn"] is fn
    p = list(back["net"].parameters())
    assert all(q is r for q, r in zip(p, back["opt"].param_groups[0]["params"]))  # the optimiser steps the network's own tensors
    assert torch.equal(back["opt"].state[p[0]]["exp_avg"], opt.state[net.weight]["exp_avg"])
    for o, n in ((opt, net), (back["opt"], back["net"])):  # one more identical step of both
        o.zero_grad()
        n(torch.ones(1, 3)).sum().backward()
        o.step()
    assert torch.equal(back["net"].weight, net.weight) and torch.equal(back["net"].bias, net.bias)
