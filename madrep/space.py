"""A full disk (ENOSPC), a quota (EDQUOT) or the file size limit (EFBIG, ``ulimit -f``) met by a write: one
line naming the destination (:class:`OutOfSpace`, exit status 2), whatever library did the write.

:func:`space_guard` turns a write's error into it; :func:`check_room` refuses before writing what cannot fit;
:func:`run_in_child` runs a writer that cannot fail cleanly (h5py crashes the interpreter inside Minari) in a
child process; :data:`WRITERS` and :func:`give_up` deal with the run directories being written.
"""
from __future__ import annotations

import contextlib
import csv
import errno
import faulthandler
import io
import os
import pickle
import re
import resource
import shutil
import signal
import sys
import traceback
import weakref
from pathlib import Path
from typing import Any, Iterator

from madrep.errors import BadInput

SPACE_ERRORS = {errno.ENOSPC: "no space left on device", errno.EFBIG: "file too large", errno.EDQUOT: "disk quota exceeded"}


class OutOfSpace(BadInput):
    """A write the file system refused for want of room: ENOSPC (disk full), EFBIG (the file size limit,
    ``ulimit -f``) or EDQUOT (quota). The message names the destination, not a temporary."""

    def __init__(self, path: str | os.PathLike, code: int, note: str = "") -> None:
        self.path, self.errno, self.note = Path(path), code, note
        super().__init__(f"{path}: {SPACE_ERRORS[code]}{note}")

    def __reduce__(self) -> Any:  # pickled back from run_in_child's child
        return (OutOfSpace, (str(self.path), self.errno, self.note))


def space_errno(e: BaseException | None) -> int | None:
    """The ENOSPC / EFBIG / EDQUOT behind ``e`` (an OSError, or a library's error that quotes one, such as
    h5py's ``errno = 27`` or safetensors' ``File too large``), looking through its causes; else None."""
    seen: set[int] = set()
    while e is not None and id(e) not in seen and not isinstance(e, BadInput):
        seen.add(id(e))
        if isinstance(e, OSError) and e.errno in SPACE_ERRORS:
            return e.errno
        text = str(e).lower()
        for m in re.finditer(r"errno\s*(?:=\s*)?(\d+)", text):
            if int(m.group(1)) in SPACE_ERRORS:
                return int(m.group(1))
        for code, words in SPACE_ERRORS.items():
            if words in text:
                return code
        e = e.__cause__ or e.__context__
    return None


@contextlib.contextmanager
def space_guard(path: str | os.PathLike, on_full: Any = None) -> Iterator[None]:
    """Turn a write's ENOSPC / EFBIG / EDQUOT (:func:`space_errno`) into :class:`OutOfSpace` naming ``path``;
    ``on_full(err) -> err``, if given, deals with the writer's other files first (a run's)."""
    try:
        yield
    except OutOfSpace as e:
        raise (on_full(e) if on_full else e) from None
    except BadInput:
        raise
    except Exception as e:
        code = space_errno(e)
        if code is None:
            raise
        raise (on_full or (lambda err: err))(OutOfSpace(path, code)) from None


WRITERS: weakref.WeakSet = weakref.WeakSet()  # what this process writes (run directories), each with out_of_space(err) -> err


def out_of_space(e: BaseException) -> OutOfSpace | None:
    """For a full disk or the file size limit met anywhere (``e``: :class:`OutOfSpace`, or an OSError): the
    one-line error, after each of :data:`WRITERS` dealt with its files; None for any other error."""
    code = e.errno if isinstance(e, OutOfSpace) else space_errno(e) if isinstance(e, OSError) else None
    if code is None:
        return None
    where = getattr(e, "filename", None) or next((w.path for w in WRITERS), "a file being written")
    err = e if isinstance(e, OutOfSpace) else OutOfSpace(where, code)
    for writer in list(WRITERS):
        err = writer.out_of_space(err)
    return err


def give_up(folder: Path, err: OutOfSpace, *, keep: bool, made: bool, written: Any) -> OutOfSpace:
    """A run directory whose write met a full disk: ``keep`` it (it has a checkpoint, or was there before) to
    be resumed, or remove what this process ``written`` there (``made``: the folder itself). ``err`` says which."""
    if keep:
        return OutOfSpace(err.path, err.errno, f"{err.note}; {folder} is kept unfinished: free some space and continue it with --resume")
    if made:
        shutil.rmtree(folder, ignore_errors=True)
    for name in () if made else written:
        (folder / name).unlink(missing_ok=True)
    return OutOfSpace(err.path, err.errno, f"{err.note}; nothing was kept in {folder}")


def append_row(path: str | os.PathLike, values: list[Any]) -> None:
    """Append one CSV row to ``path`` whole or not at all (a full disk leaves the file as it was)."""
    line = io.StringIO()
    csv.writer(line).writerow(values)
    data = line.getvalue().encode()
    with open(path, "ab", buffering=0) as f:
        end = f.seek(0, os.SEEK_END)
        try:
            while data:
                data = data[f.write(data):]
        except OSError:
            os.truncate(path, end)
            raise


