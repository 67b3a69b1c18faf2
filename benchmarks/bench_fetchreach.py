"""FetchReach's full 10-D state (gymnasium-robotics, ``madrep/FetchReachGoal-v0``): learned MAD against the gripper distance.

FetchReach has no cell truth. Its gripper moves at a bounded speed in 3-D, so the minimum number of
actions between two states grows with the distance between their gripper positions (the first three
of the ten coordinates); the learned distance is scored against it on random pairs of dataset
observations (Pearson, Spearman). Random-action episodes, ``--objective auto``::

    python benchmarks/bench_fetchreach.py --episodes 100 300 1000 --work runs/fetchreach --report fetchreach.json
    python benchmarks/bench_fetchreach.py --episodes 300 --train-args='--steps 6000' --tag steps-6000 --report fetchreach-300-steps-6000.json
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def madrep(*argv: str, **kwargs) -> None:
    """Run ``madrep ARGV`` in a child process; where it fails (its own one-line error on stderr), exit with its status."""
    done = subprocess.run([sys.executable, "-m", "madrep", *argv], **kwargs)
    if done.returncode != 0:
        sys.exit(done.returncode)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, nargs="+", default=[100, 300, 1000])
    ap.add_argument("--work", default="runs/fetchreach")
    ap.add_argument("--pairs", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--report", default=None)
    ap.add_argument("--train-args", default="", help="extra train-embedding options, e.g. '--steps 6000'")
    ap.add_argument("--tag", default="", help="suffix of the run directories' names (the datasets are shared)")
    a = ap.parse_args()
    from scipy.stats import pearsonr, spearmanr

    from madrep.atomic import check_report_path, write_report
    from madrep.errors import BadInput

    if a.report:
        try:
            check_report_path(a.report)  # before minutes of collecting and training
        except BadInput as e:
            print(f"error: {e}", file=sys.stderr)
            sys.exit(2)

    from madrep.data.readers import load_dataset
    from madrep.load import load_embedding

    work = Path(a.work)
    work.mkdir(parents=True, exist_ok=True)
    out = {}
    for n in a.episodes:
        data, run = work / f"fetchreach-{n}.hdf5", work / (f"fetchreach-{n}" + (f"-{a.tag}" if a.tag else "") + "-emb")
        if not data.exists():
            madrep("collect", "--env", "madrep/FetchReachGoal-v0", "--policy", "random", "--episodes", str(n),
                   "--seed", str(a.seed), "--format", "hdf5", "--out", str(data), "--quiet")
        t0 = time.perf_counter()
        madrep("train-embedding", str(data), "--out", str(run), "--overwrite", "--seed", str(a.seed), "--quiet", *a.train_args.split(),
               stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - t0
        ds, emb = load_dataset(data), load_embedding(run)
        rng = np.random.default_rng(a.seed)
        i, j = rng.integers(len(ds.observations), size=(2, a.pairs))
        pred = emb.distance(ds.observations[i], ds.observations[j])
        grip = np.linalg.norm(ds.observations[i, :3] - ds.observations[j, :3], axis=1)
        row = {"episodes": n, "transitions": int(ds.n_steps), "objective": emb.config.get("objective_resolved"),
               "pearson": float(pearsonr(pred, grip)[0]), "spearman": float(spearmanr(pred, grip)[0]), "train_wall_s": round(wall, 1),
               "steps": int(emb.config["config"]["steps"]), "train_args": a.train_args}
        out[str(n)] = row
        print(f"FetchReach 10-D, {n} episodes ({row['transitions']} steps): {row['objective']}, pearson {row['pearson']:.4f} "
              f"spearman {row['spearman']:.4f}, train {wall:.0f} s", flush=True)
    if a.report:
        write_report(a.report, out)


if __name__ == "__main__":
    main()
