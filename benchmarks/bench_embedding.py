"""Benchmark of MAD embedding training on a CPU (issue 3).

Prints (1) training throughput, pairs/s and steps/s at batch 512 with 1 and 2 torch threads, for
the default objective and the thesis objective of ch. 8; (2) wall time (setup + training,
evaluations excluded) until Pearson >= 0.99 against exact MAD on EmptyGridWorld and CliffWalking
random-walk datasets (uniform random starts, 100-step walks, 300 walks), with the ratio CV at that
time and the time until Pearson >= 0.99 *and* ratio CV <= 0.08.

    python benchmarks/bench_embedding.py [--steps 3000] [--eval-every 100] [--jitter 0.0]
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from madrep.envs.grid_walks import grid_random_walks
from madrep.envs import make
from madrep.envs.mad import grid_state_graph
from madrep.tables import format_table
from madrep.runs import RunDir
from madrep.train import EmbeddingConfig, train_embedding

KW = {"random_start": True, "goal": None, "max_steps": 100}


def dataset(env_id: str, jitter: float = 0.0, walks: int = 300, seed: int = 1):
    env = make(env_id, jitter=jitter, **KW).unwrapped
    return grid_random_walks(env, walks, seed=seed), grid_state_graph(make(env_id, **KW).unwrapped)


def throughput(tmp: Path) -> list[tuple[str, str]]:
    ds, _ = dataset("madrep/EmptyGridWorld-v0")
    rows = []
    for objective in ("auto", "thesis-ch8"):
        for threads in (1, 2):
            out = tmp / f"tp-{objective}-{threads}"
            train_embedding(ds, out, EmbeddingConfig(objective=objective, steps=300, eval_every=100, threads=threads), progress=False)
            m = RunDir(out).read_metrics()[1:]  # skip the first window (warm-up)
            sps = np.mean([float(r["steps_per_s"]) for r in m])
            pps = np.mean([float(r["pairs_per_s"]) for r in m])
            rows.append((f"{objective} threads={threads}", f"{sps:7.1f} steps/s  {pps:9.0f} pairs/s"))
    return rows


def time_to_quality(tmp: Path, env_id: str, steps: int, eval_every: int, jitter: float) -> list[tuple[str, str]]:
    ds, graph = dataset(env_id, jitter)
    out = tmp / f"q-{env_id.split('/')[-1]}-{jitter}"
    t = time.perf_counter()
    train_embedding(ds, out, EmbeddingConfig(steps=steps, eval_every=eval_every), eval_graph=graph, progress=False)
    wall = time.perf_counter() - t
    summ = RunDir(out).read_summary()
    setup = float(summ["setup_s"])
    rows = RunDir(out).read_metrics()
    name = env_id.split("/")[-1] + (f" jitter={jitter}" if jitter else "")
    hit = next((r for r in rows if float(r["pearson"]) >= 0.99), None)
    both = next((r for r in rows if float(r["pearson"]) >= 0.99 and float(r["ratio_cv"]) <= 0.08), None)
    last = rows[-1]
    res = [(f"{name}: objective", str(summ["objective"]) + f" (setup {setup:.1f} s)")]
    if hit:
        res.append((f"{name}: Pearson >= 0.99 at", f"{setup + float(hit['time_s']):.1f} s (step {hit['step']}, ratio CV {float(hit['ratio_cv']):.3f})"))
    else:
        res.append((f"{name}: Pearson >= 0.99 at", "not reached"))
    res.append((f"{name}: + ratio CV <= 0.08 at", f"{setup + float(both['time_s']):.1f} s (step {both['step']})" if both else "not reached"))
    res.append((f"{name}: final", f"Pearson {float(last['pearson']):.4f}, Spearman {float(last['spearman']):.4f}, ratio CV {float(last['ratio_cv']):.3f} "
                                  f"after {setup + float(last['time_s']):.1f} s ({last['step']} steps; {wall:.0f} s with evaluations)"))
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--eval-every", type=int, default=100)
    ap.add_argument("--jitter", type=float, default=0.0)
    ap.add_argument("--skip-throughput", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows: list[tuple[str, str]] = []
        if not args.skip_throughput:
            rows += throughput(tmp)
        for env_id in ("madrep/EmptyGridWorld-v0", "madrep/CliffWalking-v0"):
            rows += time_to_quality(tmp, env_id, args.steps, args.eval_every, args.jitter)
        print(format_table(rows, header=("bench_embedding (batch 512, CPU)", "result")))


if __name__ == "__main__":
    main()
