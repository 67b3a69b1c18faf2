"""Double DQN on a small MLP in plain numpy: the same loss, targets, Adam and Polyak updates as
:class:`madrep.agents.ddqn.DDQNAgent`, without torch's per-op overhead.

A worker's network (2-3 inputs, two hidden layers of 64, 4 actions, batches of 100) does a few
thousand flops per layer; in torch one gradient step costs ~2 ms of dispatch, autograd and optimiser
bookkeeping, in numpy ~0.2 ms. The weights start from the torch initialisation of the same seed
(``nn.Linear``'s), so nothing but float rounding changes. Loss (eqs. 2.24, 2.25, 6.5):

    y_i = r_i + γ (1 − d_i) Q_θ⁻(s'_i, argmax_a Q_θ(s'_i, a)),   δ_i = y_i − Q_θ(s_i, a_i)
    L(θ) = 1/|B| Σ_i w_i Huber_κ(δ_i),   θ ← Adam(∇L),   θ⁻ ← τθ + (1 − τ)θ⁻   (eq. 6.6)
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.models.encoders import input_features


def _distinct(col: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(the distinct values of ``col``, the index of each entry among them), as ``np.unique(return_inverse=True)``;
    integer-valued columns over a small range by a presence mask (no sort)."""
    lo, hi = float(col.min()), float(col.max())
    if hi - lo <= 4096 and np.array_equal(col, np.floor(col)):
        idx = (col - lo).astype(np.int64)
        seen = np.zeros(int(hi - lo) + 1, bool)
        seen[idx] = True
        return (np.flatnonzero(seen) + lo).astype(col.dtype), (np.cumsum(seen) - 1)[idx]
    return np.unique(col, return_inverse=True)


def numpy_input_features(x: np.ndarray, f: dict) -> np.ndarray:
    """:func:`madrep.models.encoders.input_features` on a float32 batch (B, k), the same float32 values (tested):
    the radial-basis block is computed in place, and for large batches once per distinct value of each
    coordinate (replay batches of grid-valued observations repeat them; ``exp`` dominated the SIL step)."""
    if "centres" not in f:
        return input_features(x, f["mean"], f["std"], f["live"], None, np)
    centres, width, live = f["centres"], f["width"], f["live"]
    xs = x[:, live]
    if len(x) > 64:
        cols = [_distinct(xs[:, i]) for i in range(xs.shape[1])]
        u = [((v[:, None] - centres[i]) / width[i]) for i, (v, _) in enumerate(cols)]
        r = np.empty((len(x), len(cols), centres.shape[1]), np.float32)
        for i, (ui, (_, inv)) in enumerate(zip(u, cols)):
            ui = np.exp(-0.5 * (ui * ui))
            ui[ui < 1e-4] = 0.0
            r[:, i] = ui[inv.ravel()]
    else:
        r = (xs[:, :, None] - centres) / width[:, None]
        r = np.exp(-0.5 * (r * r))
        r[r < 1e-4] = 0.0
    return np.concatenate([(x - f["mean"]) / f["std"], r.reshape(len(x), -1)], axis=1)


