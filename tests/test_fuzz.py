"""Bad input never gives a traceback: every dataset consumer x every dataset corruption, and every
evaluator x every run-directory corruption, give exit 2 with one line on stderr (or, where the input
is still valid, a result). The corruptions are built programmatically from one good dataset and one
good set of runs."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

from madrep.cli import main
from madrep.collect.grid_walks import grid_random_walks
from madrep.data import write_dataset

ENV = "madrep/FourRooms-v0"


# --------------------------------------------------------------------------- one good dataset and runs
@pytest.fixture(scope="module")
def good(tmp_path_factory):
    import madrep.envs as E
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.compression import CompressionConfig, train_compression
    from madrep.train.dynamics import DynamicsConfig, train_dynamics
    from madrep.train.gcsl import GCSLConfig, train_gcsl

    root = tmp_path_factory.mktemp("fuzz")
    env = E.make(ENV, random_start=True, goal=None, max_steps=12).unwrapped
    ds = grid_random_walks(env, 8, seed=0)
    paths = {
        "hdf5": write_dataset(ds, root / "good.hdf5", env_id=ENV, layout="episodes"),  # the corruptions edit episode groups
        "minari": write_dataset(ds, root / "good-minari", format="minari", env_id=ENV),
        "npz": write_dataset(ds, root / "good.npz", env_id=ENV),
    }
    runs = {"emb": root / "emb", "dyn": root / "dyn", "gcsl": root / "gcsl", "comp": root / "comp"}
    train_embedding(ds, runs["emb"], EmbeddingConfig(steps=20, eval_every=20, dim=8, hidden=(16, 16)), progress=False)
    train_dynamics(ds, runs["dyn"], DynamicsConfig(embedding=str(runs["emb"]), steps=20, hidden=(16, 16), log_every=20), progress=False)
    train_gcsl(ds, runs["gcsl"], GCSLConfig(steps=20, hidden=(16,), log_every=20), progress=False)
    train_compression(ds, runs["comp"], CompressionConfig(n_regions=2, steps=20, batch=8, restarts=1), progress=False)
    return root, paths, runs


# --------------------------------------------------------------------------- dataset corruptions
def _h5(path: Path, edit) -> None:
    with h5py.File(path, "r+") as f:
        edit(f)


def _replace(f, name: str, data) -> None:
    del f[name]
    f[name] = data


def _bytes(path: Path, edit) -> None:
    path.write_bytes(edit(path.read_bytes()))


def _npz(path: Path, edit) -> None:
    with np.load(path) as z:
        arrays = dict(z)
    edit(arrays)
    with open(path, "wb") as f:
        np.savez(f, **arrays)


def _obs_nan(f):
    o = f["episode_1/observations"][()].astype(np.float32)
    o[3, 0] = np.nan
    _replace(f, "episode_1/observations", o)


def _obs_inf(f):
    o = f["episode_2/observations"][()].astype(np.float32)
    o[0, 1] = np.inf
    _replace(f, "episode_2/observations", o)


H5_CORRUPTIONS = {
    "truncated": lambda p: _bytes(p, lambda b: b[: len(b) // 2]),
    "junk": lambda p: _bytes(p, lambda b: np.random.default_rng(0).bytes(len(b))),
    "empty-file": lambda p: _bytes(p, lambda b: b""),
    "meta-list": lambda p: _h5(p, lambda f: f.attrs.__setitem__("madrep_metadata", "[1, 2]")),
    "meta-not-json": lambda p: _h5(p, lambda f: f.attrs.__setitem__("madrep_metadata", "{oops")),
    "meta-number": lambda p: _h5(p, lambda f: f.attrs.__setitem__("madrep_metadata", "5")),
    "obs-nan": lambda p: _h5(p, _obs_nan),
    "obs-inf": lambda p: _h5(p, _obs_inf),
    "obs-short": lambda p: _h5(p, lambda f: _replace(f, "episode_0/observations", f["episode_0/observations"][:-2])),
    "obs-shape": lambda p: _h5(p, lambda f: _replace(f, "episode_3/observations", np.zeros((13, 3), np.float32))),
    "obs-string": lambda p: _h5(p, lambda f: _replace(f, "episode_0/observations", np.array([b"x"] * 13))),
    "obs-missing": lambda p: _h5(p, lambda f: f.__delitem__("episode_0/observations")),
    "actions-float": lambda p: _h5(p, lambda f: _replace(f, "episode_0/actions", f["episode_0/actions"][()].astype(np.float32) + 0.5)),
    "actions-range": lambda p: _h5(p, lambda f: _replace(f, "episode_0/actions", f["episode_0/actions"][()] + 97)),
    "actions-negative": lambda p: _h5(p, lambda f: _replace(f, "episode_1/actions", -1 - f["episode_1/actions"][()])),
    "actions-3d": lambda p: _h5(p, lambda f: _replace(f, "episode_0/actions", np.zeros((12, 3), np.int64))),
    "actions-missing": lambda p: _h5(p, lambda f: f.__delitem__("episode_2/actions")),
    "rewards-short": lambda p: _h5(p, lambda f: _replace(f, "episode_0/rewards", f["episode_0/rewards"][:-1])),
    "rewards-string": lambda p: _h5(p, lambda f: _replace(f, "episode_0/rewards", np.array([b"r"] * 12))),
    "terminated-midway": lambda p: _h5(p, lambda f: _replace(f, "episode_0/terminations", np.eye(1, 12, 3, dtype=bool)[0])),
    "both-flags": lambda p: _h5(p, lambda f: (_replace(f, "episode_0/terminations", np.eye(1, 12, 11, dtype=bool)[0]),
                                             _replace(f, "episode_0/truncations", np.eye(1, 12, 11, dtype=bool)[0]))),
    "no-episodes": lambda p: _h5(p, lambda f: [f.__delitem__(k) for k in list(f.keys())]),
    "empty-episode": lambda p: _h5(p, lambda f: [_replace(f, f"episode_0/{k}", f[f"episode_0/{k}"][:0 if k != "observations" else 1])
                                                 for k in ("observations", "actions", "rewards", "terminations", "truncations")]),
    "episode-group-junk": lambda p: _h5(p, lambda f: (f.__delitem__("episode_4"), f.__setitem__("episode_4", np.zeros(3)))),
}
MINARI_CORRUPTIONS = {
    "metadata-list": lambda d: (d / "data" / "metadata.json").write_text("[1, 2, 3]"),
    "metadata-not-json": lambda d: (d / "data" / "metadata.json").write_text("{not json"),
    "metadata-empty": lambda d: (d / "data" / "metadata.json").write_text(""),
    "madrep-metadata-list": lambda d: (d / "data" / "metadata.json").write_text(
        json.dumps({**json.loads((d / "data" / "metadata.json").read_text()), "madrep_metadata": [1, 2]})),
    "data-format": lambda d: (d / "data" / "metadata.json").write_text(
        json.dumps({**json.loads((d / "data" / "metadata.json").read_text()), "data_format": "arrow"})),
    "main-truncated": lambda d: (_unflat(d), _bytes(d / "data" / "main_data.hdf5", lambda b: b[: len(b) // 3])),
    "main-missing": lambda d: (d / "data" / "main_data.hdf5").unlink(),
    "main-nan": lambda d: (_unflat(d), _h5(d / "data" / "main_data.hdf5", _obs_nan)),
    "main-actions-range": lambda d: (_unflat(d), _h5(d / "data" / "main_data.hdf5",
                                                      lambda f: _replace(f, "episode_0/actions", f["episode_0/actions"][()] + 50))),
}
NPZ_CORRUPTIONS = {
    "truncated": lambda p: _bytes(p, lambda b: b[: len(b) // 2]),
    "junk": lambda p: _bytes(p, lambda b: b"PK\x03\x04" + np.random.default_rng(1).bytes(200)),
    "no-observations": lambda p: _npz(p, lambda a: a.pop("observations")),
    "terminals-short": lambda p: _npz(p, lambda a: a.__setitem__("terminals", a["terminals"][:-3])),
    "obs-nan": lambda p: _npz(p, lambda a: a.__setitem__("observations", np.where(np.arange(len(a["observations"]))[:, None] == 5, np.nan,
                                                                                a["observations"]).astype(np.float32))),
    "actions-object": lambda p: _npz(p, lambda a: a.__setitem__("actions", a["actions"].astype(str))),
    "meta-list": lambda p: _npz(p, lambda a: a.__setitem__("madrep_metadata", np.array("[1, 2]"))),
}


def _unflat(d: Path) -> None:
    (d / "data" / "madrep_flat.hdf5").unlink(missing_ok=True)  # read the episodes themselves


def _consumers(src: str, tmp: Path, runs: dict) -> dict[str, list[str]]:
    return {
        "show": ["datasets", "show", src],
        "validate": ["datasets", "validate", src],
        "convert": ["datasets", "convert", src, str(tmp / "converted.hdf5")],
        "train-embedding": ["train-embedding", src, "--out", str(tmp / "emb"), "--steps", "5", "-q"],
        "train-dynamics": ["train-dynamics", src, "--embedding", str(runs["emb"]), "--out", str(tmp / "dyn"), "--steps", "5", "-q"],
        "train-gcsl": ["train-gcsl", src, "--out", str(tmp / "gcsl"), "--steps", "5", "-q"],
        "train-compression": ["train-compression", src, "--regions", "2", "--out", str(tmp / "comp"), "--steps", "5", "--restarts", "1", "-q"],
    }


CONSUMERS = ("show", "validate", "convert", "train-embedding", "train-dynamics", "train-gcsl", "train-compression")
DATASET_CASES = ([("hdf5", c, u) for c in H5_CORRUPTIONS for u in CONSUMERS]
                 + [("minari", c, u) for c in MINARI_CORRUPTIONS for u in CONSUMERS]
                 + [("npz", c, u) for c in NPZ_CORRUPTIONS for u in CONSUMERS])


def _exit_2_one_line(capsys, argv: list[str]) -> str:
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2, (argv, rc, err)
    assert err.count("\n") == 1 and err.startswith("madrep: error: ") and "Traceback" not in err, err
    return err


@pytest.mark.parametrize("fmt,corruption,consumer", DATASET_CASES)
def test_corrupt_dataset(good, tmp_path, capsys, fmt, corruption, consumer):
    root, paths, runs = good
    if fmt == "minari":
        target = tmp_path / "bad-minari"
        shutil.copytree(paths["minari"], target)
        MINARI_CORRUPTIONS[corruption](target)
    else:
        target = tmp_path / f"bad.{fmt}"
        shutil.copyfile(paths[fmt], target)
        (H5_CORRUPTIONS if fmt == "hdf5" else NPZ_CORRUPTIONS)[corruption](target)
    _exit_2_one_line(capsys, _consumers(str(target), tmp_path, runs)[consumer])
    assert not (tmp_path / "converted.hdf5").exists()


# --------------------------------------------------------------------------- run-directory corruptions
def _summary(run: Path, edit) -> None:
    s = json.loads((run / "summary.json").read_text())
    (run / "summary.json").write_text(json.dumps(edit(s)))


def _config(run: Path, edit) -> None:
    c = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps(edit(c)))


RUN_CORRUPTIONS = {
    "missing": lambda r: shutil.rmtree(r),
    "is-a-file": lambda r: (shutil.rmtree(r), r.write_text("x")),
    "empty-dir": lambda r: [p.unlink() for p in r.iterdir()],
    "config-list": lambda r: (r / "config.json").write_text("[1, 2, 3]"),
    "config-not-json": lambda r: (r / "config.json").write_text("{nope"),
    "config-missing": lambda r: (r / "config.json").unlink(),
    "kind-wrong": lambda r: _config(r, lambda c: {**c, "kind": "something-else"}),
    "arch-missing": lambda r: _config(r, lambda c: {k: v for k, v in c.items() if k != "arch"}),
    "arch-garbage": lambda r: _config(r, lambda c: {**c, "arch": {"dim": "wide", "hidden": None}}),
    "summary-missing": lambda r: (r / "summary.json").unlink(),
    "summary-list": lambda r: (r / "summary.json").write_text("[1]"),
    "summary-no-sha": lambda r: _summary(r, lambda s: {k: v for k, v in s.items() if k != "weights_sha256"}),
    "weights-tampered": lambda r: _bytes(r / "model.safetensors", lambda b: b[:-8] + bytes(8)),
    "weights-missing": lambda r: (r / "model.safetensors").unlink(),
    "weights-junk-resigned": lambda r: (_bytes(r / "model.safetensors", lambda b: b"junk" * 10),
                                        _summary(r, lambda s: {**s, "weights_sha256": {"model.safetensors": _sha(r / "model.safetensors")}})),
}


def _sha(p: Path) -> str:
    from madrep.runs import sha256_file

    return sha256_file(p)


def _evaluators(runs: dict, data: str, tmp: Path) -> dict[str, tuple[str, list[str]]]:
    """name -> (the run it reads, argv)."""
    return {
        "eval-mad": ("emb", ["eval", "mad", str(runs["emb"]), "--env", ENV, "--pairs", "50"]),
        "eval-partition-embedding": ("emb", ["eval", "partition", "--embedding", str(runs["emb"]), "--dataset", data, "--distance-threshold", "3"]),
        "eval-bottleneck": ("emb", ["eval", "bottleneck", "--embedding", str(runs["emb"]), "--dataset", data, "--max-states", "20"]),
        "eval-plan-dist-embedding": ("emb", ["eval", "plan-dist", "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]),
                                             "--env", "madrep/GridWorld40-v0", "--episodes", "1", "-q"]),
        "eval-plan-dist-dynamics": ("dyn", ["eval", "plan-dist", "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]),
                                            "--env", "madrep/GridWorld40-v0", "--episodes", "1", "-q"]),
        "eval-gcsl": ("gcsl", ["eval", "gcsl", str(runs["gcsl"]), "--env", "madrep/GridWorld40-v0", "--episodes", "1", "-q"]),
        "eval-compare-gcsl": ("gcsl", ["eval", "compare", "--env", "madrep/GridWorld40-v0", "--gcsl", str(runs["gcsl"]), "--episodes", "1", "-q"]),
        "eval-shaping": ("emb", ["eval", "shaping", "--embedding", str(runs["emb"]), "--env", "MountainCarGoal-v0", "--steps", "10", "--seeds", "1"]),
        "eval-partition-compression": ("comp", ["eval", "partition", str(runs["comp"]), "--env", ENV]),
        "train-dynamics-embedding": ("emb", ["train-dynamics", data, "--embedding", str(runs["emb"]), "--out", str(tmp / "dyn2"), "--steps", "5", "-q"]),
    }


EVALUATORS = ("eval-mad", "eval-partition-embedding", "eval-bottleneck", "eval-plan-dist-embedding", "eval-plan-dist-dynamics", "eval-gcsl",
              "eval-compare-gcsl", "eval-shaping", "eval-partition-compression", "train-dynamics-embedding")
RUN_CASES = [(c, e) for c in RUN_CORRUPTIONS for e in EVALUATORS]


@pytest.mark.parametrize("corruption,evaluator", RUN_CASES)
def test_corrupt_run(good, tmp_path, capsys, corruption, evaluator):
    root, paths, runs = good
    copies = {k: tmp_path / k for k in runs}
    for k, src in runs.items():
        shutil.copytree(src, copies[k])
    kind, argv = _evaluators(copies, str(paths["hdf5"]), tmp_path)[evaluator]
    RUN_CORRUPTIONS[corruption](copies[kind])
    _exit_2_one_line(capsys, argv)


def test_there_are_at_least_300_cases():
    assert len(DATASET_CASES) + len(RUN_CASES) >= 300


def test_one_step_episodes_are_valid_data_but_no_pairs(tmp_path, capsys):
    from madrep.data.dataset import Dataset

    eps = [{"observations": np.array([[1.0, 1.0], [1.0, 2.0]], np.float32), "actions": np.array([1]), "rewards": np.zeros(1),
            "terminations": np.zeros(1, bool), "truncations": np.ones(1, bool)} for _ in range(5)]
    src = write_dataset(Dataset.from_episodes(eps), tmp_path / "one.hdf5")
    assert main(["datasets", "validate", str(src)]) == 0
    assert "5 episodes, 5 steps" in capsys.readouterr().out
    err = _exit_2_one_line(capsys, ["train-embedding", str(src), "--out", str(tmp_path / "emb"), "--steps", "5", "-q"])
    assert "single step" in err and not (tmp_path / "emb").exists()
