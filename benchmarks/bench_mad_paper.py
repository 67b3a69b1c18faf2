"""The MAD paper's own code (*Learning the Minimum Action Distance*: its ``MadDist`` with its ``dist_mad`` config, one
torch thread) on a madrep dataset, scored like ``madrep eval mad`` at the view of every free-cell centre.

Needs a checkout of the paper's repository (github.com/lorenzosteccanella/MinimumActionDistance) and of ``torchqmet``
(github.com/quasimetric-learning/torch-quasimetric), which it imports; madrep neither ships nor installs them. It trains
in rounds of 250 gradient steps and scores every 1000 and at the end of ``--budget`` seconds of training::

    python benchmarks/bench_mad_paper.py --code MinimumActionDistance --torchqmet torch-quasimetric \\
        --data medium-lift-29.hdf5 --env PointMaze_Medium-v3 --view lift-29 --budget 900 --report mad-paper-medium-lift-29.json
"""
from __future__ import annotations

import argparse
import ast
import json
import re
import sys
import time
from pathlib import Path

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--code", required=True, help="checkout of the paper's repository")
    ap.add_argument("--torchqmet", required=True, help="checkout of torch-quasimetric (its torchqmet package)")
    ap.add_argument("--data", required=True, help="madrep dataset (HDF5 or Minari)")
    ap.add_argument("--env", required=True, help="the world whose cell centres are scored, e.g. PointMaze_Medium-v3")
    ap.add_argument("--view", default=None, help="the view the dataset was collected through (madrep.envs.views)")
    ap.add_argument("--budget", type=float, default=900.0, help="seconds of training")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report", default=None, help="write the scores at every 1000 steps as JSON")
    a = ap.parse_args()
    import torch

    from madrep.atomic import check_report_path, write_report
    from madrep.data.readers import load_dataset
    from madrep.envs.world import resolve_world
    from madrep.errors import BadInput
    from madrep.metrics import mad_metrics, ratio_cv_parts

    def fail(message: str) -> None:
        print(f"error: {message}", file=sys.stderr)
        sys.exit(2)

    for path, inside in ((a.code, "Distances/MadDist.py"), (a.torchqmet, "torchqmet/__init__.py")):
        if not (Path(path) / inside).is_file():
            fail(f"{path}: no {inside} (--code: the paper's repository; --torchqmet: torch-quasimetric)")
    try:  # before minutes of training
        if a.report:
            check_report_path(a.report)
        ds = load_dataset(a.data)
        truth = resolve_world(a.env, {"view": a.view} if a.view else {}).truth()
    except BadInput as e:
        fail(str(e))
    if truth.observations is None:
        fail(f"--env {a.env}: has no cell centres to score at")
    width, truth_width = int(np.prod(ds.observations.shape[1:])), int(np.prod(np.shape(truth.observations)[1:]))
    if width != truth_width:
        seen = f"seen through --view {a.view}" if a.view else "with no --view"
        fail(f"--data {a.data}: observations of {width} numbers, but {a.env} {seen} has {truth_width}")
    sys.path[:0] = [a.code, a.torchqmet]
    from Distances.MadDist import MadDist  # the paper's code

    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    # its config module imports every environment it was run on; only the CONFIG literal is read (device: this CPU)
    src = (Path(a.code) / "Runs" / "configs" / "dist_mad.py").read_text()
    block = re.sub(r'"device":[^\n]*,', '"device": "cpu",', re.search(r"CONFIG = (\{.*?\n\})", src, re.S).group(1))
    config = ast.literal_eval(block)
    obs = torch.as_tensor(np.asarray(ds.observations, np.float32).reshape(len(ds.observations), -1))
    mad = MadDist(dict(config, in_d=obs.shape[1], track=False), None)
    oo = ds.obs_offsets
    for e in range(ds.n_episodes):  # its replay takes a list of {"s", "s_"} steps per trajectory
        mad.add_trajectory([{"s": obs[i], "s_": obs[i + 1]} for i in range(oo[e], oo[e + 1] - 1)])
    c = torch.as_tensor(np.asarray(truth.observations, np.float32).reshape(len(truth.observations), -1))
    n, rows, steps, trained = len(c), [], 0, 0.0
    while trained < a.budget:
        t0 = time.perf_counter()
        mad.train(steps=250)
        trained += time.perf_counter() - t0
        steps += 250
        if steps % 1000 == 0 or trained >= a.budget:
            pred = mad.eval_dist(c.repeat_interleave(n, 0), c.repeat(n, 1)).reshape(n, n).cpu().numpy()
            m = {**mad_metrics(pred, truth.distances), **ratio_cv_parts(pred, truth.distances)}
            geo = truth.geodesic() if hasattr(truth, "geodesic") else None
            if geo is not None:  # point mazes: also against the ball's own geodesic, as eval mad reports
                m.update({f"vs_geodesic_{k}": v for k, v in mad_metrics(pred, geo).items()})
            rows.append({"steps": steps, "train_s": round(trained, 1), **{k: float(m[k]) for k in
                         ("pearson", "spearman", "ratio_cv", "ratio_cv_trend", "ratio_cv_within", "vs_geodesic_pearson",
                          "vs_geodesic_ratio_cv") if k in m}})
            print(json.dumps(rows[-1]), flush=True)
    if a.report:
        write_report(a.report, {"env_id": a.env, "view": a.view, "transitions": int(ds.n_steps), "config": config,
                                "rows": rows, "last": rows[-1]})


if __name__ == "__main__":
    main()
