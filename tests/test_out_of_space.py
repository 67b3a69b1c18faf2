"""Out of space on every writer, and a Minari root left untidy by crashed writers.

Each writer runs in a child process under a file size limit (RLIMIT_FSIZE, what ``ulimit -f`` sets; its
writes then fail with EFBIG as a full disk fails them with ENOSPC). Every one must exit 2 with one line
naming the destination, leave nothing at the destination and no temporaries or locks, and never crash.
"""
from __future__ import annotations

import errno
import json
import os
import re
import resource
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from madrep.atomic import clean_tree, exclusive
from madrep.space import OutOfSpace, run_in_child, space_errno
from madrep.errors import BadInput

ROOT = Path(__file__).resolve().parents[1]
ENV = "madrep/NineRooms0-v0"
LEFTOVER = re.compile(r"^\..*\.(tmp-\d+-.*|old-\d+|lock)$")


def _limited(limit: int):
    def preexec() -> None:  # as `ulimit -f` in a shell whose SIGXFSZ is ignored: writes past the limit fail with EFBIG
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return preexec


def run_limited(args: list[str], limit: int, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """``python ARGS`` (a module or a script) under a file size limit of ``limit`` bytes."""
    return subprocess.run([sys.executable, *args], cwd=cwd, preexec_fn=_limited(limit), capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}, timeout=600)


def leftovers(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*") if LEFTOVER.match(p.name) or p.name.startswith("core"))


def assert_refused(proc: subprocess.CompletedProcess, dest: Path, folder: Path, what: str = "file too large") -> str:
    """Exit 2, one line naming ``dest``, nothing at ``dest``, no temporaries, locks or core files under ``folder``."""
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-3000:])  # not 139 / 134 / -11: no crash
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr[-3000:]
    assert lines[0].startswith(f"madrep: error: {dest}: {what}"), lines[0]
    assert "Traceback" not in proc.stderr
    assert not Path(folder, dest).exists()
    assert leftovers(folder) == []
    return lines[0]


@pytest.fixture(scope="module")
def nine(tmp_path_factory) -> dict:
    """A tiny NineRooms0 dataset (flat HDF5) and a finished tiny embedding of it."""
    tmp = tmp_path_factory.mktemp("space")
    from madrep.collect import collect
    from madrep.collect.core import CollectConfig
    from madrep.data import load_dataset

    collect(ENV, tmp / "nine.hdf5", CollectConfig(policy="random", episodes=6, max_steps=40, seed=0), progress=False)
    ds = load_dataset(tmp / "nine.hdf5")
    nbytes = sum(getattr(ds, k).nbytes for k in ("observations", "actions", "rewards", "terminations", "truncations", "step_offsets"))
    done = subprocess.run([sys.executable, "-m", "madrep", "train-embedding", "nine.hdf5", "--out", "emb", "--steps", "10",
                           "--dim", "4", "--hidden", "8,8", "--eval-every", "5", "-q"], cwd=tmp, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)}, timeout=600)
    assert done.returncode == 0, done.stderr
    return {"dir": tmp, "nbytes": nbytes, "size": (tmp / "nine.hdf5").stat().st_size}


def _fresh(tmp_path: Path, nine: dict) -> Path:
    """A working folder holding a copy of the dataset (so that leftovers are counted in this folder only)."""
    (tmp_path / "nine.hdf5").write_bytes((nine["dir"] / "nine.hdf5").read_bytes())
    return tmp_path


# --------------------------------------------------------------------------- datasets
@pytest.mark.parametrize("dest", ["big.hdf5", "big.npz", "madrep/big-v0"])
def test_collect_refused_before_writing_when_the_arrays_cannot_fit(dest, tmp_path):
    minari = tmp_path / "minari"
    proc = run_limited(["-m", "madrep", "collect", "--env", ENV, "--episodes", "200", "--max-steps", "200", "--out", dest, "-q"],
                       20_000, tmp_path, {"MINARI_DATASETS_PATH": str(minari)})
    shown = minari / dest if dest.startswith("madrep/") else Path(dest)
    line = assert_refused(proc, shown, tmp_path)
    need = int(re.search(r"needs at least (\d+) bytes; the file size limit is 20000", line).group(1))
    assert need > 200 * 200 * 4 * 2  # 40000 observations of int32 (x, y) at least


