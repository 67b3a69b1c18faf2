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
from madrep.envs.grid_walks import grid_random_walks
from madrep.data import write_dataset

ENV = "madrep/FourRooms-v0"


@pytest.fixture(scope="module", autouse=True)
def _command_built_once():
    """madrep.cli.main(argv) as the console script runs it, but typer's click command is built once for the module,
    not on every call (0.05-0.1 s each, most of a refused case's time): the command tree is the same every time."""
    import functools

    import typer.main

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(typer.main, "get_command", functools.lru_cache(maxsize=None)(typer.main.get_command))
        yield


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


# --------------------------------------------------------------------------- every field of every file, fuzzed by type
# The cases come from madrep.schemas: each field a schema names (nested ones too) is set to each value of FUZZ; a
# document the schema refuses must be refused by every reader of that file with one line naming the file and field.
HUGE_FLOAT = "__fuzz_1e309__"  # written as the JSON number 1e309 (inf once parsed)
FUZZ = {"string": "x", "list": [1, "a"], "null": None, "object": {"k": {"n": 1}}, "1e309": HUGE_FLOAT, "10**30": 10**30, "negative": -7}


def _dumps(doc) -> str:
    return json.dumps(doc).replace(f'"{HUGE_FLOAT}"', "1e309")


def _loads_back(doc):
    return json.loads(_dumps(doc))


def _submodels(annotation):
    """(nested schema, is it a list of them) inside a field's annotation (Optional, unions, lists unwrapped)."""
    import typing

    from madrep.schemas import Schema

    if isinstance(annotation, type) and issubclass(annotation, Schema):
        return [(annotation, False)]
    out = []
    origin = typing.get_origin(annotation)
    for arg in typing.get_args(annotation):
        out += [(m, True) if origin is list else (m, listed) for m, listed in _submodels(arg)]
    return out


def schema_paths(model, prefix=()):
    """Every field path a schema declares: ("arch", "hidden"), ("options", 0, "outcomes"), ..."""
    for name, field in model.model_fields.items():
        yield (*prefix, name)
        for sub, listed in _submodels(field.annotation):
            yield from schema_paths(sub, (*prefix, name, 0) if listed else (*prefix, name))


def _with(doc, path, value):
    """A copy of ``doc`` with ``value`` at ``path``; None when a parent of the path is not in the document."""
    out = json.loads(json.dumps(doc))
    node = out
    for part in path[:-1]:
        ok = part in node if isinstance(node, dict) else isinstance(node, list) and part < len(node)
        if not ok or not isinstance(node[part], (dict, list)):
            return None
        node = node[part]
    if isinstance(node, list) and path[-1] >= len(node):
        return None
    node[path[-1]] = value
    return out


def fuzz_cases(doc, model, refuses):
    """(field path, fuzz name, mutated document) for every declared field x FUZZ value the schema refuses."""
    out = []
    for path in dict.fromkeys(schema_paths(model)):
        for name, value in FUZZ.items():
            bad = _with(doc, path, value)
            if bad is not None and refuses(_loads_back(bad)):
                out.append((path, name, bad))
    return out


def _refused(check):
    from madrep.errors import BadInput

    def refuses(doc):
        try:
            check(doc)
        except BadInput:
            return True
        return False
    return refuses


@pytest.fixture(scope="module")
def typed(good, tmp_path_factory):
    """The good runs of every kind (a partition and an agent run besides), copied once: each case edits one file
    in place and puts it back."""
    from madrep.agents.configs import AgentConfig
    from madrep.data import load_dataset
    from madrep.train.agent import train_agent
    from madrep.train.configs import PartitionConfig
    from madrep.train.partition import train_partition

    root, paths, runs = good
    work = tmp_path_factory.mktemp("typed")
    copies = {k: work / k for k in runs}
    for k, src in runs.items():
        shutil.copytree(src, copies[k])
    copies["part"] = work / "part"
    train_partition(load_dataset(paths["hdf5"]), copies["part"], PartitionConfig(embedding=str(copies["emb"]), threshold=3.0))
    train_agent(ENV, work / "agent", AgentConfig(agent="q", steps=40, seed=0))
    copies["agent"] = work / "agent"
    data = {k: work / Path(p).name for k, p in paths.items()}
    for k, p in paths.items():
        (shutil.copytree if Path(p).is_dir() else shutil.copyfile)(p, data[k])
    return work, copies, data


