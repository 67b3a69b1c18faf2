"""Fig. 6.3: error of the learned compression function as the replay memory grows.

For every replay-memory size n and seed: collect n uniform-random trajectories on a grid world
(``grid_random_walks``, all episodes stepped together), train f_psi with loss 6.1, and measure g(s)
on every state of the world against its rooms: the misassigned fraction after the best
one-to-one matching of regions to rooms (doorway cells, which belong to either room they join,
excluded), and 1 - ARI over all states.
"""
from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from madrep.algorithms.partition import CompressionPartition
from madrep.atomic import write_json
from madrep.envs.regions import doorway_states, reference_regions, world_graph
from madrep.errors import BadInput
from madrep.eval.partition import partition_properties
from madrep.eval.plots import save_png
from madrep.load import load_compression
from madrep.tables import format_table

from . import EPISODE_STEPS
from madrep.train.compression import CompressionConfig, train_compression


def compression_curve(
    env_id: str,
    sizes: Sequence[int],
    seeds: int,
    out: str | os.PathLike,
    config: CompressionConfig | None = None,
    *,
    env_kwargs: dict[str, Any] | None = None,
    episode_steps: int = EPISODE_STEPS,
    progress: bool = False,
) -> dict[str, Any]:
    """Train one compression function per (size, seed); write ``curve.json``, ``curve.png`` and the runs under ``out``."""
    from tqdm import tqdm

    from madrep.envs.grid_walks import grid_random_walks

    cfg = config or CompressionConfig()
    sizes = [int(n) for n in sizes]
    if not sizes or min(sizes) < 1:
        raise BadInput(f"--sizes must be positive trajectory counts, got {sizes}")
    if seeds < 1:
        raise BadInput(f"--seeds must be >= 1, got {seeds}")
    env, graph = world_graph(env_id, **(env_kwargs or {}))
    ref = reference_regions(env, graph)
    if ref is None:
        raise BadInput(f"--env {env_id}: the world has no known rooms to measure the error against")
    doors = doorway_states(env, graph) if env.grid_spec.regions == "rooms" else None
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    jobs = [(n, s) for n in sizes for s in range(seeds)]
    for n, s in tqdm(jobs, desc="compression-curve", disable=not progress, leave=False):
        data = grid_random_walks(env, n, seed=1000 * s + n, max_steps=episode_steps)
        data.metadata.update({"env_id": env_id, "env_kwargs": dict(env_kwargs or {})})
        run = out / "runs" / f"n{n}_seed{s}"
        train_compression(data, run, replace(cfg, seed=cfg.seed + s), overwrite=True)
        labels = CompressionPartition(load_compression(run, cfg.device)).assign(graph.observations)
        p = partition_properties(graph, labels, ref, doors)
        p.pop("_detail")
        err = p.get("matched_error_rooms", p["matched_error"])
        rows.append({"n_trajectories": n, "seed": s, "error": err, "one_minus_ari": 1.0 - p["ari"], "ari": p["ari"],
                     "n_regions": p["n_regions"], "all_strongly_connected": p["all_strongly_connected"]})
    curve = []
    for n in sizes:
        e = np.array([r["error"] for r in rows if r["n_trajectories"] == n])
        a = np.array([r["one_minus_ari"] for r in rows if r["n_trajectories"] == n])
        curve.append({"n_trajectories": n, "mean_error": float(e.mean()), "std_error": float(e.std()),
                      "max_error": float(e.max()), "mean_one_minus_ari": float(a.mean())})
    result = {"env_id": env_id, "n_regions": cfg.n_regions, "seeds": seeds, "episode_steps": episode_steps,
              "error": "misassigned fraction after matching regions to rooms (doorways excluded)",
              "curve": curve, "runs": rows}
    write_json(out / "curve.json", result)
    plot_curve(curve, out / "curve.png", title=f"{env_id}, |Z| = {cfg.n_regions}")
    return result


def plot_curve(curve: list[dict[str, Any]], path: str | os.PathLike, title: str = "") -> Path:
    """Mean error ± std against the number of trajectories in the replay memory (Fig. 6.3)."""
    from madrep.eval.plots import pyplot

    plt = pyplot()

    n = [c["n_trajectories"] for c in curve]
    m = np.array([c["mean_error"] for c in curve])
    s = np.array([c["std_error"] for c in curve])
    fig, ax = plt.subplots(figsize=(5, 3.4))
    ax.plot(n, m, "o-", label="misassigned fraction")
    ax.fill_between(n, np.clip(m - s, 0, None), m + s, alpha=0.25)
    ax.plot(n, [c["mean_one_minus_ari"] for c in curve], "s--", label="1 - ARI")
    ax.set_xscale("log")
    ax.set_xlabel("trajectories in the replay memory")
    ax.set_ylabel("error")
    ax.set_ylim(bottom=0)
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = save_png(fig, path)
    return path


def format_curve(result: dict[str, Any]) -> str:
    """Aligned table of the curve."""
    rows = [(c["n_trajectories"], *(f"{c[k]:.4f}" for k in ("mean_error", "std_error", "max_error", "mean_one_minus_ari"))) for c in result["curve"]]
    return format_table(rows, ("trajectories", "mean_error", "std_error", "max_error", "1-ARI"), align="rrrrr", rule=False)