def test_collect_to_minari_survives_h5py_at_the_limit(tmp_path):
    """Above the arrays' bytes, below Minari's file: h5py fails inside Minari (where it crashes the interpreter,
    measured: signal 11 in the writer's child) and the command still ends with one line and exit 2."""
    minari = tmp_path / "minari"
    proc = run_limited(["-m", "madrep", "collect", "--env", ENV, "--episodes", "200", "--max-steps", "200", "--out",
                        "madrep/big-v0", "-q"], 1_126_400, tmp_path, {"MINARI_DATASETS_PATH": str(minari)})
    assert_refused(proc, minari / "madrep/big-v0", tmp_path)


@pytest.mark.parametrize("dest", ["out.hdf5", "out.npz", "madrep/out-v0", "outdir"])
def test_convert_fails_cleanly_while_writing(dest, nine, tmp_path):
    """The limit lies above the arrays' bytes (the pre-check passes) and below the file: the write itself fails."""
    work = _fresh(tmp_path, nine)
    minari = work / "minari"
    limit = nine["nbytes"] + 64
    assert limit < nine["size"]
    proc = run_limited(["-m", "madrep", "datasets", "convert", "nine.hdf5", dest, *(["--format", "minari"] if dest == "outdir" else [])],
                       limit, work, {"MINARI_DATASETS_PATH": str(minari)})
    shown = minari / dest if dest.startswith("madrep/") else (work / dest).absolute() if dest == "outdir" else Path(dest)
    assert_refused(proc, shown, work)
    if dest.startswith("madrep/"):
        assert sorted(p.name for p in (minari / "madrep").iterdir()) == []  # the namespace folder only, empty


def test_hdf5_episodes_layout(nine, tmp_path):
    work = _fresh(tmp_path, nine)
    script = textwrap.dedent("""
        import sys
        from madrep.data import load_dataset, write_dataset
        from madrep.errors import BadInput
        try:
            write_dataset(load_dataset("nine.hdf5"), "ep.hdf5", layout="episodes")
        except BadInput as e:
            print(f"madrep: error: {e}", file=sys.stderr)
            sys.exit(2)
    """)
    proc = run_limited(["-c", script], nine["nbytes"] + 64, work)
    assert_refused(proc, Path("ep.hdf5"), work)


# --------------------------------------------------------------------------- run files
def test_train_embedding_weights(nine, tmp_path):
    """config.json and metrics.csv fit, the weights do not: the run is not kept (no checkpoint to resume from)."""
    work = _fresh(tmp_path, nine)
    proc = run_limited(["-m", "madrep", "train-embedding", "nine.hdf5", "--out", "emb", "--steps", "10", "--dim", "16",
                        "--hidden", "64,64", "--eval-every", "5", "-q"], 4096, work)
    line = assert_refused(proc, Path("emb/model.safetensors"), work)
    assert line.endswith("; nothing was kept in emb") and not (work / "emb").exists()


def test_train_embedding_metrics(nine, tmp_path):
    work = _fresh(tmp_path, nine)
    proc = run_limited(["-m", "madrep", "train-embedding", "nine.hdf5", "--out", "emb", "--steps", "100", "--dim", "4",
                        "--hidden", "8,8", "--eval-every", "1", "-q"], 4096, work)
    assert_refused(proc, Path("emb/metrics.csv"), work)


def test_train_embedding_config(nine, tmp_path):
    work = _fresh(tmp_path, nine)
    proc = run_limited(["-m", "madrep", "train-embedding", "nine.hdf5", "--out", "emb", "--steps", "10", "-q"], 512, work)
    assert_refused(proc, Path("emb/config.json"), work)


RUN_SCRIPT = """
import json, sys, torch
from madrep.errors import BadInput
from madrep.runs import RunDir
results = []
for i, write in enumerate(sys.argv[1:]):
    run = RunDir.create(f"run{i}", kind="embedding", config={"x": 1})
    try:
        run.log_metrics({"step": 1, "loss": 0.5})
        exec(write)
        results.append(None)
    except BadInput as e:
        results.append(f"madrep: error: {e}")
print(json.dumps(results))
"""
BIG = "torch.zeros(4096)"
RUN_FILES = {  # what each writes -> the file it fails at
    f"run.save_checkpoint({{'w': {BIG}}})": "checkpoint.pt",
    f"run.save_weights({{'w': {BIG}}})": "model.safetensors",
    "run.write_summary({'notes': 'x' * 20000})": "summary.json",
    "[run.log_metrics({'step': i, 'loss': 0.25}) for i in range(2, 2000)]": "metrics.csv",
}