class NumpyMLP:
    """obs -> (obs − center) / scale -> [Linear, ReLU]* -> Linear, all weights in one float32 vector.

    With ``features`` (the buffers of an :class:`madrep.models.encoders.InputFeatures`) the input map is
    its radial-basis expansion instead (:func:`madrep.models.encoders.input_features`, the same code).
    """

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]], center: np.ndarray, scale: np.ndarray,
                 features: dict | None = None) -> None:
        shapes = [(w.shape, b.shape) for w, b in weights]
        n = sum(w.size + b.size for w, b in weights)
        self.theta = np.zeros(n, dtype=np.float32)
        self.layers: list[tuple[np.ndarray, np.ndarray]] = self.views(self.theta, shapes)
        for (w, b), (vw, vb) in zip(weights, self.layers):
            vw[...] = w
            vb[...] = b
        self.shapes = shapes
        self.center = np.asarray(center, dtype=np.float32)
        self.inv_scale = (1.0 / np.asarray(scale, dtype=np.float64)).astype(np.float32)
        self.features = features

    @staticmethod
    def views(flat: np.ndarray, shapes: list) -> list[tuple[np.ndarray, np.ndarray]]:
        """(W, b) views into a flat vector; W is (in, out) so that h = x W + b."""
        out, i = [], 0
        for ws, bs in shapes:
            nw, nb = int(np.prod(ws)), int(np.prod(bs))
            out.append((flat[i:i + nw].reshape(ws), flat[i + nw:i + nw + nb]))
            i += nw + nb
        return out

    @classmethod
    def from_torch(cls, net: Any) -> "NumpyMLP":
        """Copy an ``nn.Sequential(ObsScale or InputFeatures, Linear, ReLU, ..., Linear)``'s weights."""
        from torch import nn

        from madrep.models.encoders import InputFeatures

        mods = list(net)
        weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in mods if isinstance(m, nn.Linear)]
        if isinstance(mods[0], InputFeatures):
            f = mods[0].arrays()
            return cls(weights, f["mean"], f["std"], features=f)
        return cls(weights, mods[0].center.numpy(), mods[0].scale.numpy())

    def forward(self, obs: np.ndarray, layers: list | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
        """Q values (B, A) and the inputs of every layer (for the backward pass)."""
        x = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        if self.features is None:
            x = (x - self.center) * self.inv_scale
        else:
            x = numpy_input_features(x, self.features)
        acts = [x]
        layers = self.layers if layers is None else layers
        for w, b in layers[:-1]:
            x = x @ w
            x += b
            np.maximum(x, 0.0, out=x)
            acts.append(x)
        w, b = layers[-1]
        return x @ w + b, acts

    def backward(self, acts: list[np.ndarray], dq: np.ndarray, gl: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """∂L/∂θ into the (W, b) views ``gl`` of a flat gradient, for the upstream ``dq`` = ∂L/∂Q (B, A)."""
        d = dq
        for i in range(len(self.layers) - 1, -1, -1):
            gw, gb = gl[i]
            np.matmul(acts[i].T, d, out=gw)
            d.sum(axis=0, out=gb)
            if i:
                d = d @ self.layers[i][0].T
                d *= acts[i] > 0


class NumpyDDQN:
    """Online network, target network and Adam state of one DDQN learner (``DDQNAgent``'s interface)."""

    def __init__(self, net: NumpyMLP, config: Any, n_actions: int, rng: np.random.Generator) -> None:
        self.net, self.config, self.n_actions, self.rng = net, config, int(n_actions), rng
        self.target = net.theta.copy()
        self.target_layers = NumpyMLP.views(self.target, net.shapes)
        self.m = np.zeros_like(net.theta)
        self.v = np.zeros_like(net.theta)
        self.grad = np.zeros_like(net.theta)
        self.grad_layers = NumpyMLP.views(self.grad, net.shapes)
        self.n_updates = 0

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.net.forward(obs)[0]

    def update(self, batch: dict[str, np.ndarray]) -> dict:
        """One Adam step on the IS-weighted Huber TD loss (eqs. 6.4, 6.5; Polyak eq. 6.6); returns ``td_errors`` for PER."""
        cfg, net = self.config, self.net
        obs, next_obs = batch["obs"], batch["next_obs"]
        n = len(obs)
        q_all, acts = net.forward(np.concatenate([obs, next_obs]))
        q_next_t = net.forward(next_obs, self.target_layers)[0]
        a_star = q_all[n:].argmax(axis=1)
        rows = np.arange(n)
        y = (np.asarray(batch["rewards"], np.float32)
             + np.float32(cfg.gamma) * (1.0 - np.asarray(batch["terminated"], np.float32)) * q_next_t[rows, a_star])
        actions = np.asarray(batch["actions"], np.int64).reshape(-1)
        q_sa = q_all[rows, actions]
        diff = q_sa - y
        w = np.asarray(batch.get("weights", np.ones(n, np.float32)), np.float32)
        kappa = np.float32(cfg.huber_delta)
        absd = np.abs(diff)
        huber = np.where(absd < kappa, 0.5 * diff * diff, kappa * (absd - 0.5 * kappa))
        loss = float(np.mean(w * huber))
        dq = np.zeros((n, q_all.shape[1]), np.float32)
        dq[rows, actions] = w * np.minimum(np.maximum(diff, -kappa), kappa) / np.float32(n)
        net.backward([a[:n] for a in acts], dq, self.grad_layers)
        if cfg.max_grad_norm > 0:
            norm = float(np.sqrt(np.dot(self.grad, self.grad)))
            if norm > cfg.max_grad_norm:
                self.grad *= np.float32(cfg.max_grad_norm / (norm + 1e-6))
        self._adam(cfg.lr)
        self.n_updates += 1
        if cfg.tau < 1.0:
            self.target += np.float32(cfg.tau) * (net.theta - self.target)
        elif self.n_updates % cfg.target_update_interval == 0:
            self.target[...] = net.theta
        return {"loss": loss, "td_errors": -diff, "q_mean": float(q_sa.mean())}

    def _adam(self, lr: float, b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8) -> None:
        """torch.optim.Adam's step (no weight decay, no amsgrad)."""
        g, m, v = self.grad, self.m, self.v
        t = self.n_updates + 1
        m *= b1
        m += (1 - b1) * g
        v *= b2
        v += (1 - b2) * g * g
        bc1, bc2 = 1 - b1 ** t, 1 - b2 ** t
        denom = np.sqrt(v) / np.float32(np.sqrt(bc2))
        denom += np.float32(eps)
        self.net.theta -= np.float32(lr / bc1) * m / denom
