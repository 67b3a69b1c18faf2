"""Latent transition model ρ_ζ(φ(s), a) ≈ φ(s') over a frozen MAD embedding (thesis §8.1.1, §8.2.3).

The model is a residual MLP on a standardised latent: ρ_ζ(z, a) = z + σ ⊙ f_ζ((z − μ)/σ, enc(a)),
with μ, σ the per-dimension mean and scale of φ over the training data (buffers, saved with the
weights). ``enc`` is one-hot for discrete actions and the action rescaled to [−1, 1] for boxes.
"""
from __future__ import annotations

from typing import Sequence

import torch
import torch.nn.functional as F
from torch import nn

ACTIVATIONS = {"relu": F.relu, "silu": F.silu}


class TransitionModel(nn.Module):
    """ρ_ζ(z, a) = z + σ ⊙ f_ζ((z − μ)/σ, enc(a)) (eq. 8.4)."""

    def __init__(self, latent_dim: int, action_dim: int, discrete: bool, hidden: Sequence[int] = (64, 64),
                 activation: str = "relu", z_mean: torch.Tensor | None = None, z_std: torch.Tensor | None = None,
                 a_low: torch.Tensor | None = None, a_high: torch.Tensor | None = None) -> None:
        super().__init__()
        if activation not in ACTIVATIONS:
            raise ValueError(f"activation {activation!r}: expected one of {sorted(ACTIVATIONS)}")
        self.latent_dim, self.action_dim, self.discrete = int(latent_dim), int(action_dim), bool(discrete)
        self.activation = activation
        self.act = ACTIVATIONS[activation]
        self.register_buffer("z_mean", torch.zeros(latent_dim) if z_mean is None else z_mean.float())
        self.register_buffer("z_std", torch.ones(latent_dim) if z_std is None else z_std.float())
        n_a = 1 if discrete else action_dim
        self.register_buffer("a_low", -torch.ones(n_a) if a_low is None else a_low.float().reshape(n_a))
        self.register_buffer("a_high", torch.ones(n_a) if a_high is None else a_high.float().reshape(n_a))
        dims = [latent_dim + action_dim] + [int(w) for w in hidden]
        self.hidden = nn.ModuleList(nn.Linear(i, o) for i, o in zip(dims[:-1], dims[1:]))
        self.out = nn.Linear(dims[-1], latent_dim)
        nn.init.zeros_(self.out.weight)  # start as the identity map z' = z
        nn.init.zeros_(self.out.bias)

    def encode_action(self, a: torch.Tensor) -> torch.Tensor:
        """One-hot (discrete, ``a`` of shape (...)) or [−1, 1]-rescaled (box, ``a`` of shape (..., action_dim))
        action features, shape (..., action_dim)."""
        if self.discrete:
            return F.one_hot(a.long(), self.action_dim).float()  # a: integer actions (...)
        return 2.0 * (a - self.a_low) / (self.a_high - self.a_low).clamp_min(1e-8) - 1.0

    def forward(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        return self.step_features(z, self.encode_action(a))

    def step_features(self, z: torch.Tensor, a_feat: torch.Tensor) -> torch.Tensor:
        """ρ_ζ on already-encoded actions (the planner encodes its action set once)."""
        x = torch.cat([(z - self.z_mean) / self.z_std, a_feat], dim=-1)
        for layer in self.hidden:
            x = self.act(layer(x))
        return z + self.z_std * self.out(x)


def transition_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L(B) = 1/|B| Σ ||ρ_ζ(φ(s), a) − φ(s')||² (eq. 8.7)."""
    return (pred - target).square().sum(-1).mean()


def unroll(model: TransitionModel, z0: torch.Tensor, a_feats: torch.Tensor) -> torch.Tensor:
    """Recursive latent rollout z_{t+1} = ρ_ζ(z_t, a_t) (eq. 8.4 applied H times).

    ``z0`` (B, D), ``a_feats`` encoded actions (B, H, action_dim) -> latents (B, H + 1, D).
    """
    zs = [z0]
    for t in range(a_feats.shape[1]):
        zs.append(model.step_features(zs[-1], a_feats[:, t]))
    return torch.stack(zs, dim=1)


class Scratch:
    """Reusable buffers, grown on demand and kept between calls: code called many times per decision
    (the planner's inner loop) would otherwise allocate fresh megabyte-sized tensors each time, which
    costs more in page faults than the matmuls themselves."""

    def __init__(self, device: torch.device | None = None) -> None:
        self._bufs: dict[object, torch.Tensor] = {}
        self.device = device

    def __call__(self, key: object, rows: int, cols: int) -> torch.Tensor:
        """A (rows, cols) float32 view of the buffer ``key``; its contents are undefined."""
        buf = self._bufs.get(key)
        if buf is None or buf.shape[0] < rows or buf.shape[1] != cols:
            buf = self._bufs[key] = torch.empty(max(rows, 1024), cols, device=self.device)
        return buf[:rows]


class FusedActionStep:
    """ρ_ζ over a fixed finite action set with the input/output scaling and the action features folded
    into the weights: z' = z + W_L h_L + b_L,  h_1 = act(W_z' z + B[a]),  B[a] = W_a enc(a) + b_1 − W_z' μ,
    where W_z' = W_z / σ and W_L, b_L are scaled by σ.

    Numerically the same map as :class:`TransitionModel` (up to float rounding), with fewer tensor
    operations per step, for the planner's inner loop.
    """

    def __init__(self, model: TransitionModel, action_feats: torch.Tensor) -> None:
        with torch.no_grad():
            first = model.hidden[0]
            D = model.latent_dim
            w_z, w_a = first.weight[:, :D], first.weight[:, D:]
            self.w_z = (w_z / model.z_std).t().contiguous()  # (D, hidden)
            self.bias = (action_feats.float() @ w_a.t() + first.bias - (w_z * (model.z_mean / model.z_std)).sum(1)).contiguous()
            self.rest = [(layer.weight.t().contiguous(), layer.bias.clone()) for layer in model.hidden[1:]]
            self.w_out = (model.out.weight * model.z_std[:, None]).t().contiguous()  # (hidden, D)
            self.b_out = (model.out.bias * model.z_std).clone()
        self.act = torch.relu_ if model.activation == "relu" else model.act  # in place on fresh addmm outputs
        self._scratch = Scratch(self.bias.device)  # hidden activations

    def __call__(self, z: torch.Tensor, action_index: torch.Tensor, out: torch.Tensor | None = None) -> torch.Tensor:
        """ρ_ζ(z_i, a_i) for rows z (n, D) and action-set indices (n,), written into ``out`` when given."""
        n = len(z)
        h = torch.index_select(self.bias, 0, action_index, out=self._scratch(0, n, self.bias.shape[1]))
        h = self.act(h.addmm_(z, self.w_z))
        for i, (w, b) in enumerate(self.rest, start=1):
            h = self.act(torch.addmm(b, h, w, out=self._scratch(i, n, w.shape[1])))
        out = torch.add(z, self.b_out, out=out if out is not None else torch.empty_like(z))
        return out.addmm_(h, self.w_out)
