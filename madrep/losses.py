"""The losses of MAD embedding objectives, one function per equation (classes in ``objectives.py``).

Notation: d = d(phi(s_i), phi(s_j)) the predicted distance, d_TD = j - i the trajectory
distance of a pair on one trajectory (eq. 7.4), an upper bound on d_MAD (eq. 7.5).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F


def loss_thesis_ch8(d: torch.Tensor, d_td: torch.Tensor, weight: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Eqs. 8.2 + 8.3: E[(d - d_TD)^2 / d_TD^2] + E[max(0, d - d_TD)^2 / d_TD^2] over all sampled pairs.

    ``weight`` are PER importance weights (§8.2.2). Returns (loss, per-pair violation
    max(0, d - d_TD) / d_TD, the PER priority).
    """
    inv2 = 1.0 / d_td.square()
    per_pair = inv2 * (d - d_td).square() + inv2 * F.relu(d - d_td).square()
    w = torch.ones_like(d) if weight is None else weight
    return (w * per_pair).mean(), (F.relu(d - d_td) / d_td).detach()


def loss_thesis_ch7(d: torch.Tensor, d_td: torch.Tensor, d_step: torch.Tensor, gamma: float) -> torch.Tensor:
    """Eq. 7.9 (with the Lp norm) / eq. 7.11 (with the Wide Norm): E[gamma^d_TD (d - d_TD)^2] + C.

    C is the one-step penalty of eq. 7.10 / 7.12, E[max(0, d(s, s') - 1)^2] over transitions.
    """
    return (gamma**d_td * (d - d_td).square()).mean() + penalty_one_step(d_step)


def penalty_one_step(d_step: torch.Tensor) -> torch.Tensor:
    """Eqs. 7.10 / 7.12: C = E[max(0, d(phi(s), phi(s')) - d_TD(s, s'))^2] with d_TD = 1 on transitions."""
    return F.relu(d_step - 1.0).square().mean()


def loss_graph(d: torch.Tensor, d_graph: torch.Tensor, d_far: float, power: float = 1.0) -> torch.Tensor:
    """Regression to shortest observed paths on the dataset's transition graph.

    By eqs. 7.3 and 7.5 the shortest path over observed transitions between two observations is
    an upper bound on d_MAD, exact when the data cover a shortest path. Finite targets t are
    fitted with the squared error scaled by t^-power, (d - t)^2 / t (power 1, pairs at distance 1 matter as much to the
    ratio of prediction to truth as far ones); pairs with no observed path are pushed above
    ``d_far`` with max(0, d_far - d)^2 / d_far.
    """
    finite = torch.isfinite(d_graph)
    t = torch.where(finite, d_graph, torch.zeros_like(d_graph))
    pos = finite & (t > 0)
    fit = torch.where(pos, (d - t).square() / t.clamp_min(1.0) ** power, torch.where(finite, d.square(), torch.zeros_like(d)))
    far = torch.where(finite, torch.zeros_like(d), F.relu(d_far - d).square() / d_far)
    return (fit + far).mean()


def qrl_objective(d_rand: torch.Tensor, d_step: torch.Tensor, lagrange: torch.Tensor, eps: float, offset: float, beta: float,
                  d_tie: torch.Tensor | None = None, tie_bound: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Quasimetric RL (Wang et al. 2023): max E[phi(d(s, g))] s.t. E[relu(d(s, s') - 1)^2] <= eps^2.

    Optional local tie: d(x, x + delta) <= tie_bound = ||delta / step||_1 for small input
    perturbations delta (step: typical per-coordinate displacement of one transition), so that
    observations of one state that never share a trajectory (jitter, noise) are not pushed apart.

    phi(x) = -softplus(offset - x; beta) saturates distances beyond ``offset``. With a quasimetric
    head the largest distance consistent with d(s, s') <= 1 on every transition is the shortest
    path distance (triangle inequality), i.e. d_MAD on the covered states. The constraint is
    enforced with a Lagrange multiplier lambda >= 0 trained by dual ascent.

    Returns (loss for the network, loss for the multiplier, constraint value).
    """
    spread = F.softplus(offset - d_rand, beta=beta).mean()
    viol = F.relu(d_step - 1.0).square().mean()
    if d_tie is not None:
        viol = viol + F.relu(d_tie - tie_bound).square().mean()
    lam = F.softplus(lagrange)
    loss = spread + lam.detach() * viol
    lam_loss = -lam * (viol.detach() - eps**2)
    return loss, lam_loss, viol.detach()
