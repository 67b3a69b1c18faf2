"""The stitching graph's own distances through views: one unit of length for the whole graph against local units.

For each view dataset that ``bench_views.py`` collected (``WORK/MAZE-VIEW.hdf5``; ``ogb-medium-VIEW.hdf5`` for
OGBench's ``pointmaze-medium-navigate-v0`` as ``results.sh views`` collects it), builds the stitching graph
that ``train-embedding`` would build (``madrep.data.neighbours.stitch_graph``, its defaults and its seed) four
times: with ``unit_neighbours=0`` (one unit: the 90th-percentile step of the whole dataset), with the default
local units (:func:`madrep.data.neighbours.local_units`, square-rooted), with the full local unit
(``LOCAL_UNIT_POWER = 1``) and with each edge in the fast step along its own direction (``directional=True``,
:func:`madrep.data.neighbours.directional_lengths`), and scores its shortest paths at the view of every
free-cell centre against cell BFS, as ``madrep eval mad --reference graph`` does, and against the ball's own geodesic
(``madrep.envs.pointmaze.free_space_geodesic``). The nodes are always
landmarks, the (x, y) view's too, so that a row of (x, y) shows what the units do where the view stretches
nothing::

    python benchmarks/bench_graph_units.py --work runs/views --views large-lift-29,medium-lift-29 \\
        --report docs/results/reports/views/graph-units.json

Prints one line per dataset and unit (Pearson / ratio CV) and writes them all to ``--report``.
"""
from __future__ import annotations

import argparse
import inspect
import json
import sys
import time
from pathlib import Path

import numpy as np

from bench_views import ENVS  # the maze names bench_views.py collects
from madrep.atomic import write_report
from madrep.data import load_dataset
import madrep.data.neighbours as neighbours
from madrep.data.neighbours import stitch_graph
from madrep.envs.world import resolve_world
from madrep.errors import BadInput
from madrep.metrics import mad_metrics
from madrep.runs import check_obs_shape

DATASETS = {**ENVS, "ogb-medium": "pointmaze-medium-navigate-v0"}  # name prefix -> environment (results.sh views)
LOCAL = inspect.signature(stitch_graph).parameters["unit_neighbours"].default


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--work", required=True, help="folder of MAZE-VIEW.hdf5 datasets (bench_views.py --work)")
    ap.add_argument("--views", required=True, help="comma-separated MAZE-VIEW names, e.g. large-lift-29, ogb-medium-xy")
    ap.add_argument("--report", required=True, help="JSON report: {MAZE-VIEW: {one_unit: ..., local_units: ..., full_local_units: ..., "
                    "directional: ...}}")
    ap.add_argument("--seed", type=int, default=0, help="train-embedding's --seed (the graph's landmarks and sources)")
    a = ap.parse_args()
    out = json.loads(Path(a.report).read_text()) if Path(a.report).exists() else {}
    for name in a.views.split(","):
        maze = next((m for m in sorted(DATASETS, key=len, reverse=True) if name.startswith(m + "-")), None)
        view = name[len(maze) + 1 :] if maze else ""
        if not view:
            raise BadInput(f"--views: {name!r} is not MAZE-VIEW with MAZE one of {', '.join(DATASETS)}")
        ds = load_dataset(Path(a.work) / f"{name}.hdf5")
        truth = resolve_world(DATASETS[maze], {} if view == "xy" else {"view": view}).truth()
        check_obs_shape(ds.obs_shape, np.shape(truth.observations)[1:], str(ds.source), f"{DATASETS[maze]} seen through {view}")
        row = {"env_id": DATASETS[maze], "view": view, "transitions": int(ds.n_steps), "local_neighbours": LOCAL}
        power = neighbours.LOCAL_UNIT_POWER  # the default, restored after the full unit
        for key, units, p, along in (("one_unit", 0, power, False), ("local_units", LOCAL, power, False),
                                     ("full_local_units", LOCAL, 1.0, False), ("directional", LOCAL, power, True)):
            t0 = time.perf_counter()
            neighbours.LOCAL_UNIT_POWER = p
            g = stitch_graph(ds, np.random.default_rng([a.seed, 0x57]), max_entries=1 << 20, unit_neighbours=units,
                             nodes="landmarks", directional=along)
            d = g.distances_between(truth.observations, truth.observations)
            m, q = mad_metrics(d, truth.distances), mad_metrics(d, truth.geodesic())  # cell BFS; the ball's own geodesic
            row[key] = {"pearson": m["pearson"], "ratio_cv": m["ratio_cv"], "vs_geodesic_pearson": q["pearson"],
                        "vs_geodesic_ratio_cv": q["ratio_cv"], "nodes": g.info["nodes"], "wall_s": time.perf_counter() - t0}
            print(f"{name:22s} {key:12s} Pearson {m['pearson']:.4f}  ratio CV {m['ratio_cv']:.4f}  against the geodesic "
                  f"{q['pearson']:.4f} / {q['ratio_cv']:.4f}", flush=True)
        neighbours.LOCAL_UNIT_POWER = power
        row["local_unit_power"] = power
        out[name] = row
        write_report(a.report, out)


if __name__ == "__main__":
    try:
        main()
    except BadInput as e:  # a missing or mis-shaped dataset, an unknown view: one line, exit 2
        print(f"bench_graph_units: {e}", file=sys.stderr)
        sys.exit(2)