def free_bytes(path: str | os.PathLike) -> int:
    """Bytes an unprivileged writer may still use on the file system holding ``path`` (or its nearest
    existing parent)."""
    p = Path(path).absolute()
    while not p.exists() and p != p.parent:
        p = p.parent
    st = os.statvfs(p)
    return st.f_bavail * st.f_frsize


def check_room(dest: str | os.PathLike, file_bytes: int, total_bytes: int | None = None) -> None:
    """OutOfSpace before writing when the largest file (``file_bytes``, a lower bound) cannot fit under the
    file size limit, or all the files (``total_bytes``, default ``file_bytes``) cannot fit on the disk."""
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    if soft != resource.RLIM_INFINITY and file_bytes > soft:
        raise OutOfSpace(dest, errno.EFBIG, f" (it needs at least {file_bytes} bytes; the file size limit is {soft})")
    need = file_bytes if total_bytes is None else total_bytes
    if need > free_bytes(dest):
        raise OutOfSpace(dest, errno.ENOSPC, f" (it needs at least {need} bytes; {free_bytes(dest)} are free)")


def run_in_child(fn: Any, dest: str | os.PathLike, need: int = 0) -> None:
    """Run ``fn()`` in a forked child process and wait for it; its exception, if any, is raised here.

    For writers in libraries that cannot fail cleanly (h5py, inside Minari, crashes the interpreter when
    a write meets a full disk or the file size limit): the child writes (into a temporary the caller
    removes), this process survives whatever happens to it. A child killed by a signal is reported as
    :class:`OutOfSpace` when the file size limit is finite or fewer than ``need`` bytes (an estimate of
    what it writes) are free, else as a one-line BadInput naming ``dest``. The child dumps no core.
    """
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    r, w = os.pipe()
    parent = os.getpid()
    try:
        pid = os.fork()
    except OSError:  # no memory to fork a large process: write here
        os.close(r)
        os.close(w)
        return fn()
    if pid == 0:  # the child: never returns
        code = 0
        try:
            os.close(r)
            with contextlib.suppress(Exception):  # Linux: die with this process (PR_SET_PDEATHSIG)
                import ctypes

                ctypes.CDLL(None).prctl(1, signal.SIGKILL)
            if os.getppid() != parent:
                os._exit(1)
            resource.setrlimit(resource.RLIMIT_CORE, (0, resource.getrlimit(resource.RLIMIT_CORE)[1]))
            faulthandler.disable()  # a crash is reported by this process, in one line
            ignored: list[BaseException] = []  # h5py prints the writes that failed while closing, and goes on
            sys.unraisablehook = lambda u: ignored.append(u.exc_value)
            sys.excepthook = lambda t, v, tb: ignored.append(v)
            fn()
            for e in ignored:
                if space_errno(e) is not None:
                    raise e
        except BaseException as e:
            code = 1
            with contextlib.suppress(BaseException):
                try:
                    payload = pickle.dumps((e, traceback.format_exc()))
                except Exception:
                    payload = pickle.dumps((RuntimeError(f"{type(e).__name__}: {e}"), traceback.format_exc()))
                with os.fdopen(w, "wb") as f:
                    f.write(payload)
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(BaseException):
                    stream.flush()
            os._exit(code)
    os.close(w)
    try:
        with os.fdopen(r, "rb") as f:
            data = f.read()
        _, status = os.waitpid(pid, 0)
    except BaseException:  # interrupted here: the child goes too
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
        raise
    if data:
        try:
            exc, tb = pickle.loads(data)
        except Exception:
            exc, tb = RuntimeError(f"{dest}: the writer's child process failed (unreadable report)"), ""
        code = space_errno(exc)
        if code is not None:
            raise OutOfSpace(dest, code) from None
        if not isinstance(exc, (BadInput, KeyboardInterrupt)) and tb:
            exc.add_note(f"in madrep's writer process:\n{tb}")
        raise exc
    if os.WIFSIGNALED(status) or os.waitstatus_to_exitcode(status) != 0:
        how = f"signal {os.WTERMSIG(status)}" if os.WIFSIGNALED(status) else f"exit status {os.WEXITSTATUS(status)}"
        if os.WIFSIGNALED(status) and os.WTERMSIG(status) in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            raise BadInput(f"{dest}: the writer was stopped ({how}); nothing was written there")
        if resource.getrlimit(resource.RLIMIT_FSIZE)[0] != resource.RLIM_INFINITY:
            raise OutOfSpace(dest, errno.EFBIG, f" (the writer crashed at the file size limit, {how})")
        if free_bytes(dest) < max(need, 1 << 20):
            raise OutOfSpace(dest, errno.ENOSPC, f" (the writer crashed, {how})")
        raise BadInput(f"{dest}: the writer crashed ({how}); nothing was written there")
