"""Shared fixtures of the partition / compression / bottleneck tests: tiny real runs, built once per session."""
from __future__ import annotations

import atexit
import functools
import shutil
import tempfile
from pathlib import Path

import numpy as np

TWO_ROOMS = (
    "#########",
    "#...#...#",
    "#.......#",
    "#...#...#",
    "#########",
)
FOUR_KW = {"goal": None, "random_start": True}


@functools.lru_cache(maxsize=None)
def tmpdir() -> Path:
    """One folder per test process for the shared runs, removed when the process exits."""
    path = Path(tempfile.mkdtemp(prefix="madrep-partition-tests-"))
    atexit.register(shutil.rmtree, path, ignore_errors=True)
    return path


def two_rooms_env(**kw):
    from madrep.envs.grid import GridSpec, GridWorld

    return GridWorld(GridSpec(layout=TWO_ROOMS, random_start=True, max_steps=50, regions="rooms"), goal=None, **kw)


@functools.lru_cache(maxsize=None)
def four_rooms_dataset() -> Path:
    """200 random walks on the four-room task (random starts, no goal) as an HDF5 file."""
    import madrep.envs as E
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.data import write_dataset

    env = E.make("FourRooms-v0", **FOUR_KW).unwrapped
    ds = grid_random_walks(env, 200, seed=0)
    return write_dataset(ds, tmpdir() / "four.hdf5", format="hdf5", env_id="madrep/FourRooms-v0", env_kwargs=FOUR_KW)


@functools.lru_cache(maxsize=None)
def four_rooms_embedding() -> Path:
    """A real MAD embedding run on the four-room walks (tiny budget)."""
    from madrep.data import load_dataset
    from madrep.train import EmbeddingConfig, train_embedding

    out = tmpdir() / "emb-four"
    train_embedding(load_dataset(four_rooms_dataset()), out, EmbeddingConfig(steps=500, batch=256, seed=0), progress=False)
    return out


def one_line_error(capsys, argv: list[str]) -> str:
    """Run the CLI, assert exit status 2 and exactly one stderr line; return it."""
    from madrep.cli import main

    rc = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2, (rc, err)
    assert len(err) == 1 and err[0].startswith("madrep: error:"), err
    return err[0]


def rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)
