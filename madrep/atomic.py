"""Write beside the destination, then rename into place: no half-written outputs.

Also the destination rules every writer shares: one writer at a time (:func:`exclusive`), the
umask honoured, temporaries and locks of dead writers cleaned up, reports never written over a run's files,
and a full disk met with one line naming the destination, the temporaries removed (:mod:`madrep.space`).
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

from madrep.errors import BadInput
from madrep.space import space_guard

RUN_FILES = ("config.json", "metrics.csv", "summary.json", "model.safetensors", "checkpoint.pt")
def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _remove(p: Path) -> None:
    shutil.rmtree(p, ignore_errors=True) if p.is_dir() and not p.is_symlink() else p.unlink(missing_ok=True)


def _dead_lock(p: Path) -> bool:
    """Whether lock file ``p`` is held by no process (its writer died): then it is removed, under the lock."""
    if str(p.parent.resolve() / p.name) in _HELD:
        return False
    try:
        fd = os.open(p, os.O_RDWR)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return False
    try:  # held now: a writer that opened it meanwhile finds it gone and makes a new one (exclusive checks)
        if os.stat(p).st_ino == os.fstat(fd).st_ino:
            p.unlink()
        return True
    except OSError:
        return False
    finally:
        os.close(fd)


_LEFTOVER = re.compile(r"^\.(?P<name>.+)\.(?:tmp-(?P<tmp>\d+)-.*|old-(?P<old>\d+)|(?P<lock>lock))$")


def clean_dir(folder: str | os.PathLike, name: str | None = None) -> list[Path]:
    """Remove what dead writers left in ``folder`` (of destination ``name`` only, if given): temporaries
    ``.NAME.tmp-PID-*``, replaced copies ``.NAME.old-PID`` of processes that no longer run, and lock files
    ``.NAME.lock`` that no process holds. Returns what it removed."""
    folder = Path(folder)
    removed: list[Path] = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    for p in entries:
        m = _LEFTOVER.match(p.name)
        if m is None or (name is not None and m["name"] != name):
            continue
        pid = m["tmp"] or m["old"]
        if pid is not None:
            if int(pid) == os.getpid() or _alive(int(pid)):
                continue
            _remove(p)
            removed.append(p)
        elif _dead_lock(p):
            removed.append(p)
    return removed


def clean_stale(dest: Path) -> None:
    """Remove the leftovers of dead writers of ``dest`` beside it (:func:`clean_dir`)."""
    clean_dir(Path(dest).parent, Path(dest).name)


def clean_tree(root: str | os.PathLike) -> list[Path]:
    """:func:`clean_dir` on ``root`` and each folder below it that is not hidden and not a dataset (a
    Minari root: the namespaces, where the locks and temporaries of every id lie)."""
    removed: list[Path] = []
    for here, dirs, _ in os.walk(root):
        removed += clean_dir(here)
        dirs[:] = [d for d in dirs if not d.startswith(".") and d != "data" and not os.path.isdir(os.path.join(here, d, "data"))]
    return removed


_HELD: dict[str, int] = {}  # lock file -> fd, for the locks this process holds (re-entrant)


@contextlib.contextmanager
def exclusive(dest: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on ``dest`` (a lock file ``.NAME.lock`` beside it) while writing.

    A second writer of the same destination gets BadInput at once, naming the holder's pid. The
    lock is re-entrant within one process and released when the process ends, however it ends; a
    lock file left by a dead process is taken over (and removed by :func:`clean_dir`).
    """
    dest = Path(dest).expanduser()
    dest.parent.mkdir(parents=True, exist_ok=True)
    lock = dest.parent.resolve() / f".{dest.name}.lock"
    if str(lock) in _HELD:
        yield
        return
    while True:
        with space_guard(dest):
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            raise BadInput(f"{dest}: is being written by another madrep process (pid {holder}); wait for it or choose another destination") from None
        try:  # the file we locked may have been removed by its releaser or a cleaner meanwhile: lock the new one
            if os.stat(lock).st_ino == os.fstat(fd).st_ino:
                break
        except FileNotFoundError:
            pass
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        with contextlib.suppress(OSError):  # the pid is for the message above only; a full disk may refuse it
            os.pwrite(fd, str(os.getpid()).encode(), 0)
        _HELD[str(lock)] = fd
        yield
    finally:
        if _HELD.get(str(lock)) == fd:
            del _HELD[str(lock)]
            with contextlib.suppress(OSError):
                lock.unlink()
        os.close(fd)


def check_report_path(path: str | os.PathLike) -> Path:
    """Where ``--report`` may write: not a folder, and never one of a run directory's own files."""
    p = Path(path)
    if p.is_dir():
        raise BadInput(f"--report {p}: is a directory; give a file path such as {p / 'report.json'}")
    if p.name in RUN_FILES and (p.parent / "config.json").exists():
        raise BadInput(f"--report {p}: would overwrite a run directory's own {p.name}; choose another path")
    return p


def write_report(path: str | os.PathLike, obj: Any) -> None:
    """Write an evaluator's ``--report`` JSON (see :func:`check_report_path`)."""
    write_json(check_report_path(path), obj)


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike, *, is_dir: bool = False) -> Iterator[Path]:
    """Yield a temporary path next to ``dest``; on success rename it onto ``dest``.

    On any exception (KeyboardInterrupt included) the temporary path is removed and ``dest``
    is left as it was; a full disk or the file size limit becomes :class:`OutOfSpace` naming ``dest``.
    For directories an existing ``dest`` is replaced only after the new one is complete.
    """
    dest = Path(dest)
    with space_guard(dest):
        dest.parent.mkdir(parents=True, exist_ok=True)
        clean_stale(dest)
        prefix = f".{dest.name}.tmp-{os.getpid()}-"
        mask = _umask()
        if is_dir:
            tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=dest.parent))
            os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes 0700 whatever the umask
        else:
            fd, name = tempfile.mkstemp(prefix=prefix, dir=dest.parent, suffix=dest.suffix)
            os.fchmod(fd, 0o666 & ~mask)  # mkstemp makes 0600 whatever the umask
            os.close(fd)
            tmp = Path(name)
        try:
            yield tmp
            if is_dir:
                if dest.exists():
                    old = dest.with_name(f".{dest.name}.old-{os.getpid()}")
                    os.replace(dest, old)
                    os.replace(tmp, dest)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    os.replace(tmp, dest)
            else:
                os.replace(tmp, dest)
        except BaseException:
            if tmp.is_dir():
                shutil.rmtree(tmp, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    tmp.unlink()
            raise


def write_json(path: str | os.PathLike, obj: Any) -> None:
    """Atomically write ``obj`` as indented JSON."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Atomically write a text file."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def _json_default(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
