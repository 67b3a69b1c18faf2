"""Arrays built before they are written: large ones live in a scratch file beside the destination."""
from __future__ import annotations

import contextlib
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from madrep.space import check_room

SCRATCH_MIN_BYTES = 1 << 30  # arrays made by scratch_arrays from this size up live in a file beside the destination


@contextlib.contextmanager
def scratch_arrays(dest: str | Path) -> Iterator[Any]:
    """``alloc(shape, dtype)`` for arrays built before they are written to ``dest``: from ``SCRATCH_MIN_BYTES`` up a
    ``np.memmap`` in a hidden file beside ``dest`` (the disk's room checked first), deleted when the block ends, so
    a million 64 x 64 x 3 frames (12 GB) are rendered and written without ever sitting in memory; else ``np.empty``."""
    dest = Path(dest)
    files: list[Any] = []

    def alloc(shape: tuple[int, ...], dtype: Any) -> np.ndarray:
        nbytes = int(np.prod(shape)) * np.dtype(dtype).itemsize
        if nbytes < SCRATCH_MIN_BYTES:
            return np.empty(shape, dtype)
        check_room(dest, nbytes, 2 * nbytes)  # the scratch file and the dataset written from it
        f = tempfile.NamedTemporaryFile(dir=dest.parent, prefix=f".{dest.name}.", suffix=".scratch")
        files.append(f)
        return np.memmap(f.name, dtype=dtype, mode="w+", shape=tuple(shape))

    try:
        yield alloc
    finally:
        for f in files:
            f.close()
