"""Tiny goal-reaching pipeline shared by the chapter-8 tests: a small multi-goal grid, random walks,
a MAD embedding, a dynamics run and GCSL runs, built once per session into a cached directory."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from madrep.collect.grid_walks import grid_random_walks
from madrep.data import write_dataset
from madrep.envs import worlds
from madrep.envs.grid import GridSpec, GridWorld

SIZE = 8


def small_grid() -> GridWorld:
    """8×8 open grid, a goal per episode, -1 per step, 24 steps (a small GridWorld40)."""
    spec = GridSpec(worlds.open_layout(SIZE, SIZE), random_start=True, sample_goal=True, max_steps=24,
                    step_reward=-1.0, goal_reward=0.0)
    return GridWorld(spec)


def build(root: Path) -> dict[str, Path]:
    """Dataset, embedding, dynamics, GCSL and GCSL-TVP runs under ``root`` (reused when present)."""
    import torch

    from madrep.data import load_dataset
    from madrep.train.dynamics import DynamicsConfig
    from madrep.train.gcsl import GCSLConfig
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.dynamics import train_dynamics
    from madrep.train.gcsl import train_gcsl

    torch.set_num_threads(1)
    paths = {name: root / name for name in ("data.hdf5", "emb", "dyn", "gcsl", "gcsl_tvp")}
    if (paths["gcsl_tvp"] / "summary.json").exists():
        return paths
    root.mkdir(parents=True, exist_ok=True)
    env = small_grid()
    ds = grid_random_walks(env, 120, seed=0)
    write_dataset(ds, paths["data.hdf5"], format="hdf5")
    ds = load_dataset(paths["data.hdf5"])
    train_embedding(ds, paths["emb"], EmbeddingConfig(objective="thesis-ch8", head="l1", bins=0, dim=16, hidden=(64, 64), steps=200,
                                                     batch=256, eval_every=200, seed=0), progress=False)
    train_dynamics(ds, paths["dyn"], DynamicsConfig(embedding=str(paths["emb"]), hidden=(64, 64), steps=400, batch_size=256, lr=3e-3,
                                                    log_every=400, seed=0), progress=False)
    for name, tvp in (("gcsl", False), ("gcsl_tvp", True)):
        train_gcsl(ds, paths[name], GCSLConfig(hidden=(64, 64), steps=250, batch_size=256, lr=2e-3, tvp=tvp, log_every=250, seed=0), progress=False)
    return paths


def random_actor(seed: int):
    rng = np.random.default_rng(seed)
    return lambda obs, goal, remaining: rng.integers(4, size=len(obs))
