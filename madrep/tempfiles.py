"""Temporary files that libraries leave behind when madrep builds their envs.

gymnasium-robotics' point and ant mazes write ``/tmp/ant_maze<time>.xml`` and OGBench's mazes a
``tempfile.mkstemp`` XML; neither is ever deleted, so every env made leaves one file in the system's
temporary folder (thousands after a test run). MuJoCo reads the model once, when the env is built, so
:func:`private_tempdir` points Python's ``tempfile`` at a folder of madrep's own for the build and removes
that folder (and only it) afterwards.
"""
from __future__ import annotations

import contextlib
import tempfile
from typing import Iterator


@contextlib.contextmanager
def private_tempdir(prefix: str = "madrep-env-") -> Iterator[str]:
    """Inside the block, ``tempfile.gettempdir()`` is a new private folder, deleted with its content on exit."""
    with tempfile.TemporaryDirectory(prefix=prefix) as private:
        before, tempfile.tempdir = tempfile.tempdir, private
        try:
            yield private
        finally:
            tempfile.tempdir = before
