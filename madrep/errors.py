"""Errors that the CLI turns into one line on stderr and exit status 2."""
from __future__ import annotations


class BadInput(Exception):
    """Bad user input: unknown env, malformed dataset, mismatched checkpoint, bad option.

    The message is one line that names the file or field and what is wrong with it.
    """

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))


class DatasetError(BadInput):
    """A dataset that cannot be read or fails validation."""


class RunDirError(BadInput):
    """A run directory that is missing, incomplete, tampered with or mismatched."""
