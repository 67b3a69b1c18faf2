"""Run directories: what every training command writes and every evaluator reads.

Layout of a run directory (SPEC.md)::

    config.json        kind, every option, seed, dataset fingerprint/source, observation spec,
                       command line, package versions, start time
    metrics.csv        one row per logged step (appended; header fixed by the first row)
    model.safetensors  final weights (tensors only; loading executes no code)
    checkpoint.pt      resumable state, loaded with ``torch.load(weights_only=True)``
    summary.json       final metrics and the sha256 of every weights file; written last, so a
                       run without it did not finish (resume it with ``--resume``)

Every file is written beside its destination and renamed into place (:mod:`madrep.atomic`).
"""
from __future__ import annotations

import csv
import hashlib
import json
import os
import pickle
import time
import warnings
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from madrep.atomic import atomic_path, clean_dir, exclusive, write_json
from madrep.data.writers import SUFFIX_FORMATS
from madrep.errors import BadInput, RunDirError
from madrep.provenance import command_line, package_versions, seed_everything, set_threads  # noqa: F401 (madrep.runs API)
from madrep.space import WRITERS, append_row, give_up, space_guard

CONFIG, METRICS, SUMMARY, WEIGHTS, CHECKPOINT = "config.json", "metrics.csv", "summary.json", "model.safetensors", "checkpoint.pt"


