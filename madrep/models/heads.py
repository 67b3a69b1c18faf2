"""Distance heads d(z_s, z_g) on embeddings: norms, Wide Norms, the max-mean and interval quasimetrics.

Every head satisfies d(z, z) = 0 and, except ``iqe-mono``, the triangle inequality
d(x, z) <= d(x, y) + d(y, z) by construction, so a learned embedding only has to get the *values*
right (thesis §7.1.2-7.1.3).
``forward(zs, zg)`` is the *directed* estimate of the MAD from s to g.
"""
from __future__ import annotations

from typing import Callable

import torch
import torch.nn.functional as F
from torch import nn


def maxmean(x: torch.Tensor, alpha: float, dim: int = -1) -> torch.Tensor:
    """maxmean(x_1..x_n) = alpha * max_i x_i + (1 - alpha) * mean_i x_i (thesis §7.1.3)."""
    return alpha * x.amax(dim=dim) + ((1.0 - alpha) / x.shape[dim]) * x.sum(dim=dim)


class LpHead(nn.Module):
    """Symmetric d(x, y) = ||y - x||_p (eqs. 7.8, 8.1); learns min(d_MAD(s, s'), d_MAD(s', s)) (eq. 7.7)."""

    symmetric = True

    def __init__(self, dim: int, p: float = 1.0) -> None:
        super().__init__()
        self.dim, self.p = dim, float(p)

    def forward(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        diff = zg - zs
        if self.p == 1.0:
            return diff.abs_().sum(-1)  # in place on the fresh difference (autograd-safe; the planner's hot path)
        if self.p == 2.0:  # smooth at 0 so gradients stay finite for d(s, s)
            return (diff.square().sum(-1) + 1e-12).sqrt() - 1e-6
        return diff.abs().pow(self.p).sum(-1).pow(1.0 / self.p)


class WideNormHead(nn.Module):
    """Wide Norm (Pitis et al. 2020; thesis §7.1.3), reduced over components with max-mean.

    symmetric:   ||h||_WN = maxmean_i ||W_i h||_2
    asymmetric:  ||h||_WN = maxmean_i ||W_i relu(h :: -h)||_2   with W_i >= 0 (eqs. 7.11, 7.12)

    where h = z_g - z_s. Non-negative W_i keeps the asymmetric form subadditive (a semi-norm), so
    d(x, z) <= d(x, y) + d(y, z) holds.
    """

    def __init__(self, dim: int, components: int = 16, component_dim: int = 16, asymmetric: bool = True, alpha: float = 0.5) -> None:
        super().__init__()
        self.dim, self.asymmetric, self.alpha = dim, asymmetric, float(alpha)
        self.symmetric = not asymmetric
        n_in = 2 * dim if asymmetric else dim
        self.W = nn.Parameter(torch.randn(components, component_dim, n_in) / n_in**0.5)

    def weights(self) -> torch.Tensor:
        return F.softplus(self.W) * 0.1 if self.asymmetric else self.W

    def forward(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        h = zg - zs
        if self.asymmetric:
            h = F.relu(torch.cat([h, -h], dim=-1))
        wh = torch.einsum("kmn,...n->...km", self.weights(), h)
        norms = (wh.square().sum(-1) + 1e-12).sqrt() - 1e-6
        return maxmean(norms, self.alpha)


class MaxMeanHead(nn.Module):
    """Max-mean quasimetric d(x, y) = alpha * max_k relu(y_k - x_k) + (1 - alpha) * mean_k relu(y_k - x_k).

    The cheap asymmetric distance of Steccanella et al. (2025). With ``groups`` > 1 the embedding is
    split into groups, the max-mean is taken inside each and the groups are summed (a sum of
    quasimetrics is a quasimetric), which spreads the work across more coordinates.
    """

    symmetric = False

    def __init__(self, dim: int, alpha: float = 0.5, groups: int = 1) -> None:
        super().__init__()
        if dim % groups:
            raise ValueError(f"dim {dim} is not divisible by groups {groups}")
        self.dim, self.alpha, self.groups = dim, float(alpha), int(groups)

    def forward(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        r = (zg - zs).clamp_min_(0.0)  # relu in place on the fresh difference (autograd-safe; the planner's hot path)
        r = r.reshape(*r.shape[:-1], self.groups, self.dim // self.groups)
        return maxmean(r, self.alpha).sum(-1)


def interval_union_length(x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """Length of the union of the intervals [x_j, y_j] (empty where y_j <= x_j) over the last dimension.

    The 2m end points are sorted; a start adds one to a coverage count, an end takes one away, and
    every gap between neighbouring points that the count covers is summed. Piecewise linear in x and
    y, so gradients flow through the gathered end points."""
    valid = (x < y).to(x.dtype)
    p, order = torch.cat([x, y], -1).sort(-1)
    cover = torch.cat([valid, -valid], -1).gather(-1, order).cumsum(-1)[..., :-1]
    return ((p[..., 1:] - p[..., :-1]) * (cover > 0.5)).sum(-1)


class IQEHead(nn.Module):
    """Interval quasimetric embedding (Wang & Isola 2022; QRL's head): the embedding is split into k
    components of m coordinates; component i measures the length of the union of the intervals
    [x_ij, max(x_ij, y_ij)], and d(x, y) = maxmean_i of those lengths.

    Each component is a quasimetric (a union length is subadditive and zero on x = y), so d keeps the
    triangle inequality; unlike the per-coordinate relu of max-mean, one component can express
    distances that add up along different coordinates, which fits sharply asymmetric MADs better
    (MountainCar: ``docs/results/continuous.md``).
    """

    symmetric = False

    def __init__(self, dim: int, components: int, alpha: float = 0.5) -> None:
        super().__init__()
        if components < 1 or dim % components:
            raise ValueError(f"dim {dim} is not divisible into {components} IQE components")
        self.dim, self.k, self.alpha = dim, int(components), float(alpha)

    def forward(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        x, y = torch.broadcast_tensors(zs, zg)
        shape = (*x.shape[:-1], self.k, self.dim // self.k)
        return maxmean(interval_union_length(x.reshape(shape), y.reshape(shape)), self.alpha)


class MonotoneIQEHead(nn.Module):
    """IQE followed by a learned increasing map h: d(x, y) = u h(IQE(x, y) / u), h(0) = 0.

    h is piecewise linear with knots every ``width`` units of the training scale and slopes
    softplus(φ_k) > 0 (identity at the start), u the output unit (1 while training; ``rescale(k)``
    sets it with the encoder, so distances come out in steps). d keeps d(x, x) = 0, d >= 0 and the
    ranking of the IQE distances, but not the triangle inequality where h is convex: it is for MADs
    that are not quasimetrics, such as MountainCar's time to enter a goal box, where a quasimetric
    pulls long times down through shortcut intermediate states (``docs/results/continuous.md``).
    The knots (0, 8, ..., 96, then one open slope) cover the [0, 100] scale the min-time and
    stitching objectives train at.
    """

    symmetric = False
    KNOTS, WIDTH = 12, 8.0

    def __init__(self, dim: int, components: int, alpha: float = 0.5) -> None:
        super().__init__()
        self.iqe = IQEHead(dim, components, alpha)
        self.register_buffer("knots", torch.arange(self.KNOTS + 1, dtype=torch.float32) * self.WIDTH)
        self.register_buffer("unit", torch.ones(()))
        self.phi = nn.Parameter(torch.full((self.KNOTS + 1,), float(torch.log(torch.expm1(torch.ones(()))))))

    def forward(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        seg = (self.iqe(zs, zg)[..., None] / self.unit - self.knots).clamp_min(0.0)
        seg = torch.cat([seg[..., :-1].clamp_max(self.WIDTH), seg[..., -1:]], -1)
        return self.unit * (F.softplus(self.phi) * seg).sum(-1)

    def rescale(self, k: float) -> None:
        """The encoder's output was multiplied by ``k``: keep d = k h(IQE / k) in the new units."""
        self.unit.mul_(k)


def iqe_components(dim: int, groups: int) -> int:
    """IQE components: ``groups`` when it divides ``dim``, else components of 16 coordinates (QRL's size)."""
    if groups > 1 and dim % groups == 0:
        return groups
    return max(1, dim // 16) if dim % 16 == 0 else 1


# name -> factory(dim, groups, alpha). A new head is one entry here (and a module above).
HEAD_FACTORIES: dict[str, Callable[[int, int, float], nn.Module]] = {
    "maxmean": lambda dim, groups, alpha: MaxMeanHead(dim, alpha=alpha, groups=groups if dim % groups == 0 else 1),
    "l1": lambda dim, groups, alpha: LpHead(dim, 1.0),
    "l2": lambda dim, groups, alpha: LpHead(dim, 2.0),
    "widenorm": lambda dim, groups, alpha: WideNormHead(dim, asymmetric=True, alpha=alpha),
    "widenorm-sym": lambda dim, groups, alpha: WideNormHead(dim, asymmetric=False, alpha=alpha),
    "iqe": lambda dim, groups, alpha: IQEHead(dim, iqe_components(dim, groups), alpha=alpha),
    "iqe-mono": lambda dim, groups, alpha: MonotoneIQEHead(dim, iqe_components(dim, groups), alpha=alpha),
}
HEADS = tuple(HEAD_FACTORIES)


def make_head(name: str, dim: int, *, groups: int, alpha: float) -> nn.Module:
    """Build a head by name: maxmean | l1 | l2 | widenorm (asymmetric) | widenorm-sym | iqe | iqe-mono.

    ``groups`` / ``alpha`` configure the max-mean quasimetric (and alpha the Wide Norm reduction);
    their defaults are ``EmbeddingConfig``'s.
    """
    if name not in HEAD_FACTORIES:
        raise ValueError(f"unknown head {name!r} (choose from {', '.join(HEADS)})")
    return HEAD_FACTORIES[name](dim, groups, alpha)
