"""Intra-option Q-learning (Sutton, Precup & Singh 1999, §6 there) for the Skill-SMDP level (thesis §7.2.1).

One primitive transition (s, a, r, s') teaches the primitive value Q(s, a) and the value of every option
whose policy would have taken a in s, whichever column was running: off-policy in the options, so the
values of options the greedy policy no longer runs stay those of their current policies.
"""
from __future__ import annotations

import numpy as np


def intra_option_q_update(q: np.ndarray, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, terminated: np.ndarray,
                          v2: np.ndarray, pi_s: np.ndarray, ends: np.ndarray, n_actions: int, lr: float, gamma: float,
                          primitive: np.ndarray | bool = True, options: bool = True) -> None:
    """Intra-option Q-learning on a batch of transitions (s, a, r, s'), option k in column ``n_actions + k``:

        Q(s, a) ← Q(s, a) + α [r + γ V(s') − Q(s, a)]                      (rows where ``primitive``)
        Q(s, o) ← Q(s, o) + α [r + γ U(s', o) − Q(s, o)]  for every o with π_o(s) = a (when ``options``),
        U(s', o) = (1 − β_o(s')) Q(s', o) + β_o(s') V(s'),  V(s') = max_{b ∈ A ∪ O_{g(s')}} Q(s', b),

    and the bootstrap term γ V(s'), γ U(s', o) is 0 at a terminal s'. ``v2`` (B,) = V(s'); ``pi_s`` (B, K) = π_o(s)
    of the K options; ``ends`` (B, K) = β_o(s') ∈ {0, 1}. Targets are computed before any write; a (state,
    column) pair repeated in the batch takes one of its updates."""
    s, a, s2 = (np.asarray(x, np.int64) for x in (s, a, s2))
    live = 1.0 - np.asarray(terminated, np.float64)
    r, v2 = np.asarray(r, np.float64), np.asarray(v2, np.float64)
    k = pi_s.shape[1] if options else 0
    if k:
        cols = n_actions + np.arange(k)
        u = np.where(ends, v2[:, None], q[s2[:, None], cols[None, :]])
        td = r[:, None] + gamma * live[:, None] * u - q[s[:, None], cols[None, :]]
        rows, ks = np.nonzero(pi_s == a[:, None])
        new_opt = q[s[rows], cols[ks]] + lr * td[rows, ks]
    prim = np.broadcast_to(np.asarray(primitive, bool), s.shape)
    new_prim = q[s, a] + lr * (r + gamma * live * v2 - q[s, a])
    q[s[prim], a[prim]] = new_prim[prim]
    if k:
        q[s[rows], cols[ks]] = new_opt
