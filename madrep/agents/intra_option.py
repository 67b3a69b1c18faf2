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


class IntraOptionLearning:
    """The intra-option updates and the replay of :class:`madrep.agents.skill_smdp.SkillSMDP` (its tables: ``q``,
    ``pi``, ``region_of``, ``opt_src`` / ``opt_dst``, ``cent_code``, the stored transitions ``b_*``)."""

    def _values(self, codes: np.ndarray) -> np.ndarray:
        """V(s) = max_{b ∈ A ∪ O_{g(s)}} Q(s, b) of a batch of state ids."""
        na, k = self.n_actions, len(self.opt_src)
        mask = np.zeros((len(self.centroids), na + k), bool)
        mask[:, :na] = True
        mask[np.asarray(self.opt_src, np.int64), na + np.arange(k)] = True
        return np.where(mask[self.region_of[codes]], self.q[codes, : na + k], -np.inf).max(1)

    def _intra(self, s: np.ndarray, a: np.ndarray, r: np.ndarray, s2: np.ndarray, term: np.ndarray, v2: np.ndarray,
               primitive: np.ndarray | bool, options: bool) -> None:
        """Intra-option Q-learning on transitions (s, a, r, s') with the options' current policies and terminations."""
        dst = np.asarray(self.opt_dst, np.int64)
        if self.cfg.option_goal == "centroid":
            ends = s2[:, None] == np.asarray(self.cent_code, np.int64)[dst][None, :]
        else:
            ends = self.region_of[s2][:, None] == dst[None, :]
        intra_option_q_update(self.q, s, a, r, s2, term, v2, self.pi[s[:, None], dst[None, :]], ends, self.n_actions,
                              self.cfg.q_lr, self.cfg.q_gamma, primitive, options)

    def replay_q(self, batches: int) -> None:
        """``batches`` minibatches (``option_batch``) of stored transitions through the one-step Q-learning update of
        their primitive action and, with ``intra_option`` all, the intra-option update of every consistent option."""
        if self.b_size == 0 or not self.centroids:
            return
        for _ in range(batches):
            i = self.rng.integers(self.b_size, size=self.cfg.option_batch)
            s, s2, term = self.b_code[i], self.b_next[i], self.b_term[i]
            v2 = np.where(term, 0.0, self._values(s2))
            self._intra(s, self.b_act[i], self.b_rew[i], s2, term, v2, True, self.cfg.intra_option == "all")
