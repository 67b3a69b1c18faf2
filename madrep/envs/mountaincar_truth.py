"""Minimum-time MAD of MountainCar-v0 by an exact forward search over (position, velocity).

The dynamics are gymnasium's MountainCar-v0 (:func:`mountaincar_step`, vectorised). MAD from s to
g is the least number of steps after which the car is within the goal box of g (half-widths
``tol`` x the range of each coordinate; a continuous state is never hit exactly). States with
position >= 0.5 are terminal (the episode ends: no way out).

:func:`forward_min_time` searches breadth-first from every source with all three actions at every
step, on the true dynamics (``madrep.algorithms.min_time.forward_search``). To keep the search
finite the state space is cut into cells of ``box half-width / refine`` and only the first state
to reach a cell is expanded; every state kept is the end of a real action sequence, so each time
found is achievable (an upper bound on the MAD, tight as the cells shrink). :func:`converged_truth` runs it at two cell sizes and reports the
change between them. It replaces a semi-Lagrangian dynamic programme on a 151/201-point grid whose
numerical diffusion moved the times by 9 % between grids (and whose blending with the unreachable
marker made up times of thousands of steps for 7 % of the pairs); the search moves by about 1 %
between refinements 6 and 12 on the Table 8.1 DDQN dataset.
"""
from __future__ import annotations

import numpy as np

from madrep.algorithms.min_time import forward_search, grid_points

LOW = np.array([-1.2, -0.07])
HIGH = np.array([0.6, 0.07])
GOAL_POSITION = 0.5


def mountaincar_step(pos: np.ndarray, vel: np.ndarray, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """gymnasium MountainCar-v0 ``step`` on arrays: v += (a - 1) 0.001 - 0.0025 cos(3 p), clipped; p += v, clipped;
    at the left wall a negative velocity is zeroed."""
    vel = np.clip(vel + (action - 1) * 0.001 + np.cos(3 * pos) * (-0.0025), -0.07, 0.07)
    pos = np.clip(pos + vel, -1.2, 0.6)
    vel = np.where((pos == -1.2) & (vel < 0), 0.0, vel)
    return pos, vel


def _true_step(x: np.ndarray, a: np.ndarray) -> np.ndarray:
    return np.stack(mountaincar_step(x[:, 0], x[:, 1], a), 1)


def forward_min_time(src: np.ndarray, goals: np.ndarray, refine: float = 8.0, tol: float = 0.02, chunk: int = 100) -> np.ndarray:
    """D[a, b] = least steps from state src[a] into the goal box of goals[b] (inf: unreachable), by the
    search of the module docstring (``madrep.algorithms.min_time.forward_search`` on the true step)
    with cells of (box half-width) / ``refine`` a side, ``chunk`` sources at a time."""
    src = np.asarray(src, np.float64).reshape(-1, 2)
    goals = np.asarray(goals, np.float64).reshape(-1, 2)
    half = tol * (HIGH - LOW)
    cell = half / float(refine)
    shape = np.floor((HIGH - LOW) / cell).astype(np.int64) + 1
    out = np.full((len(src), len(goals)), np.inf)
    for c0 in range(0, len(src), chunk):
        depth, rep = forward_search(src[c0:c0 + chunk], _true_step, 3, LOW, cell, tuple(shape),
                                    expandable=lambda x, c: x[:, 0] < GOAL_POSITION, keep_states=True)
        for g, goal in enumerate(goals):  # the cells that overlap the box, then the states inside it
            lo = np.maximum(np.floor((goal - half - LOW) / cell).astype(np.int64), 0)
            hi = np.minimum(np.floor((goal + half - LOW) / cell).astype(np.int64), shape - 1)
            cells = grid_points([np.arange(lo[0], hi[0] + 1), np.arange(lo[1], hi[1] + 1)]) @ np.array([shape[1], 1])
            dd, r = depth[:, cells], rep[:, cells]
            inside = (dd >= 0) & np.all(np.abs(r - goal) <= half, axis=-1)
            out[c0:c0 + len(dd), g] = np.where(inside, dd, np.inf).min(1)
    return out


def converged_truth(src: np.ndarray, goals: np.ndarray, refine: tuple[float, ...] = (6.0, 9.0), tol: float = 0.02) -> tuple[np.ndarray, dict]:
    """``forward_min_time`` at the finest of ``refine``, with the change from the previous one as a convergence
    check: (truth, {"refine": k, "rel_change": mean |D_k - D_prev| / mean D_k over pairs finite on both, ...})."""
    prev, prev_k, info = None, None, {}
    for k in refine:
        d = forward_min_time(src, goals, refine=k, tol=tol)
        if prev is not None:
            both = np.isfinite(d) & np.isfinite(prev)
            info = {"refine": k, "previous_refine": prev_k,
                    "rel_change": float(np.abs(d[both] - prev[both]).mean() / max(d[both].mean(), 1e-9)) if both.any() else 0.0,
                    "finite_fraction": float(np.isfinite(d).mean()), "finite_agreement": float(np.mean(np.isfinite(d) == np.isfinite(prev)))}
        prev, prev_k = d, k
    return prev, info or {"refine": refine[-1]}