def sha256_file(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


RESUME_FREE = ("device", "amp", "world_size", "checkpoint_every")  # config keys a resumed run may change


def _widths(config: dict) -> dict:
    """A recorded config with ``hidden`` as its list of widths: runs written before ``--hidden`` took widths
    record one width and ``layers`` (``"hidden": 128, "layers": 2`` = ``[128, 128]``)."""
    if isinstance(config.get("hidden"), int) and isinstance(config.get("layers"), int):
        return {**{k: v for k, v in config.items() if k != "layers"}, "hidden": [config["hidden"]] * config["layers"]}
    return config


class RunDir:
    """A run directory being written (``create``) or read (``open``)."""

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)
        self._metric_fields: list[str] | None = None
        self._written: set[str] = set()  # the files this process made here

    def lock(self) -> None:
        """Hold the run's exclusive writer lock until this process exits (a second writer: exit 2)."""
        if getattr(self, "_lock", None) is None:
            self._lock = exclusive(self.path)
            self._lock.__enter__()
            WRITERS.add(self)

    def unlock(self) -> None:
        if getattr(self, "_lock", None) is not None:
            self._lock.__exit__(None, None, None)
            self._lock = None
            WRITERS.discard(self)

    def out_of_space(self, err: Any) -> Any:
        """A write met a full disk: keep the run to be resumed if it has a checkpoint or was there before, else
        remove what this process made (:func:`madrep.space.give_up`); release the lock."""
        if getattr(self, "_lock", None) is None:
            return err
        keep = (self.path / CHECKPOINT).exists() or getattr(self, "_resumed", False)
        err = give_up(self.path, err, keep=keep, made=getattr(self, "_made_dir", False), written=self._written)
        self.unlock()
        return err

    # a RunDir stands for its path wherever one is taken: open(run / "summary.json"), Path(run)
    def __fspath__(self) -> str:
        return str(self.path)

    def __truediv__(self, name: str) -> Path:
        return self.path / name

    def __str__(self) -> str:
        return str(self.path)

    def __repr__(self) -> str:
        return f"RunDir({str(self.path)!r})"

    # ----------------------------------------------------------------- creating
    @classmethod
    def create(
        cls,
        path: str | os.PathLike,
        *,
        kind: str,
        config: Mapping[str, Any],
        dataset: Any | None = None,
        seed: int | None = None,
        resume: bool = False,
        overwrite: bool = False,
        extra: Mapping[str, Any] | None = None,
    ) -> "RunDir":
        """Start a run at ``path`` (or, with ``resume``, reopen an unfinished one with the same config).

        ``dataset`` (a :class:`madrep.data.Dataset`) contributes its fingerprint, source and shapes.
        An existing finished run is refused unless ``overwrite``.
        """
        check_resume(resume, overwrite)
        run = cls(path)
        if run.path.exists() and not run.path.is_dir():
            raise RunDirError(f"{run.path}: is an existing file, expected a run directory")
        if run.path.suffix.lower() in SUFFIX_FORMATS and not run.path.exists():
            raise RunDirError(f"{run.path}: a run directory is a folder; this name ends like a dataset file "
                              f"({run.path.suffix}), choose a folder name")
        run.lock()
        record: dict[str, Any] = {
            "kind": kind,
            "config": dict(config),
            "seed": seed,
            "dataset": dataset_record(dataset) if dataset is not None else None,
            **(dict(extra) if extra else {}),
        }
        if run.path.is_dir():
            clean_dir(run.path)  # temporaries of a writer killed before it wrote anything (setup) do not make a run
        if run.path.exists() and any(run.path.iterdir()):
            old = _read_json(run.path / CONFIG) if (run.path / CONFIG).exists() else None  # compared, not used: no schema
            if resume:
                if old is None:
                    raise RunDirError(f"{run.path}: --resume given but there is no {CONFIG} to resume from")
                for key in ("kind", "config", "seed", "dataset"):
                    a, b = _jsonable(old.get(key)), _jsonable(record.get(key))
                    if key == "config" and isinstance(a, dict) and isinstance(b, dict):  # resumable on any device / world size
                        a, b = ({k: v for k, v in _widths(c).items() if k not in RESUME_FREE} for c in (a, b))
                    if key == "dataset" and isinstance(a, dict) and isinstance(b, dict):  # the same data by another path
                        a, b = ({k: v for k, v in c.items() if k != "source"} for c in (a, b))
                    if a != b:
                        raise RunDirError(f"{run.path / CONFIG}: cannot resume, '{key}' differs from this command's")
                run._resumed = True
                return run
            if not overwrite:
                raise RunDirError(f"{run.path}: already exists (use --overwrite to replace it or --resume to continue it)")
            if old is None or "kind" not in old:
                raise RunDirError(f"{run.path}: is not a madrep run directory (no {CONFIG} with a 'kind'); "
                                  "--overwrite replaces only madrep runs, choose another --out")
            for name in (CONFIG, METRICS, SUMMARY, WEIGHTS, CHECKPOINT):
                (run.path / name).unlink(missing_ok=True)
        run._made_dir = not run.path.exists()
        record.update({"command": command_line(), "versions": package_versions(), "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        with space_guard(run.path / CONFIG, run.out_of_space):
            run.path.mkdir(parents=True, exist_ok=True)
            write_json(run.path / CONFIG, record)
        run._written.add(CONFIG)
        return run

    def discard(self) -> None:
        """Undo a ``create`` whose run was refused before it started (bad input found in set-up): remove the
        files madrep wrote there, and the directory itself if ``create`` made it and it is now empty."""
        for name in (CONFIG, METRICS, CHECKPOINT):
            (self.path / name).unlink(missing_ok=True)
        if getattr(self, "_made_dir", False) and not any(self.path.iterdir()):
            self.path.rmdir()

    def log_metrics(self, row: Mapping[str, Any]) -> None:
        """Append one row to metrics.csv (flushed; a crash loses at most the current row)."""
        p = self.path / METRICS
        with space_guard(p, self.out_of_space):  # a full disk: the file ends with its last whole row
            if self._metric_fields is None:
                if p.exists() and p.stat().st_size:
                    with open(p, newline="") as f:
                        self._metric_fields = next(csv.reader(f))
                else:
                    self._metric_fields = list(row)
                    self._written.add(METRICS)
                    append_row(p, self._metric_fields)
            append_row(p, [_fmt(row.get(k, "")) for k in self._metric_fields])

    def truncate_metrics(self, after_step: Any, step_key: str | tuple[str, ...] = "step") -> None:
        """Drop metric rows logged after ``after_step`` (used on resume from a checkpoint). With a tuple of keys
        (``("restart", "step")``), ``after_step`` is a tuple too and rows compare in that order."""
        p = self.path / METRICS
        if not p.exists():
            return
        with open(p, newline="") as f:
            rows = list(csv.reader(f))
        if not rows:
            return
        header, body = rows[0], rows[1:]
        keys, after = ((step_key,), (after_step,)) if isinstance(step_key, str) else (tuple(step_key), tuple(after_step))
        idx = [header.index(k) for k in keys if k in header]
        if len(idx) != len(keys):
            idx = []
        keep = [r for r in body if not idx or (all(r[i] for i in idx) and tuple(float(r[i]) for i in idx) <= after)]
        with atomic_path(p) as tmp, open(tmp, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(header)
            w.writerows(keep)

    def save_weights(self, tensors: Mapping[str, Any], name: str = WEIGHTS, metadata: Mapping[str, str] | None = None) -> str:
        """Write tensors as safetensors atomically; return the file's sha256."""
        from safetensors.torch import save_file

        bad = [k for k, v in tensors.items() if v.is_floating_point() and not bool(v.isfinite().all())]
        if bad:
            raise BadInput(f"training diverged: weights {bad[0]!r} hold NaN or inf; the run is not saved (try a smaller --lr)")
        dest = self.path / name
        with space_guard(dest, self.out_of_space), atomic_path(dest) as tmp:
            save_file({k: v.detach().contiguous().cpu() for k, v in tensors.items()}, str(tmp), metadata=dict(metadata or {}))
        self._written.add(name)
        return sha256_file(dest)

    def save_checkpoint(self, state: Mapping[str, Any]) -> None:
        """Write resumable state (tensors, numbers, strings, nested dicts/lists) atomically."""
        import torch

        with space_guard(self.path / CHECKPOINT, self.out_of_space), atomic_path(self.path / CHECKPOINT) as tmp, open(tmp, "wb") as f:
            torch.save(dict(state), f)  # to a file object: a full disk is its OSError (to a path, torch's own error)

    def write_summary(self, summary: Mapping[str, Any], weights: Mapping[str, str] | None = None) -> None:
        """Write summary.json last: final metrics plus ``{"weights_sha256": {file: sha}}``; release the lock."""
        out = dict(summary)
        if weights is not None:
            out["weights_sha256"] = dict(weights)
        with space_guard(self.path / SUMMARY, self.out_of_space):
            write_json(self.path / SUMMARY, out)
        self.unlock()

    # ----------------------------------------------------------------- reading
    @classmethod
    def open(cls, path: str | os.PathLike, kind: str | None = None, *, finished: bool = True) -> "RunDir":
        """Open an existing run directory, checking that it is of ``kind`` and (optionally) finished."""
        run = cls(path)
        if not run.path.is_dir():
            what = "a file, not a run directory" if run.path.is_file() else "no such run directory"
            raise RunDirError(f"{run.path}: {what} (a run directory is what --out of a madrep train-* command wrote)")
        if not (run.path / CONFIG).exists():
            raise RunDirError(f"{run.path}: not a madrep run directory (no {CONFIG})")
        seen = _read_json(run.path / CONFIG).get("kind")  # before the schema: an unfinished run may lack final fields
        if kind is not None and seen != kind:
            raise RunDirError(f"{run.path / CONFIG}: kind is '{seen}', expected a '{kind}' run")
        if finished and not (run.path / SUMMARY).exists():
            command = f"madrep train-{seen}" if isinstance(seen, str) else "its training command"
            raise RunDirError(f"{run.path}: unfinished run (it did not finish: no {SUMMARY}, the process writing it was stopped or "
                              f"killed); continue it with `{command} ... --out {run.path} --resume`, or replace it with `--overwrite`")
        run.read_config()  # the schema of its kind (one line naming the field)
        return run

    def read_config(self) -> dict[str, Any]:
        """config.json, checked against its kind's schema (:mod:`madrep.schemas`; one line naming the field)."""
        from madrep.schemas import check_run_config

        value = _read_json(self.path / CONFIG)
        self._kind = check_run_config(value, self.path / CONFIG).kind
        return value

    def read_summary(self) -> dict[str, Any]:
        """summary.json, checked against its run kind's schema."""
        from madrep.schemas import check_summary

        kind = getattr(self, "_kind", None) or self.read_config()["kind"]
        return check_summary(_read_json(self.path / SUMMARY), self.path / SUMMARY, kind)

    def load_weights(self, name: str = WEIGHTS) -> dict[str, Any]:
        """Load safetensors weights after checking the sha256 recorded in summary.json."""
        from safetensors.torch import load_file

        p = self.path / name
        if not p.exists():
            raise RunDirError(f"{p}: weights file is missing")
        expected = (self.read_summary().get("weights_sha256") or {}).get(name) if (self.path / SUMMARY).exists() else None
        if expected is None:
            raise RunDirError(f"{self.path / SUMMARY}: no sha256 recorded for {name}")
        if sha256_file(p) != expected:
            raise RunDirError(f"{p}: sha256 does not match summary.json (file changed or corrupt)")
        try:
            return load_file(str(p))
        except Exception as e:  # safetensors raises its own error types
            raise RunDirError(f"{p}: unreadable safetensors file ({type(e).__name__})") from None

    def load_into(self, module: Any, name: str = WEIGHTS) -> Any:
        """Load the sha-checked weights ``name`` into a torch module; one-line RunDirError when they
        do not fit its architecture. Returns the module."""
        try:
            module.load_state_dict(self.load_weights(name))
        except RuntimeError as e:
            raise RunDirError(f"{self.path / name}: weights do not fit the recorded architecture ({str(e).splitlines()[0][:100]})") from None
        return module

    def load_checkpoint(self) -> dict[str, Any] | None:
        """The resumable state, or None when there is none. Never executes code from the file."""
        import torch

        p = self.path / CHECKPOINT
        if not p.exists():
            return None
        try:
            with warnings.catch_warnings():  # torch warns (many lines) about pickle protocols before refusing
                warnings.simplefilter("ignore")
                state = torch.load(p, map_location="cpu", weights_only=True)
        except pickle.UnpicklingError:
            raise RunDirError(f"{p}: not a checkpoint of tensors, numbers and strings (refused unread: loading it could run code)") from None
        except Exception as e:
            raise RunDirError(f"{p}: unreadable checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:120]})") from None
        if not isinstance(state, dict):
            raise RunDirError(f"{p}: not a checkpoint (holds a {type(state).__name__}, expected a dict of states)")
        return state

    def read_metrics(self) -> list[dict[str, str]]:
        p = self.path / METRICS
        if not p.exists():
            return []
        with open(p, newline="") as f:
            return list(csv.DictReader(f))


def check_resume(resume: bool, overwrite: bool) -> None:
    """BadInput (one line, exit 2) for ``--resume`` with ``--overwrite``: every writer that has both calls this."""
    if resume and overwrite:
        raise BadInput("--resume and --overwrite contradict each other: --resume continues what is at --out, --overwrite replaces it")


def check_obs_shape(got: Any, expected: Any, source: str, consumer: str) -> None:
    """RunDirError (exit 2, one line) unless observations of shape ``got`` (from ``source``: an
    env, a dataset) fit ``consumer`` (a run), which takes observations of shape ``expected``."""
    if tuple(got) != tuple(expected):
        raise RunDirError(f"{source}: observation shape {tuple(got)} does not match {consumer}, which takes {tuple(expected)}")


def dataset_record(dataset: Any) -> dict[str, Any]:
    """What a run records about its dataset: fingerprint, source and shapes. A source that is a file is
    recorded by its absolute path, so that a later command run from another folder finds it
    (``eval plan-dist --waypoints auto`` reloads the embedding's dataset)."""
    source = str(getattr(dataset, "source", "") or "")
    return {
        "fingerprint": dataset.fingerprint(),
        "source": os.path.abspath(source) if source and os.path.exists(source) else source,
        "n_episodes": int(dataset.n_episodes),
        "n_steps": int(dataset.n_steps),
        "obs_shape": list(dataset.obs_shape),
        "obs_dtype": str(dataset.observations.dtype),
        "action_shape": list(dataset.actions.shape[1:]),
        "action_dtype": str(dataset.actions.dtype),
        "env_id": dataset.metadata.get("env_id"),
    }


def _read_json(p: Path) -> dict[str, Any]:
    try:
        value = json.loads(p.read_text())
    except FileNotFoundError:
        raise RunDirError(f"{p}: missing") from None
    except IsADirectoryError:
        raise RunDirError(f"{p}: is a directory, expected a JSON file") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise RunDirError(f"{p}: not valid JSON ({e.__class__.__name__} at line {getattr(e, 'lineno', '?')})") from None
    if not isinstance(value, dict):
        raise RunDirError(f"{p}: expected a JSON object, got {type(value).__name__}")
    return value


def _jsonable(obj: Any) -> Any:
    return json.loads(json.dumps(obj, default=str))


def _fmt(v: Any) -> Any:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, np.floating):
        return f"{float(v):.6g}"
    return v
