"""Time and peak memory of the stitch objective on 1M transitions of point-maze data (OGBench's navigate size).

    python benchmarks/bench_continuous.py                      # collect 1000 x 1000 navigate steps, train 3000 steps
    python benchmarks/bench_continuous.py --data pm1m.hdf5     # reuse (or write) the dataset file

Prints the collection time, the graph set-up time, Pearson / ratio CV against the cell-level truth
at the free-cell centres every ``--eval-every`` steps (from metrics.csv), the training time and the
process's peak RSS. One torch thread (the trainer's default).
"""
from __future__ import annotations

import argparse
import csv
import json
import resource
import sys
import tempfile
import time
from pathlib import Path


def peak_rss_gb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20  # kB on Linux


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maze", default="medium", help="point maze: medium | large | dead-ends | umaze (default medium)")
    p.add_argument("--episodes", type=int, default=1000)
    p.add_argument("--length", type=int, default=1000, help="steps per episode (default 1000: 1M transitions)")
    p.add_argument("--policy", default="navigate", help="navigate | random")
    p.add_argument("--steps", type=int, default=3000, help="training steps (default 3000)")
    p.add_argument("--eval-every", type=int, default=500)
    p.add_argument("--data", default=None, help="dataset file to reuse, or to write when missing (hdf5)")
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args(argv)

    from madrep.data import load_dataset, write_dataset
    from madrep.envs.pointmaze import cell_maze
    from madrep.train.mad_embedding import EmbeddingConfig, train_embedding

    t0 = time.perf_counter()
    if a.data and Path(a.data).exists():
        ds = load_dataset(a.data)
        print(f"dataset {a.data}: {ds.n_steps} transitions (loaded in {time.perf_counter() - t0:.1f} s)")
    else:
        from madrep.collect.pointmaze import collect_point_maze

        ds = collect_point_maze(a.maze, a.policy, a.episodes, a.length, seed=a.seed)
        print(f"collected {ds.n_steps} transitions of {a.policy} on {a.maze} in {time.perf_counter() - t0:.1f} s")
        if a.data:
            write_dataset(ds, a.data, format="hdf5")
    print(f"peak RSS after data: {peak_rss_gb():.2f} GB", flush=True)
    truth = cell_maze(a.maze)
    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        run = train_embedding(ds, Path(tmp) / "run", EmbeddingConfig(steps=a.steps, eval_every=a.eval_every, seed=a.seed),
                              eval_graph=truth, progress=False)
        wall = time.perf_counter() - t1
        summary = json.loads((run.path / "summary.json").read_text())
        with open(run.path / "metrics.csv") as f:
            for row in csv.DictReader(f):
                print(f"step {row['step']:>6}  train time {float(row['time_s']):7.1f} s  pearson {float(row['pearson']):.4f}  "
                      f"ratio_cv {float(row['ratio_cv']):.4f}")
    g = summary.get("stitch_graph", {})
    print(f"objective {summary['objective']} head {summary['head']}: graph {g.get('n_nodes')} nodes (voxel {g.get('voxel', 0):.2f} steps), "
          f"{g.get('n_sources')} sources")
    print(f"setup (graph + shortest paths) {summary['setup_s']:.1f} s, training {summary['train_time_s']:.1f} s, "
          f"wall {wall:.1f} s (with evaluations)")
    print(f"final pearson {summary['eval_pearson']:.4f} ratio_cv {summary['eval_ratio_cv']:.4f}")
    print(f"peak RSS {peak_rss_gb():.2f} GB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
