"""Projecting frames on principal components: the dense product against madrep's sparse differences.

Every pass of the ``pca`` encoder and of the stitching graph over a dataset of frames multiplies each frame by a
(D, k) matrix (D = 64 x 64 x 3, k = 128). ``madrep.projection.project_rows`` takes each chunk as x_0 @ M + (x - x_0) @ M,
the difference from the chunk's first frame sparse where frames share a background. This times both on the frames
of one ``navigate`` collection seen through ``pixels-N`` (one thread) and prints microseconds per frame::

    python benchmarks/bench_projection.py --frames 20000 --report projection.json
"""
from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maze", default="PointMaze_Medium-v3")
    ap.add_argument("--view", default="pixels-64")
    ap.add_argument("--frames", type=int, default=20000)
    ap.add_argument("--components", type=int, default=128)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report", default=None)
    a = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    from madrep.collect.pointmaze import collect_point_maze
    from madrep.projection import project_rows
    from madrep.envs.pointmaze import cell_maze
    from madrep.envs.views import apply_view

    episodes = max(1, a.frames // 201)
    ds = apply_view(collect_point_maze(a.maze, "navigate", episodes, 200, seed=a.seed), a.view, cell_maze(a.maze), seed=a.seed)
    x = np.asarray(ds.observations).reshape(len(ds.observations), -1)
    m = np.random.default_rng(a.seed).normal(size=(x.shape[1], a.components)).astype(np.float32)
    rows = max(1, (32 << 20) // (4 * x.shape[1]))
    t0 = time.perf_counter()
    dense = np.concatenate([x[k : k + rows].astype(np.float32) @ m for k in range(0, len(x), rows)])
    t1 = time.perf_counter()
    sparse = project_rows(x, m)
    t2 = time.perf_counter()
    density = float(np.mean([np.mean(x[k : k + rows] != x[k]) for k in range(0, len(x), rows)]))
    out = {"maze": a.maze, "view": a.view, "frames": int(len(x)), "components": a.components, "coords": int(x.shape[1]),
           "dense_us_per_frame": 1e6 * (t1 - t0) / len(x), "sparse_us_per_frame": 1e6 * (t2 - t1) / len(x),
           "speedup": (t1 - t0) / max(t2 - t1, 1e-9), "difference_density": density,
           "max_rel_error": float(np.abs(sparse - dense).max() / np.abs(dense).max())}
    print(f"{a.view} on {a.maze}, {len(x)} frames x {x.shape[1]} -> {a.components}: dense {out['dense_us_per_frame']:.0f} us/frame, "
          f"sparse differences {out['sparse_us_per_frame']:.0f} us/frame ({out['speedup']:.1f}x; {100 * density:.1f} % of pixels differ "
          f"from the chunk's first frame; max relative error {out['max_rel_error']:.1e})")
    if a.report:
        Path(a.report).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
