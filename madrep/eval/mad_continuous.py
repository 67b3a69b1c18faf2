"""``madrep eval mad`` on continuous worlds: ground truths, the Euclidean floor and the graph reference.

Ground truths (:meth:`madrep.envs.world.World.truth`):

- point mazes (gymnasium-robotics ``PointMaze_Medium-v3`` / ``PointMaze_Large-v3`` / ``PointMaze_UMaze-v3``,
  or any ``--env-kwargs '{"maze_map": [[1, 1, ...], ...]}'``; madrep's own layouts by name with
  ``'{"maze": "dead-ends"}'``): cell-level BFS distance between the cells of two (x, y) observations
  (``madrep.envs.pointmaze``);
- ``madrep/ContinuousOneWayMaze-v0``: the exact, asymmetric cell-level MAD of its grid layout;
- ``madrep/ContinuousDoorRing-v0``, ``madrep/ContinuousDoorSerpentine-v0`` (thin one-way doors): the exact directed
  MAD of the noise-free dynamics, in steps, by breadth-first search over their lattice of 1/3-cell moves;
- ``MountainCar-v0``: minimum-time MAD by an exact forward search on the true dynamics at two cell
  sizes (1/6 and 1/9 of the goal box by default), whose relative change is reported as the
  convergence check (``madrep.envs.mountaincar_truth``).

Protocols (``at``): ``centres``, every ordered pair of free-cell centres (Steccanella et al. 2025;
point mazes and the one-way world), or ``dataset``, a grid of ``grid_sources`` x ``grid_goals`` observations of
``--dataset`` (the only protocol for MountainCar, whose states have no cells).

``mse`` and the absolute errors are in truth units after dividing the prediction by one fitted scale,
``pred_per_truth_unit`` (median of prediction / truth: env steps per cell on the point mazes), since the
truth and the embedding count different units; Pearson, Spearman and ratio CV need no scale.

On one-way worlds (an asymmetric truth, ``at centres``) also ``antisymmetric_pearson``, the Pearson of
d(a, b) - d(b, a) against the truth's (about 0 for any symmetric distance), and ``symmetric_*``, the
figures of the best symmetric distance, (d + d^T) / 2 of the truth itself (``madrep.metrics.best_symmetric``):
what a distance that ignores direction reaches at best.

Rows beside the learned embedding: ``euclidean_*``, the Euclidean distance between observations
scaled by the dataset's per-coordinate step (the floor: what ignoring walls and dynamics gives),
and ``reference_*``, the stitching graph's own shortest paths read directly with no network
(``madrep.data.neighbours.stitch_graph`` on ``--dataset`` with the run's stitch options).

Point mazes at the cell centres also score the ball's own geometry: ``geodesic_*`` is the length of the
ball's shortest collision-free path (:func:`madrep.envs.pointmaze.free_space_geodesic`, the MAD of a point
with one top speed in every direction) against cell BFS, and ``vs_geodesic_*`` the learned distance against
that geodesic instead of cell BFS. Cell BFS counts a corner as two cells where the ball cuts it, so the
geodesic itself is far from BFS (ratio CV 0.125 on PointMaze_Medium, 0.104 on PointMaze_Large).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.config import check_config
from madrep.envs.truth import MountainCarTruth
from madrep.envs.world import World
from madrep.errors import BadInput
from madrep.eval.mad_config import MadEvalConfig
from madrep.stitch_defaults import STITCH_COST, STITCH_RADIUS, STITCH_VOXEL
from madrep.metrics import antisymmetric_pearson, asymmetry, best_symmetric, mad_metrics, ratio_cv_parts


def stitch_reference(dataset: Any, run_config: dict[str, Any], seed: int) -> Any:
    """The stitching graph of ``dataset`` with the run's stitch options (defaults where the run has none)."""
    from madrep.data.neighbours import stitch_graph

    c = run_config.get("config", run_config)
    return stitch_graph(dataset, np.random.default_rng(seed), voxel=float(c.get("stitch_voxel", STITCH_VOXEL)),
                        stitch=float(c.get("stitch_radius", STITCH_RADIUS)), cost=str(c.get("stitch_cost", STITCH_COST)),
                        max_nodes=int(c.get("stitch_max_nodes", 400_000)), max_entries=1 << 20,
                        unit_neighbours=int(c.get("stitch_unit_neighbours", 0)),  # runs that record none had one unit
                        directional=bool(c.get("stitch_directional", False)))  # runs that record none measured none


