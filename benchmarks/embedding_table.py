"""The README's MAD embedding table: Pearson / Spearman / ratio CV against exact MAD on the six grid worlds.

300 random walks of 100 steps from uniform random starts (seed 1, reward-free), train-embedding
defaults (3000 steps, seed 0), with and without jitter 0.3, and the thesis ch. 8 objective
(td-regression). Exact MAD over all ordered state pairs, queried at the noise-free cell observations.

    python benchmarks/embedding_table.py [--worlds EmptyGridWorld-v0 ...] [--columns default jitter td-regression] [--set head_groups=4]
                                         [--report docs/results/reports/embeddings/grid.json]

``--report`` writes {world: {column: {pearson, spearman, ratio_cv, objective, train_time_s}}} as JSON
(the docs' results pages are generated from it by scripts/results_pages.py).
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import torch

WORLDS = ("EmptyGridWorld-v0", "NineRooms0-v0", "CorridorMaze-v0", "CliffWalking-v0", "OneWayMaze-v0", "KeyDoorGridWorld-v0")
COLUMNS = {"default": ({}, 0.0), "jitter": ({}, 0.3), "td-regression": ({"objective": "td-regression"}, 0.0)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--worlds", nargs="+", default=list(WORLDS))
    p.add_argument("--columns", nargs="+", default=list(COLUMNS), choices=list(COLUMNS))
    p.add_argument("--steps", type=int, default=3000)
    p.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                   help="EmbeddingConfig overrides for every column, e.g. head_groups=4 (JSON values)")
    p.add_argument("--report", default=None, help="also write the figures as JSON to this path")
    args = p.parse_args()
    torch.set_num_threads(1)
    import madrep.envs as envs
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.tables import format_table
    from madrep.train import EmbeddingConfig, train_embedding

    import json

    overrides = {k: json.loads(v) for k, v in (item.split("=", 1) for item in args.set)}
    rows, report = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        for world in args.worlds:
            graph = envs.exact_mad(world, random_start=True, goal=None)
            row = [world.removesuffix("-v0")]
            for col in args.columns:
                options, jitter = COLUMNS[col]
                env = envs.make(world, random_start=True, goal=None, max_steps=100, jitter=jitter).unwrapped
                ds = grid_random_walks(env, 300, seed=1)
                run = train_embedding(ds, Path(tmp) / f"{world}-{col}", EmbeddingConfig(steps=args.steps, eval_every=args.steps, **{**overrides, **options}),
                                      eval_graph=graph, progress=False)
                s = run.read_summary()
                report.setdefault(world.removesuffix("-v0"), {})[col] = {
                    "pearson": s["eval_pearson"], "spearman": s["eval_spearman"], "ratio_cv": s["eval_ratio_cv"],
                    "objective": s["objective"], "train_time_s": s["train_time_s"]}
                row.append(f"{s['eval_pearson']:.4f} / {s['eval_spearman']:.4f} / {s['eval_ratio_cv']:.3f} ({s['objective']})")
                print(world, col, row[-1], flush=True)
            rows.append(row)
    print(format_table(rows, ("world", *args.columns), align="l" * (1 + len(args.columns))))
    if args.report:
        from madrep.atomic import write_report

        write_report(args.report, report)


if __name__ == "__main__":
    main()
