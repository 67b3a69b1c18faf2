"""The SIL actor-critic in plain numpy: A2C and SIL (eq. 2.38) gradients by hand, Adam and the
gradient-norm clip of :class:`madrep.agents.sil.SILAgent`'s torch path, without torch's per-op overhead.

The network is :class:`madrep.agents.sil.ActorCritic` (the MLP torso, its input map, the policy and value
heads) copied from its torch initialisation (so the same seed starts from the same weights); the two
heads are stored as one (width, A + 1) layer of a :class:`madrep.agents.numpy_q.NumpyMLP`, whose
``backward`` gives ∂L/∂θ from ∂L/∂(logits, V). A2C step on a rollout (R its n-step returns):

    L_a2c = mean[−log π(a|s) (R − V(s))] + ½ mean[(R − V(s))²] − α mean[H(π(·|s))]
    ∂L/∂z_j = −(R − V)/n (1[a = j] − π_j) + α/n π_j (log π_j + H),   ∂L/∂V = −(R − V)/n

SIL step (eq. 2.38), with (R − V)_+ and importance weights w:

    L_sil = mean[w (−log π(a|s) (R − V)_+ + β^sil ½ (R − V)_+²)]
    ∂L/∂z_j = −w (R − V)_+/n (1[a = j] − π_j),   ∂L/∂V = −β^sil w (R − V)_+/n

then θ ← Adam(clip_0.5(∇L)) (torch's ``clip_grad_norm_`` and ``Adam``, default betas).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.agents.numpy_q import NumpyMLP, adam_step


def softmax_logp(logits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(π, log π) of each row of ``logits`` (shifted by the row maximum)."""
    z = logits - logits.max(axis=1, keepdims=True)
    logp = z - np.log(np.exp(z).sum(axis=1, keepdims=True))
    return np.exp(logp), logp


def sil_loss_np(logp_a: np.ndarray, value: np.ndarray, ret: np.ndarray, weights: np.ndarray, value_weight: float) -> tuple[float, np.ndarray]:
    """Eq. 2.38 in numpy (the value of :func:`madrep.agents.sil.sil_loss`): (loss, (R − V)_+)."""
    adv = np.maximum(np.asarray(ret, np.float32) - value, 0.0)
    return float(np.mean(weights * (-logp_a * adv + value_weight * 0.5 * adv * adv))), adv


class NumpyActorCritic:
    """Policy logits and V(s) of one MLP (``NumpyMLP`` with the heads [π | V] as its last layer) and its Adam state."""

    def __init__(self, net: NumpyMLP, n_actions: int, lr: float, entropy: float, value_weight: float, max_norm: float = 0.5) -> None:
        self.net, self.n_actions = net, int(n_actions)
        self.lr, self.entropy, self.value_weight, self.max_norm = float(lr), float(entropy), float(value_weight), float(max_norm)
        self.m = np.zeros_like(net.theta)
        self.v = np.zeros_like(net.theta)
        self.grad = np.zeros_like(net.theta)
        self.grad_layers = NumpyMLP.views(self.grad, net.shapes)
        self.t = 0

    @classmethod
    def from_torch(cls, ac: Any, cfg: Any) -> "NumpyActorCritic":
        """Copy an MLP :class:`madrep.agents.sil.ActorCritic` (torso ``Sequential(input map, Linear, ReLU, ..., Linear, ReLU)``)."""
        from torch import nn

        mods = [m for m in ac.torso if not isinstance(m, nn.ReLU)]
        head_w = np.concatenate([ac.pi.weight.detach().numpy(), ac.v.weight.detach().numpy()]).T.copy()
        head_b = np.concatenate([ac.pi.bias.detach().numpy(), ac.v.bias.detach().numpy()])
        seq = nn.Sequential(*mods)  # NumpyMLP.from_torch reads (input map, Linear, ..., Linear); ReLUs are implied
        body = NumpyMLP.from_torch(seq)
        weights = [(w.copy(), b.copy()) for w, b in body.layers] + [(head_w, head_b)]
        net = NumpyMLP(weights, body.center, np.ones_like(body.center), features=body.features)
        net.inv_scale = body.inv_scale
        return cls(net, int(ac.pi.out_features), cfg.sil_lr, cfg.sil_entropy, cfg.sil_value_weight)

    def forward(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """(logits (B, A), V (B,), the layer inputs for the backward pass)."""
        out, acts = self.net.forward(obs)
        return out[:, : self.n_actions], out[:, self.n_actions], acts

    def policy_value(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        logits, v, _ = self.forward(obs)
        return logits, v

    def act_probs(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(logits, π as float64) of one observation (a batch of 1)."""
        logits = self.forward(obs)[0][0]
        e = np.exp(logits - logits.max())
        return logits, (e / e.sum()).astype(np.float64)

    def a2c_step(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray) -> float:
        """One A2C step (module docstring); returns the loss."""
        logits, v, acts = self.forward(obs)
        n = len(v)
        p, logp = softmax_logp(logits)
        rows, a = np.arange(n), np.asarray(actions, np.int64)
        adv = np.asarray(returns, np.float32) - v
        h = -(p * logp).sum(axis=1)
        loss = float(np.mean(-logp[rows, a] * adv) + 0.5 * np.mean(adv * adv) - self.entropy * np.mean(h))
        d = np.empty((n, self.n_actions + 1), np.float32)
        d[:, : self.n_actions] = (adv / n)[:, None] * p + (self.entropy / n) * p * (logp + h[:, None])
        d[rows, a] -= adv / n
        d[:, self.n_actions] = -adv / n
        self._step(acts, d)
        return loss

    def sil_step(self, obs: np.ndarray, actions: np.ndarray, returns: np.ndarray, weights: np.ndarray) -> np.ndarray:
        """One SIL step (eq. 2.38, module docstring); returns (R − V)_+ for the new priorities."""
        logits, v, acts = self.forward(obs)
        n = len(v)
        p, logp = softmax_logp(logits)
        rows, a = np.arange(n), np.asarray(actions, np.int64)
        w = np.asarray(weights, np.float32)
        _, adv = sil_loss_np(logp[rows, a], v, returns, w, self.value_weight)
        c = w * adv / n
        d = np.empty((n, self.n_actions + 1), np.float32)
        d[:, : self.n_actions] = c[:, None] * p
        d[rows, a] -= c
        d[:, self.n_actions] = -self.value_weight * c
        self._step(acts, d)
        return adv

    def _step(self, acts: list[np.ndarray], d_out: np.ndarray) -> None:
        self.net.backward(acts, d_out, self.grad_layers)
        norm = float(np.sqrt(np.dot(self.grad, self.grad)))
        coef = self.max_norm / (norm + 1e-6)
        if coef < 1.0:  # torch.nn.utils.clip_grad_norm_
            self.grad *= np.float32(coef)
        self.t += 1
        adam_step(self.net.theta, self.grad, self.m, self.v, self.t, self.lr)