def test_run_files(tmp_path):
    """Each file of a run directory, through the API (one process): the run made in this process is removed whole."""
    proc = run_limited(["-c", RUN_SCRIPT, *RUN_FILES], 8192, tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    got = json.loads(proc.stdout)
    assert got == [f"madrep: error: run{i}/{name}: file too large; nothing was kept in run{i}" for i, name in enumerate(RUN_FILES.values())]
    assert list(tmp_path.iterdir()) == []


def test_a_run_with_a_checkpoint_is_kept_to_resume(tmp_path):
    """Full disk after a checkpoint: config.json, metrics.csv and the checkpoint stay (whole rows only) for --resume."""
    write = ("run.save_checkpoint({'w': torch.zeros(16)}); run.log_metrics({'step': 2, 'loss': 0.25}); "
             f"run.save_weights({{'w': {BIG}}})")
    proc = run_limited(["-c", RUN_SCRIPT, write], 8192, tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert json.loads(proc.stdout) == ["madrep: error: run0/model.safetensors: file too large; run0 is kept unfinished: free some "
                                       "space and continue it with --resume"]
    assert sorted(p.name for p in (tmp_path / "run0").iterdir()) == ["checkpoint.pt", "config.json", "metrics.csv"]
    assert (tmp_path / "run0" / "metrics.csv").read_text().splitlines() == ["step,loss", "1,0.5", "2,0.25"]
    assert leftovers(tmp_path) == []


# --------------------------------------------------------------------------- reports and plots
def test_report(nine, tmp_path):
    work = _fresh(tmp_path, nine)
    proc = run_limited(["-m", "madrep", "datasets", "show", "nine.hdf5", "--report", "r.json"], 64, work)
    assert_refused(proc, Path("r.json"), work)


def test_plots(nine, tmp_path):
    work = _fresh(tmp_path, nine)
    proc = run_limited(["-m", "madrep", "eval", "mad", str(nine["dir"] / "emb"), "--env", ENV, "--plots", "plots"], 4096, work)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    m = re.fullmatch(r"madrep: error: plots/(\w+\.png): file too large", lines[0])
    assert len(lines) == 1 and m, proc.stderr
    assert not (work / "plots" / m.group(1)).exists()
    assert leftovers(work) == []


# --------------------------------------------------------------------------- the pieces
def test_space_errno_reads_every_form():
    assert space_errno(OSError(errno.ENOSPC, "No space left on device")) == errno.ENOSPC
    assert space_errno(OSError(errno.EFBIG, "File too large")) == errno.EFBIG
    assert space_errno(RuntimeError("Can't decrement id ref count (file write failed: errno = 28, error message = 'x')")) == errno.ENOSPC
    assert space_errno(Exception("Error while serializing: I/O error: File too large (os error 27)")) == errno.EFBIG
    try:  # torch.save's own error names no errno; its context does
        try:
            raise OSError(errno.ENOSPC, "No space left on device")
        except OSError:
            raise RuntimeError("unexpected pos 704 vs 598")
    except RuntimeError as e:
        assert space_errno(e) == errno.ENOSPC
    assert space_errno(OSError(errno.EACCES, "Permission denied")) is None
    assert space_errno(RuntimeError("errno = 2")) is None
    err = OutOfSpace("/x/y.hdf5", errno.ENOSPC)
    assert str(err) == "/x/y.hdf5: no space left on device" and isinstance(err, BadInput)


def test_run_in_child_survives_a_crash(tmp_path):
    """A child that dies of a signal (h5py's segfault) is one line; this process goes on; no core file."""
    def crash() -> None:
        os.kill(os.getpid(), signal.SIGSEGV)

    cwd = os.getcwd()
    os.chdir(tmp_path)
    try:
        with pytest.raises(BadInput, match=r"^/dest: the writer crashed \(signal 11\); nothing was written there$"):
            run_in_child(crash, "/dest")
    finally:
        os.chdir(cwd)
    assert list(tmp_path.iterdir()) == []

    def bad() -> None:
        raise BadInput("from the child")

    with pytest.raises(BadInput, match="^from the child$"):
        run_in_child(bad, "/dest")

    def full() -> None:
        raise OSError(errno.ENOSPC, "No space left on device", "/dest/.tmp")

    with pytest.raises(OutOfSpace, match="^/dest: no space left on device$"):
        run_in_child(full, "/dest")
    out = tmp_path / "ok"
    run_in_child(lambda: out.write_text("written"), "/dest")
    assert out.read_text() == "written"


# --------------------------------------------------------------------------- an untidy Minari root
DEAD_WRITER = """
import os, sys, tempfile
from pathlib import Path
from madrep.atomic import exclusive
final = Path(sys.argv[1])
with exclusive(final):
    tmp = tempfile.mkdtemp(prefix=f".{final.name}.tmp-{os.getpid()}-", dir=final.parent)
    Path(tmp, "main_data.hdf5").write_bytes(b"x" * 224_000)
    if sys.argv[2] == "die":
        os.kill(os.getpid(), 9)
    Path(sys.argv[3]).write_text("ready")
    sys.stdin.read()
"""


def _minari_ids(root: Path) -> list[str]:
    import minari

    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(root)
    try:
        return sorted(minari.list_local_datasets())
    finally:
        os.environ.pop("MINARI_DATASETS_PATH") if old is None else os.environ.__setitem__("MINARI_DATASETS_PATH", old)


def _minari_cli(root: Path) -> list[str]:
    out = subprocess.run([str(Path(sys.executable).with_name("minari")), "list", "local"], capture_output=True, text=True,
                         env={**os.environ, "MINARI_DATASETS_PATH": str(root), "COLUMNS": "200"}, timeout=120)
    assert out.returncode == 0, out.stderr
    return sorted(re.findall(r"(madrep\w*/[\w-]+-v\d+)", out.stdout))


def test_a_write_to_any_id_cleans_what_dead_writers_left(nine, tmp_path, monkeypatch):
    from madrep.data import load_dataset, write_dataset

    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    ds = load_dataset(nine["dir"] / "nine.hdf5")
    write_dataset(ds, "madrep/nine-v0")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for final in (root / "madrep" / "big-v0", root / "other" / "deep" / "crashed-v0"):  # killed while writing
        final.parent.mkdir(parents=True, exist_ok=True)
        proc = subprocess.run([sys.executable, "-c", DEAD_WRITER, str(final), "die"], env=env, timeout=120)
        assert proc.returncode == -9
    ready = tmp_path / "ready"
    live = subprocess.Popen([sys.executable, "-c", DEAD_WRITER, str(root / "madrep" / "live-v0"), "live", str(ready)],
                            env=env, stdin=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while not ready.exists() and live.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert ready.exists()
        untidy = leftovers(root)
        assert [re.sub(r"tmp-\d+-.*", "tmp-PID-*", p) for p in untidy] == [
            "madrep/.big-v0.lock", "madrep/.big-v0.tmp-PID-*", "madrep/.live-v0.lock", "madrep/.live-v0.tmp-PID-*",
            "other/deep/.crashed-v0.lock", "other/deep/.crashed-v0.tmp-PID-*"]
        assert _minari_ids(root) == ["madrep/nine-v0"] == _minari_cli(root)  # correct while the root is untidy

        write_dataset(ds, "madrep/another-v0")  # another id: cleans the whole root of the dead writers' leftovers
        assert [re.sub(r"tmp-\d+-.*", "tmp-PID-*", p) for p in leftovers(root)] == ["madrep/.live-v0.lock", "madrep/.live-v0.tmp-PID-*"]
        assert _minari_ids(root) == ["madrep/another-v0", "madrep/nine-v0"] == _minari_cli(root)
        with pytest.raises(BadInput, match=rf"live-v0: is being written by another madrep process \(pid {live.pid}\)"):
            write_dataset(ds, "madrep/live-v0")  # the live writer still holds its lock
    finally:
        live.kill()
        live.wait()
    assert clean_tree(root) and leftovers(root) == []
    write_dataset(ds, "madrep/live-v0")  # its lock, left by a killed writer, is taken over
    assert _minari_ids(root) == ["madrep/another-v0", "madrep/live-v0", "madrep/nine-v0"]
    np.testing.assert_array_equal(load_dataset("madrep/live-v0").observations, ds.observations)


def test_locks_of_dead_writers_are_removed_and_held_ones_kept(tmp_path):
    dest = tmp_path / "d"
    lock = tmp_path / ".d.lock"
    with exclusive(dest):
        assert lock.exists() and int(lock.read_text()) == os.getpid()
    assert not lock.exists()
    lock.write_text("12345")  # a dead writer's
    assert clean_tree(tmp_path) == [lock] and not lock.exists()
    with exclusive(dest):
        assert int(lock.read_text()) == os.getpid()
        assert clean_tree(tmp_path) == []  # held: never removed
        assert lock.exists()
