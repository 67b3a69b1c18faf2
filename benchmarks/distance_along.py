"""How a learned distance grows along a dataset's own trajectories, and what a block of coordinates costs.

    python benchmarks/distance_along.py RUN DATASET [--swap 19:28] [--report R.json]

Pairs (s_t, s_{t+k}) of one episode, k log-uniform in [1, --max-k], binned by k: the mean learned
distance d and the mean of d / k in each bin. A MAD counts actions, so on an actor that moves with
purpose d / k stays near a constant until the actor's detours begin; a distance that flattens while
k grows merges states the actor needed many steps to connect.

``--swap a:b`` also prints the mean distance from a state to the same state with coordinates a..b-1
taken from another random state (OGBench cube-single: 19:28 is the cube's position, orientation and
yaw), beside the mean distance between two random states.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np


def along(run: str, dataset: str, n: int = 4000, max_k: int = 400, swap: tuple[int, int] | None = None, seed: int = 0) -> dict:
    import torch

    from madrep.data import load_dataset
    from madrep.data.samplers import check_pairs
    from madrep.errors import BadInput
    from madrep.load import load_embedding

    torch.set_num_threads(1)
    emb, ds = load_embedding(run), load_dataset(dataset)
    check_pairs(ds)
    obs = np.asarray(ds.observations).reshape(len(ds.observations), -1)
    if swap is not None and not 0 <= swap[0] < swap[1] <= obs.shape[1]:
        raise BadInput(f"--swap {swap[0]}:{swap[1]}: need 0 <= a < b <= {obs.shape[1]}, the coordinates of {dataset}")
    off = np.asarray(ds.obs_offsets)
    rng = np.random.default_rng(seed)
    ep = rng.integers(len(off) - 1, size=n)
    lo, hi = off[ep], off[ep + 1] - 1
    k = np.exp(rng.random(n) * np.log(max_k)).astype(np.int64)
    i = lo + (rng.random(n) * np.maximum(hi - lo - k, 1)).astype(np.int64)
    j = np.minimum(i + k, hi)
    k = j - i
    d = emb.distance(obs[i], obs[j])
    edges = [1, 5, 20, 60, 150, max_k + 1]
    rows = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (k >= a) & (k < b)
        if m.any():
            rows.append({"k_from": a, "k_to": b - 1, "pairs": int(m.sum()), "mean_d": float(d[m].mean()),
                         "mean_d_per_step": float(np.mean(d[m] / k[m]))})
    out = {"run": run, "dataset": dataset, "rows": rows}
    out["table"] = "\n".join(["| steps apart k | pairs | mean learned d | mean d / k |", "|---|---|---|---|"]
                             + [f"| {r['k_from']}–{r['k_to']} | {r['pairs']} | {r['mean_d']:.1f} | {r['mean_d_per_step']:.2f} |" for r in rows])
    if swap is not None:
        a, b = swap
        x, y = rng.integers(len(obs), size=(2, n))
        other = obs[x].copy()
        other[:, a:b] = obs[y, a:b]
        out.update(swap=[a, b], swap_mean=float(emb.distance(obs[x], other).mean()),
                   random_pair_mean=float(emb.distance(obs[x], obs[y]).mean()))
    return out


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run")
    p.add_argument("dataset")
    p.add_argument("--swap", default="", help="a:b, coordinates taken from another state (default: none)")
    p.add_argument("--pairs", type=int, default=4000)
    p.add_argument("--max-k", type=int, default=400)
    p.add_argument("--report", default="")
    a = p.parse_args()
    from madrep.atomic import check_report_path, write_report
    from madrep.errors import BadInput

    try:
        swap = None
        if a.swap:
            try:
                lo, hi = (int(v) for v in a.swap.split(":"))
            except ValueError:
                raise BadInput(f"--swap {a.swap!r}: expected a:b, two integers") from None
            swap = (lo, hi)
        if a.pairs < 1 or a.max_k < 2:
            raise BadInput(f"--pairs {a.pairs} --max-k {a.max_k}: need at least 1 pair and --max-k >= 2")
        if a.report:
            check_report_path(a.report)
        out = along(a.run, a.dataset, a.pairs, a.max_k, swap)
    except (BadInput, OSError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(out["table"])
    if swap:
        print(f"coordinates {swap[0]}:{swap[1]} of another state: mean d {out['swap_mean']:.1f}; two random states: {out['random_pair_mean']:.1f}")
    if a.report:
        write_report(a.report, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