def _run_readers(runs: dict, data: str, tmp: Path) -> dict[str, list[tuple[str, list[str]]]]:
    """run kind -> [(reader name, argv)]: every command that reads that kind of run."""
    ev = _evaluators(runs, data, tmp)
    hrl = ["train-agent", "--agent", "hrl", "--env", ENV, "--steps", "5", "--out", str(tmp / "ag2")]
    return {
        "emb": [(k, ev[k][1]) for k in ("eval-mad", "eval-partition-embedding", "eval-bottleneck", "eval-plan-dist-embedding",
                                        "eval-shaping", "train-dynamics-embedding")]
               + [("train-partition", ["train-partition", data, "--embedding", str(runs["emb"]), "--out", str(tmp / "p2")])],
        "dyn": [("eval-plan-dist", ev["eval-plan-dist-dynamics"][1]),
                ("eval-compare", ["eval", "compare", "--env", "madrep/GridWorld40-v0", "--embedding", str(runs["emb"]),
                                  "--dynamics", str(runs["dyn"]), "--episodes", "1", "-q"])],
        "gcsl": [(k, ev[k][1]) for k in ("eval-gcsl", "eval-compare-gcsl")],
        "comp": [("eval-partition", ev["eval-partition-compression"][1]), ("train-agent-hrl", [*hrl, "--partition", str(runs["comp"])])],
        "part": [("train-agent-hrl", [*hrl, "--partition", str(runs["part"])])],
        "agent": [("eval-agents", ["eval", "agents", str(runs["agent"])])],
    }


KIND_OF = {"emb": "embedding", "dyn": "dynamics", "gcsl": "gcsl", "comp": "compression", "part": "partition", "agent": "agent"}


def _run_file_cases():
    """(run, file, field path, fuzz name) for every run file; the documents are built from the good runs at test time
    (the field list is the schema's, so it is known here)."""
    from madrep import schemas as S

    out = []
    for run, kind in KIND_OF.items():
        out += [(run, "config.json", p) for p in dict.fromkeys(schema_paths(S.CONFIGS[kind]))]
        out += [(run, "summary.json", p) for p in dict.fromkeys(schema_paths(S.SUMMARIES.get(kind, S.Summary)))]
    out += [("agent", "option_graph.json", p) for p in dict.fromkeys(schema_paths(S.OptionGraph))]
    return out


def _file_check(run: str, name: str):
    from madrep import schemas as S

    if name == "config.json":
        return lambda d: S.check_run_config(d, name)
    if name == "summary.json":
        return lambda d: S.check_summary(d, name, KIND_OF[run])
    return lambda d: S.check(S.OptionGraph, d, name)


def _expect_refusal(capsys, argv, where: str, path) -> None:
    err = _exit_2_one_line(capsys, argv)
    dotted = ".".join(map(str, path))
    assert where in err and (f"field {dotted}" in err or path == ("kind",)), (argv, err)


@pytest.mark.parametrize("run,name,path", _run_file_cases(), ids=lambda v: ".".join(map(str, v)) if isinstance(v, tuple) else str(v))
def test_run_file_fields_fuzzed_by_type(typed, tmp_path, capsys, run, name, path):
    work, copies, data = typed
    f = copies[run] / name
    original = f.read_text()
    doc = json.loads(original)
    if run == "agent" and name == "option_graph.json" and not doc["options"]:  # give the nested fields something to sit in
        doc = {**doc, "options": [{"id": 0, "kind": "region", "outcomes": {"success": 1}}]}
    from madrep import schemas as S

    model = {"config.json": S.CONFIGS[KIND_OF[run]], "summary.json": S.SUMMARIES.get(KIND_OF[run], S.Summary)}.get(name, S.OptionGraph)
    cases = [c for c in fuzz_cases(doc, model, _refused(_file_check(run, name))) if c[0] == path]
    readers = _run_readers(copies, str(data["hdf5"]), tmp_path)[run]
    try:
        for i, (_, fuzz, bad) in enumerate(cases):
            f.write_text(_dumps(bad))
            reader, argv = readers[(i + len(path)) % len(readers)]  # each reader takes its turn
            _expect_refusal(capsys, argv, name, path)
    finally:
        f.write_text(original)
    assert not (tmp_path / "ag2").exists() and not (tmp_path / "p2").exists() and not (tmp_path / "dyn2").exists()


DATASET_FILES = ("minari", "hdf5", "npz")


def _metadata_cases():
    from madrep import schemas as S

    out = [("minari", p) for p in dict.fromkeys(schema_paths(S.MinariMetadata))]
    return out + [(fmt, p) for fmt in ("hdf5", "npz") for p in dict.fromkeys(schema_paths(S.DatasetMetadata))]


def _read_metadata(fmt: str, target: Path) -> dict:
    if fmt == "minari":
        return json.loads((target / "data" / "metadata.json").read_text())
    if fmt == "hdf5":
        with h5py.File(target, "r") as f:
            return json.loads(f.attrs["madrep_metadata"])
    with np.load(target) as z:
        return json.loads(str(z["madrep_metadata"]))


