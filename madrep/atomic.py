"""Write beside the destination, then rename into place: no half-written outputs.

Also the destination rules every writer shares: one writer at a time (:func:`exclusive`), the
umask honoured, temporaries of dead writers cleaned up, reports never written over a run's files.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any, Iterator

from madrep.errors import BadInput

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


def clean_stale(dest: Path) -> None:
    """Remove ``.NAME.tmp-PID-*`` / ``.NAME.old-PID`` leftovers beside ``dest`` of writers that died."""
    for p in dest.parent.glob(f".{dest.name}.tmp-*") if dest.parent.is_dir() else ():
        parts = p.name[len(f".{dest.name}.tmp-"):].split("-", 1)
        if parts[0].isdigit() and not _alive(int(parts[0])):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
    for p in dest.parent.glob(f".{dest.name}.old-*") if dest.parent.is_dir() else ():
        pid = p.name.rsplit("-", 1)[-1]
        if pid.isdigit() and not _alive(int(pid)):
            shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)


_HELD: dict[str, int] = {}  # lock file -> fd, for the locks this process holds (re-entrant)


@contextlib.contextmanager
def exclusive(dest: str | os.PathLike) -> Iterator[None]:
    """Hold an exclusive lock on ``dest`` (a lock file ``.NAME.lock`` beside it) while writing.

    A second writer of the same destination gets BadInput at once, naming the holder's pid. The
    lock is re-entrant within one process and released when the process ends, however it ends.
    """
    dest = Path(dest).expanduser()
    dest.parent.mkdir(parents=True, exist_ok=True)
    lock = dest.parent.resolve() / f".{dest.name}.lock"
    if str(lock) in _HELD:
        yield
        return
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as e:
            if e.errno not in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise
            holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            raise BadInput(f"{dest}: is being written by another madrep process (pid {holder}); wait for it or choose another destination") from None
        os.ftruncate(fd, 0)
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
    is left as it was. For directories an existing ``dest`` is replaced only after the new
    one is complete.
    """
    dest = Path(dest)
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