def _dataset_grid(dataset: Any, n_src: int, n_dst: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    obs = dataset.observations.reshape(len(dataset.observations), -1)
    return (obs[rng.choice(len(obs), min(n_src, len(obs)), replace=False)],
            obs[rng.choice(len(obs), min(n_dst, len(obs)), replace=False)])  # at most every observation


def _scores(prefix: str, pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """``PREFIX_pearson``, ``PREFIX_spearman`` and ``PREFIX_ratio_cv`` of ``pred`` against ``true`` (:func:`mad_metrics`)."""
    return {f"{prefix}_{k}": v for k, v in mad_metrics(pred, true).items() if k in ("pearson", "spearman", "ratio_cv")}


def evaluate_continuous(emb: Any, world: World, config: Any = None, *, dataset: Any | None = None) -> dict[str, Any]:
    """Learned / Euclidean / reference metrics of ``emb`` against a continuous world's truth (flat dict).

    ``config`` is a :class:`madrep.eval.mad_config.MadEvalConfig` (its ``at``, ``reference``, ``seed`` and grid sizes)."""
    cfg = config or MadEvalConfig()
    check_config(cfg)
    at, reference, seed = cfg.at, cfg.reference, cfg.seed
    n_src, n_dst = cfg.grid_sources, cfg.grid_goals
    env_id = world.env_id
    truth = world.truth()
    if at == "auto":
        at = "dataset" if truth.observations is None else "centres"
    if at == "centres" and truth.observations is None:
        raise BadInput(f"--at centres: {env_id} has no cells; use --at dataset with --dataset")
    if (at == "dataset" or reference == "graph") and dataset is None:
        raise BadInput(f"--dataset: needed for {'--at dataset' if at == 'dataset' else '--reference graph'} on {env_id}")
    if at == "centres":
        src = dst = np.asarray(truth.observations, np.float32)
        true = truth.distances
    else:
        src, dst = _dataset_grid(dataset, n_src, n_dst, seed)
        true = truth.matrix(src, dst) if isinstance(truth, MountainCarTruth) else truth.mad(src[:, None], dst[None])
    out: dict[str, Any] = {"env_id": env_id, "protocol": at, "n_src": int(len(src)), "n_dst": int(len(dst))}
    if isinstance(truth, MountainCarTruth):
        out.update({f"truth_{k}": v for k, v in truth.info.items()})
    pred = emb.distance(src[:, None], dst[None])
    out.update(mad_metrics(pred, true))
    # The truth counts cells (or seconds of the DP), the embedding env steps: the absolute errors are
    # reported after dividing the prediction by one fitted scale, the median of pred / true.
    ok = np.isfinite(true) & (true > 0) & np.isfinite(pred)
    k = float(np.median(pred[ok] / true[ok])) if ok.any() else float("nan")
    if np.isfinite(k) and k > 0:
        out.update({key: v for key, v in mad_metrics(pred / k, true).items() if key in ("mse", "mean_abs_error", "max_abs_error")})
    out["pred_per_truth_unit"] = k
    square = at == "centres"
    finite = np.isfinite(true)
    if square:
        out.update(ratio_cv_parts(pred, true))  # cell counts: how much of the ratio CV is a drift with the distance
        out["asymmetry_pred"] = asymmetry(pred, finite)
        out["asymmetry_true"] = asymmetry(true, finite)
        if out["asymmetry_true"] > 0:  # one-way worlds: the one-way part kept, and the best a symmetric distance does
            out["antisymmetric_pearson"] = antisymmetric_pearson(pred, true)
            both = np.where(finite & finite.T, true, np.inf)
            out.update(_scores("symmetric", best_symmetric(both), true))
    geo = truth.geodesic() if square and hasattr(truth, "geodesic") else None  # point mazes where the ball fits a cell
    if geo is not None:  # the ball's geometry beside cell BFS
        out.update(_scores("geodesic", geo, true))
        out.update({f"geodesic_{k}": v for k, v in ratio_cv_parts(geo, true).items()})
        out.update(_scores("vs_geodesic", pred, geo))
    if dataset is not None:
        from madrep.data.neighbours import step_scale

        scale = step_scale(dataset)
    else:
        scale = np.ones(int(np.prod(src.shape[1:])))
    from scipy.spatial.distance import cdist

    eu = cdist(src.reshape(len(src), -1) / scale, dst.reshape(len(dst), -1) / scale)  # frames too: no (S, S, *obs) array
    out.update(_scores("euclidean", eu, true))
    if reference == "graph":
        g = stitch_reference(dataset, emb.config, seed)
        ref = g.distances_between(src, dst)
        out.update(_scores("reference", ref, true))
        out["reference_unreachable_fraction"] = float(np.mean(~np.isfinite(ref[finite & (true > 0)])))
        if square:
            out["asymmetry_reference"] = asymmetry(np.where(np.isfinite(ref), ref, np.nan), finite & np.isfinite(ref))
            if "antisymmetric_pearson" in out:
                out["antisymmetric_pearson_reference"] = antisymmetric_pearson(ref, true)
    return out


def comparison_header(metrics: dict[str, Any]) -> tuple[str, ...]:
    """Columns of :func:`comparison_rows`: a best-symmetric column on one-way worlds; on point mazes the ball's
    geodesic, and the learned distance scored against that geodesic instead of cell BFS."""
    geo = "geodesic_pearson" in metrics
    return ("metric", "euclidean", *(("best symmetric",) if "symmetric_pearson" in metrics else ()), *(("geodesic",) if geo else ()),
            "reference", "learned", *(("learned vs geodesic",) if geo else ()))


def comparison_rows(metrics: dict[str, Any]) -> list[tuple[str, ...]]:
    """(metric, euclidean, [best symmetric,] [geodesic,] reference, learned[, learned vs geodesic]) rows for pearson /
    spearman / ratio CV."""
    def f(k: str) -> str:
        v = metrics.get(k)
        return "-" if v is None else f"{v:.4f}"
    sym, geo = "symmetric_pearson" in metrics, "geodesic_pearson" in metrics
    return [(m, f(f"euclidean_{m}"), *((f(f"symmetric_{m}"),) if sym else ()), *((f(f"geodesic_{m}"),) if geo else ()),
             f(f"reference_{m}"), f(m), *((f(f"vs_geodesic_{m}"),) if geo else ()))
            for m in ("pearson", "spearman", "ratio_cv")]
