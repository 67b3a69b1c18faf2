"""Minimum-time MAD of MountainCar-v0 by a fine-grid dynamic programme over (position, velocity).

The dynamics are gymnasium's MountainCar-v0 (:func:`mountaincar_step`, vectorised). MAD from s to
g is the least number of steps after which the car is within the goal box of g (half-widths
``tol`` x the range of each coordinate; a continuous state is never hit exactly). For a set of goals it is
computed by semi-Lagrangian value iteration on an N_p x N_v grid (:func:`min_time_to_goals`):

    T(s, g) = 0 for s in the box of g,   T(s, g) = 1 + min_a T(f(s, a), g) otherwise,

with T at the off-grid point f(s, a) read by bilinear interpolation (each action's interpolation
is one sparse matrix, so an iteration is three sparse-dense products). States with position >= 0.5
are terminal (the episode ends: no way out). Values >= ``unreachable`` are reported as inf. The
grid is refined until the truth stops changing (:func:`converged_truth`).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix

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


def _interp_matrix(p: np.ndarray, v: np.ndarray, gp: np.ndarray, gv: np.ndarray) -> csr_matrix:
    """Sparse (len(p), Np * Nv) bilinear interpolation weights of the points (p, v) on the grid gp x gv."""
    np_, nv = len(gp), len(gv)
    fp = np.clip((p - gp[0]) / (gp[1] - gp[0]), 0, np_ - 1 - 1e-9)
    fv = np.clip((v - gv[0]) / (gv[1] - gv[0]), 0, nv - 1 - 1e-9)
    ip, iv = np.floor(fp).astype(np.int64), np.floor(fv).astype(np.int64)
    wp, wv = fp - ip, fv - iv
    rows = np.repeat(np.arange(len(p)), 4)
    cols = np.stack([ip * nv + iv, (ip + 1) * nv + iv, ip * nv + iv + 1, (ip + 1) * nv + iv + 1], 1).ravel()
    w = np.stack([(1 - wp) * (1 - wv), wp * (1 - wv), (1 - wp) * wv, wp * wv], 1).ravel()
    return csr_matrix((w, (rows, cols)), shape=(len(p), np_ * nv))


def min_time_to_goals(goals: np.ndarray, n: int = 201, tol: float = 0.02, max_iter: int = 1000, unreachable: float = 1e4) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """T[s, g] on an n x n grid for goal states ``goals`` (G, 2): the value iteration of the module docstring.

    Returns (grid positions, grid velocities, T of shape (n * n, G) float64, inf where unreachable).
    """
    gp, gv = np.linspace(LOW[0], HIGH[0], n), np.linspace(LOW[1], HIGH[1], n)
    P, V = np.meshgrid(gp, gv, indexing="ij")
    p, v = P.ravel(), V.ravel()
    mats = [_interp_matrix(*mountaincar_step(p, v, np.full_like(p, a)), gp, gv) for a in range(3)]
    goals = np.asarray(goals, np.float64).reshape(-1, 2)
    half = tol * (HIGH - LOW)
    in_goal = (np.abs(p[:, None] - goals[None, :, 0]) <= half[0]) & (np.abs(v[:, None] - goals[None, :, 1]) <= half[1])
    terminal = (p >= GOAL_POSITION)[:, None] & ~in_goal
    T = np.where(in_goal, 0.0, unreachable)
    for _ in range(max_iter):
        nxt = np.minimum(np.minimum(mats[0] @ T, mats[1] @ T), mats[2] @ T) + 1.0
        new = np.where(in_goal, 0.0, np.where(terminal, unreachable, np.minimum(nxt, unreachable)))
        if np.array_equal(new, T):
            break
        T = new
    return gp, gv, np.where(T >= unreachable * 0.5, np.inf, T)


def min_time_mad(src: np.ndarray, goals: np.ndarray, n: int = 201, tol: float = 0.02) -> np.ndarray:
    """Matrix D[a, b] = minimum steps from state src[a] into the goal box of goals[b] (inf: unreachable)."""
    gp, gv, T = min_time_to_goals(goals, n=n, tol=tol)
    src = np.asarray(src, np.float64).reshape(-1, 2)
    W = _interp_matrix(src[:, 0], src[:, 1], gp, gv)
    finite = np.isfinite(T)
    val = W @ np.where(finite, T, 0.0)
    bad = (W @ (~finite).astype(np.float64)) > 1e-9  # any corner unreachable
    return np.where(bad, np.inf, val)


def converged_truth(src: np.ndarray, goals: np.ndarray, grids: tuple[int, ...] = (151, 301), tol: float = 0.02) -> tuple[np.ndarray, dict]:
    """``min_time_mad`` on the finest of ``grids``, with the change from the previous grid as a convergence check:
    (truth, {"grid": n, "rel_change": mean |D_n - D_prev| / mean D_n over pairs finite on both, "finite_change": ...})."""
    prev, prev_n, info = None, None, {}
    for n in grids:
        d = min_time_mad(src, goals, n=n, tol=tol)
        if prev is not None:
            both = np.isfinite(d) & np.isfinite(prev)
            info = {"grid": n, "previous_grid": prev_n, "rel_change": float(np.abs(d[both] - prev[both]).mean() / max(d[both].mean(), 1e-9)),
                    "finite_fraction": float(np.isfinite(d).mean()), "finite_agreement": float(np.mean(np.isfinite(d) == np.isfinite(prev)))}
        prev, prev_n = d, n
    return prev, info or {"grid": grids[-1]}
