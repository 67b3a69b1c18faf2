"""The dispatcher of ``madrep collect``'s special collectors, the continuous-state generators that are not a
policy stepped through a gymnasium env: ``--policy navigate | random`` on a point maze
(:mod:`madrep.collect.pointmaze`), ``--policy random-start`` on MountainCar-v0 (:mod:`madrep.collect.mountaincar`)
and ``--policy ogbench`` (:mod:`madrep.collect.ogbench`)."""
from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import Any

from madrep.collect.mountaincar import mountaincar_random_starts
from madrep.collect.ogbench import collect_ogbench_dataset
from madrep.collect.partial import claimed
from madrep.collect.pointmaze import collect_point_maze
from madrep.collect.results import CollectResult, destination
from madrep.data import write_dataset
from madrep.data.scratch import scratch_arrays
from madrep.errors import BadInput


def collect_special(env_id: str, policy: str, episodes: int, out: Any, *, seed: int, format: str,
                    env_kwargs: dict | None, max_steps: int | None, overwrite: bool, n_envs: int, resume: bool = False,
                    checkpoint_every: float = 60.0):
    """``madrep collect`` for the continuous-state generators: ``--policy navigate | random`` on a point maze
    (``PointMaze_*`` ids or ``--env-kwargs '{"maze_map": ...}'``; ``--max-steps`` = episode length, default
    200), ``--policy random-start`` on MountainCar-v0 (uniform starts, random actions, 200 steps) and
    ``--policy ogbench`` on ``pointmaze-*`` ids (OGBench's own procedure). The point-maze and OGBench
    collectors checkpoint by batch of episodes in ``.NAME.partial`` beside ``out`` (``resume`` continues);
    random-start MountainCar takes a second and starts again."""
    kw = dict(env_kwargs or {})
    if policy == "ogbench":
        return collect_ogbench_dataset(env_id, episodes, out, seed=seed, format=format, max_steps=max_steps, overwrite=overwrite,
                                       n_envs=n_envs, view=str(kw.get("view", "xy")), noise=float(kw.get("noise", 0.5)), resume=resume, checkpoint_every=checkpoint_every)
    if episodes <= 0:
        raise BadInput(f"--episodes: must be >= 1, got {episodes}")
    dest = destination(out, format)
    if dest.exists() and not overwrite:
        raise BadInput(f"{dest}: already exists (pass --overwrite to replace it)")
    t0 = time.perf_counter()
    steps = int(max_steps or 200)
    if policy == "random-start" and not env_id.startswith("MountainCar"):
        raise BadInput(f"--policy random-start: only for MountainCar-v0, not {env_id!r}")
    record = {"env_id": env_id, "env_kwargs": kw, "policy": policy, "episodes": episodes, "max_steps": steps, "seed": seed,
              "n_envs": n_envs, "format": format}
    with (contextlib.nullcontext(None) if policy == "random-start" else claimed(dest, record, resume=resume, overwrite=overwrite)) as partial, \
            scratch_arrays(dest) as alloc:
        if policy == "random-start":
            ds = mountaincar_random_starts(episodes, steps, seed=seed)
        else:
            maze = kw.get("maze_map") or kw.get("maze") or env_id
            ds = collect_point_maze(maze, policy, episodes, steps, seed=seed, noise=float(kw.get("noise", 0.5)), n_envs=n_envs,
                                    partial=partial, checkpoint_every=checkpoint_every)
            if kw.get("view", "xy") != "xy":  # the same trajectories (same seed), observed through the view
                from madrep.envs.pointmaze import cell_maze
                from madrep.envs.views import apply_view

                ds = apply_view(ds, kw["view"], cell_maze(maze), seed=seed, alloc=alloc)
        seconds = time.perf_counter() - t0
        meta = {k: v for k, v in ds.metadata.items() if k != "policy"}
        meta.update({"seed": seed, "episodes": episodes, "max_steps": steps, "collect_seconds": round(seconds, 3)})
        path = write_dataset(ds, out, format=format, env_id=env_id, env_kwargs=kw, policy=policy, metadata=meta, overwrite=overwrite)
        returns, fingerprint = ds.episode_returns(), ds.fingerprint()
    summary = {"path": str(path), "env_id": env_id, "policy": policy, "episodes": int(ds.n_episodes), "steps": int(ds.n_steps),
               "mean_return": float(returns.mean()), "max_return": float(returns.max()), "min_return": float(returns.min()),
               "seconds": seconds, "env_steps": int(ds.n_steps), "steps_per_s": ds.n_steps / max(seconds, 1e-9),
               "fingerprint": fingerprint}
    return CollectResult(path=Path(path), summary=summary)