def _write_metadata(fmt: str, target: Path, doc) -> None:
    text = _dumps(doc)
    if fmt == "minari":
        (target / "data" / "metadata.json").write_text(text)
    elif fmt == "hdf5":
        _h5(target, lambda f: f.attrs.__setitem__("madrep_metadata", text))
    else:
        _npz(target, lambda a: a.__setitem__("madrep_metadata", np.array(text)))


@pytest.mark.parametrize("fmt,path", _metadata_cases(), ids=lambda v: ".".join(map(str, v)) if isinstance(v, tuple) else str(v))
def test_dataset_metadata_fields_fuzzed_by_type(typed, tmp_path, capsys, fmt, path):
    from madrep import schemas as S
    from madrep.errors import DatasetError

    work, copies, data = typed
    target = data[fmt]
    saved = (target / "data" / "metadata.json").read_bytes() if fmt == "minari" else target.read_bytes()
    doc = _read_metadata(fmt, target)
    model = S.MinariMetadata if fmt == "minari" else S.DatasetMetadata
    cases = [c for c in fuzz_cases(doc, model, _refused(lambda d: S.check(model, d, fmt, DatasetError))) if c[0] == path]
    consumers = _consumers(str(target), tmp_path, copies)
    where = "metadata.json" if fmt == "minari" else str(target)
    try:
        for i, (_, fuzz, bad) in enumerate(cases):
            _write_metadata(fmt, target, bad)
            _expect_refusal(capsys, consumers[CONSUMERS[(i + len(path)) % len(CONSUMERS)]], where, path)
    finally:
        if fmt == "minari":
            (target / "data" / "metadata.json").write_bytes(saved)
        else:
            target.write_bytes(saved)
    assert not (tmp_path / "converted.hdf5").exists() and not (tmp_path / "emb").exists()


def test_the_type_fuzz_covers_every_file_and_hundreds_of_cases(typed):
    """Every run kind's config and summary, the option graph and the three dataset metadata carry refused cases."""
    from madrep import schemas as S

    work, copies, data = typed
    total = 0
    for run, kind in KIND_OF.items():
        for name in ("config.json", "summary.json"):
            doc = json.loads((copies[run] / name).read_text())
            model = S.CONFIGS[kind] if name == "config.json" else S.SUMMARIES.get(kind, S.Summary)
            n = len(fuzz_cases(doc, model, _refused(_file_check(run, name))))
            assert n >= 5, (run, name, n)
            total += n
    for fmt in DATASET_FILES:
        model = S.MinariMetadata if fmt == "minari" else S.DatasetMetadata
        n = len(fuzz_cases(_read_metadata(fmt, data[fmt]), model, _refused(lambda d: S.check(model, d, fmt))))
        assert n >= 30, (fmt, n)
        total += n
    assert total >= 600, total


# --------------------------------------------------------------------------- contradictory options, foreign checkpoints
def test_resume_with_overwrite_is_refused_in_one_place(typed, tmp_path, capsys):
    """RunDir.create refuses the pair, so every command with both options inherits the refusal."""
    from madrep.errors import BadInput
    from madrep.runs import RunDir

    work, copies, data = typed
    before = sorted(p.name for p in copies["emb"].iterdir())
    err = _exit_2_one_line(capsys, ["train-embedding", str(data["hdf5"]), "--out", str(copies["emb"]), "--steps", "5",
                                    "--resume", "--overwrite", "-q"])
    assert "--resume and --overwrite" in err
    assert sorted(p.name for p in copies["emb"].iterdir()) == before and (copies["emb"] / "summary.json").exists()
    with pytest.raises(BadInput, match="contradict"):
        RunDir.create(tmp_path / "new", kind="gcsl", config={}, resume=True, overwrite=True)
    assert not (tmp_path / "new").exists()


@pytest.mark.parametrize("content", ["pickle", "list", "text"])
def test_a_checkpoint_that_is_no_weights_file_is_one_line_without_warnings(tmp_path, content):
    """A raw pickle (torch warns about its protocol in several lines before refusing it), a pickled list, text."""
    import fractions
    import pickle
    import warnings

    import torch

    from madrep.errors import RunDirError
    from madrep.runs import RunDir

    (tmp_path / "config.json").write_text(json.dumps({"kind": "embedding"}))
    p = tmp_path / "checkpoint.pt"
    if content == "pickle":
        p.write_bytes(pickle.dumps({"step": 3, "lr": fractions.Fraction(1, 3)}, protocol=4))
    elif content == "list":
        torch.save([torch.zeros(2)], p)
    else:
        p.write_text("not a checkpoint\n")
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        with pytest.raises(RunDirError) as e:
            RunDir(tmp_path).load_checkpoint()
    assert seen == [] and "\n" not in str(e.value) and str(p) in str(e.value), (seen, e.value)
    if content == "pickle":
        assert "not a checkpoint of tensors" in str(e.value)
