"""A run directory without its summary.json (its process was stopped or killed) is named as unfinished by
every reader, the command line and the Python loaders alike, with how to continue or replace it."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import madrep
import madrep.load as madrep_load
from madrep.cli import main
from madrep.errors import RunDirError

ROOT = Path(__file__).resolve().parents[1]
ENV = "madrep/NineRooms0-v0"
KINDS = ("embedding", "dynamics", "gcsl", "compression", "partition", "agent")


def _killed_embedding(tmp: Path, dataset: Path) -> Path:
    """A train-embedding run SIGKILLed while it trains: what a killed process really leaves."""
    out = tmp / "embedding"
    proc = subprocess.Popen(
        [sys.executable, "-m", "madrep", "train-embedding", str(dataset), "--out", str(out), "--steps", "1000000",
         "--dim", "4", "--hidden", "8,8", "--eval-every", "1", "-q"],
        cwd=tmp, env={**os.environ, "PYTHONPATH": str(ROOT)}, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 120
        while not (out / "metrics.csv").exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (out / "config.json").exists() and (out / "metrics.csv").exists(), "the run never started"
    return out


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, Path]:
    """One unfinished run of every kind: a really killed embedding run; the others as a killed process
    leaves them (config.json recording the kind, the dataset and the embedding; no summary.json)."""
    tmp = tmp_path_factory.mktemp("unfinished")
    dataset = tmp / "nine.hdf5"
    from madrep.collect import collect
    from madrep.collect.core import CollectConfig

    collect(ENV, dataset, CollectConfig(policy="random", episodes=4, max_steps=40, seed=0), progress=False)
    emb = _killed_embedding(tmp, dataset)
    record = json.loads((emb / "config.json").read_text())
    out = {"embedding": emb, "dataset": dataset}
    for kind in KINDS[1:]:
        run = tmp / kind
        run.mkdir()
        cfg = {**record, "kind": kind, "embedding": {"path": str(emb), "weights_sha256": "0" * 64}, "env_id": ENV}
        (run / "config.json").write_text(json.dumps(cfg))
        (run / "metrics.csv").write_text("step,loss\n1,0.5\n")
        out[kind] = run
    return out


def _assert_unfinished(message: str, run: Path, kind: str) -> None:
    lines = message.strip().splitlines()
    assert len(lines) == 1, message
    line = lines[0].removeprefix("madrep: error: ")
    assert line.startswith(f"{run}: unfinished run"), line
    assert "no summary.json" in line
    assert f"madrep train-{kind} ... --out {run} --resume" in line and "--overwrite" in line


# command, the slots it reads runs from; every slot gets an unfinished run of its kind, so the one the
# command reads first must be named
CLI_READERS = {
    "eval mad": (["eval", "mad", "{embedding}", "--env", ENV], "embedding"),
    "eval bottleneck": (["eval", "bottleneck", "--embedding", "{embedding}", "--env", ENV], "embedding"),
    "eval partition (compression)": (["eval", "partition", "{compression}", "--env", ENV], "compression"),
    "eval partition (embedding)": (["eval", "partition", "--embedding", "{embedding}", "--dataset", "{dataset}",
                                    "--distance-threshold", "3", "--env", ENV], "embedding"),
    "eval plan-dist": (["eval", "plan-dist", "--embedding", "{embedding}", "--dynamics", "{dynamics}", "--env", ENV], "embedding dynamics"),
    "eval shaping": (["eval", "shaping", "--embedding", "{embedding}", "--env", ENV], "embedding"),
    "eval gcsl": (["eval", "gcsl", "{gcsl}", "--env", ENV], "gcsl"),
    "eval compare": (["eval", "compare", "--env", ENV, "--embedding", "{embedding}", "--dynamics", "{dynamics}", "--gcsl", "{gcsl}"],
                     "embedding dynamics gcsl"),
    "eval agents": (["eval", "agents", "{agent}"], "agent"),
    "train-dynamics": (["train-dynamics", "{dataset}", "--out", "{tmp}/dyn", "--embedding", "{embedding}"], "embedding"),
    "train-partition": (["train-partition", "{dataset}", "--out", "{tmp}/part", "--embedding", "{embedding}"], "embedding"),
    "train-agent": (["train-agent", "--agent", "hrl", "--env", ENV, "--out", "{tmp}/agent", "--partition", "{partition}",
                     "--steps", "50"], "partition"),
    "train-agent (compression)": (["train-agent", "--agent", "hrl", "--env", ENV, "--out", "{tmp}/agent2", "--partition",
                                   "{compression}", "--steps", "50"], "compression"),
}


@pytest.mark.parametrize("name", sorted(CLI_READERS))
def test_every_command_names_an_unfinished_run(name, runs, tmp_path, capsys):
    args, kinds = CLI_READERS[name]
    paths = {k: str(v) for k, v in runs.items()} | {"tmp": str(tmp_path)}
    rc = main([a.format(**paths) for a in args])
    err = capsys.readouterr().err
    assert rc == 2, err
    named = [k for k in kinds.split() if err.startswith(f"madrep: error: {runs[k]}: ")]
    assert len(named) == 1, err
    _assert_unfinished(err, runs[named[0]], named[0])
    assert not (tmp_path / "dyn" / "summary.json").exists() and not (tmp_path / "part" / "summary.json").exists()


LOADERS = {
    "load_embedding": "embedding", "load_dynamics": "dynamics", "load_gcsl": "gcsl", "load_compression": "compression",
    "load_agent_run": "agent",
}


@pytest.mark.parametrize("loader", sorted(LOADERS))
def test_every_loader_names_an_unfinished_run(loader, runs):
    kind = LOADERS[loader]
    with pytest.raises(RunDirError) as e:
        getattr(madrep_load, loader)(runs[kind])
    _assert_unfinished(str(e.value), runs[kind], kind)


@pytest.mark.parametrize("kind", ["partition", "compression"])
def test_load_partition_names_an_unfinished_run(kind, runs):
    with pytest.raises(RunDirError) as e:
        madrep.load_partition(runs[kind])
    _assert_unfinished(str(e.value), runs[kind], kind)


def test_the_message_for_a_run_of_unknown_kind(tmp_path):
    (tmp_path / "config.json").write_text(json.dumps({"kind": ["not", "a", "name"]}))
    with pytest.raises(RunDirError, match=r"unfinished run .*continue it with `its training command \.\.\. --out .* --resume`"):
        madrep.runs.RunDir.open(tmp_path)
