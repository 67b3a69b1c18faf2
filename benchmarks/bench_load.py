"""Time ``madrep.data.load_dataset`` against Minari's own episode iterator on a 1M-step dataset.

    python benchmarks/bench_load.py [--episodes 1000] [--steps 1000] [--workdir /tmp/madrep-bench]

Writes the dataset once (cached under --workdir), then reports best-of-``--repeats`` wall times
for both readers, checks they return identical arrays, and prints the speed-up (goal: >= 5x).
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np


def make_dataset(n_episodes: int, n_steps: int, seed: int):
    from madrep.data import Dataset

    rng = np.random.default_rng(seed)
    n = n_episodes * n_steps
    offsets = np.arange(n_episodes + 1, dtype=np.int64) * n_steps
    term = np.zeros(n, dtype=bool)
    trunc = np.zeros(n, dtype=bool)
    trunc[offsets[1:] - 1] = True
    return Dataset(
        observations=rng.normal(size=(n + n_episodes, 4)).astype(np.float32),
        actions=rng.integers(0, 4, size=n).astype(np.int64),
        rewards=-np.ones(n),
        terminations=term,
        truncations=trunc,
        step_offsets=offsets,
        metadata={"policy": "random"},
    )


def minari_concat(dataset_id: str):
    """What a user of Minari's API does: iterate episodes and concatenate."""
    import minari

    obs, act, rew, term, trunc, lengths = [], [], [], [], [], []
    for ep in minari.load_dataset(dataset_id).iterate_episodes():  # noqa: B007
        obs.append(ep.observations)
        act.append(ep.actions)
        rew.append(ep.rewards)
        term.append(ep.terminations)
        trunc.append(ep.truncations)
        lengths.append(len(ep.actions))
    return np.concatenate(obs), np.concatenate(act), np.concatenate(rew), np.concatenate(term), np.concatenate(trunc), lengths


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=1000, help="number of episodes (default 1000)")
    ap.add_argument("--steps", type=int, default=1000, help="steps per episode (default 1000)")
    ap.add_argument("--workdir", default="/tmp/madrep-bench", help="Minari root for the cached dataset (default /tmp/madrep-bench)")
    ap.add_argument("--repeats", type=int, default=3, help="timed repetitions, best is reported (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the synthetic dataset (default 0)")
    args = ap.parse_args()
    os.environ["MINARI_DATASETS_PATH"] = str(Path(args.workdir).resolve())
    from madrep.data import load_dataset, write_dataset
    from madrep.data.readers import FLAT_FILE as FLAT

    dataset_id = f"madrep/bench-{args.episodes}x{args.steps}-v0"
    root = Path(os.environ["MINARI_DATASETS_PATH"])
    if not (root / dataset_id / "data" / "main_data.hdf5").exists():
        t0 = time.perf_counter()
        write_dataset(make_dataset(args.episodes, args.steps, args.seed), dataset_id)
        print(f"wrote {dataset_id} ({args.episodes * args.steps} steps) in {time.perf_counter() - t0:.2f} s")

    def best(fn):
        times, out = [], None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            out = fn()
            times.append(time.perf_counter() - t0)
        return min(times), out

    from madrep.data import validate_dataset
    from madrep.data.readers import _read_minari, resolve_source

    data_dir = resolve_source(dataset_id)[1]
    t_madrep, ds = best(lambda: load_dataset(dataset_id))
    t_groups, ds_groups = best(lambda: validate_dataset(_read_minari(data_dir, use_flat=False)))
    t_minari, (obs, act, rew, term, trunc, lengths) = best(lambda: minari_concat(dataset_id))
    same = ds_groups.fingerprint() == ds.fingerprint() and (
        np.array_equal(ds.observations, obs)
        and np.array_equal(ds.actions, act)
        and np.array_equal(ds.rewards, rew)
        and np.array_equal(ds.terminations, term)
        and np.array_equal(ds.truncations, trunc)
        and np.array_equal(ds.episode_lengths, lengths)
    )
    print(f"dataset                : {dataset_id}  ({ds.n_episodes} episodes, {ds.n_steps} steps, obs {ds.obs_shape} {ds.observations.dtype})")
    print(f"madrep load_dataset    : {t_madrep:8.3f} s   (flat companion {FLAT}, validation included, best of {args.repeats})")
    print(f"madrep episode groups  : {t_groups:8.3f} s   (main_data.hdf5 only, low-level h5py, validation included)")
    print(f"minari iterate+concat  : {t_minari:8.3f} s   (best of {args.repeats})")
    print(f"speed-up load_dataset  : {t_minari / t_madrep:8.1f} x   (goal >= 5x)")
    print(f"speed-up episode groups: {t_minari / t_groups:8.1f} x   (a Minari dataset written by another tool)")
    print(f"identical arrays       : {same}")


if __name__ == "__main__":
    main()
