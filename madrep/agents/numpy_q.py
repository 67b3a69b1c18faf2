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

from madrep.models.encoders import input_features, radial_basis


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
    """:func:`madrep.models.encoders.input_features` on a float32 batch (B, k), the same float32 values (tested); for
    batches over 64 the radial-basis block is computed once per distinct value of each coordinate (replay batches of
    grid-valued observations repeat them; ``exp`` dominated the SIL step) and gathered."""
    rbf = (f["centres"], f["width"]) if "centres" in f else None
    if rbf is None or len(x) <= 64:
        return input_features(x, f["mean"], f["std"], f["live"], rbf, np)
    centres, width = rbf
    xs = x[:, f["live"]]
    r = np.empty((len(x), xs.shape[1], centres.shape[1]), np.float32)
    for i in range(xs.shape[1]):
        values, inv = _distinct(xs[:, i])
        r[:, i] = radial_basis((values[:, None] - centres[i]) / width[i], np)[inv.ravel()]
    return np.concatenate([(x - f["mean"]) / f["std"], r.reshape(len(x), -1)], axis=1)


def mlp_forward(x: np.ndarray, layers: list) -> tuple[np.ndarray, list[np.ndarray]]:
    """[Linear, ReLU]* -> Linear on mapped inputs (B, d), or on a stack (K, B, d) with (K, in, out) weights; returns
    the output and the inputs of every layer (for the backward pass)."""
    acts = [x]
    for w, b in layers[:-1]:
        x = x @ w
        x += b
        np.maximum(x, 0.0, out=x)
        acts.append(x)
    w, b = layers[-1]
    return x @ w + b, acts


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
        return self.forward_mapped(self.input_map(obs), layers)

    def input_map(self, obs: np.ndarray) -> np.ndarray:
        """The scaled observation, or its radial-basis features: the first layer's input (B, d)."""
        x = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        if self.features is None:
            return (x - self.center) * self.inv_scale
        return numpy_input_features(x, self.features)

    def forward_mapped(self, x: np.ndarray, layers: list | None = None) -> tuple[np.ndarray, list[np.ndarray]]:
        """:meth:`forward` from the mapped inputs ``x`` = ``input_map(obs)``."""
        return mlp_forward(x, self.layers if layers is None else layers)

    def backward(self, acts: list[np.ndarray], dq: np.ndarray, gl: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """∂L/∂θ into the (W, b) views ``gl`` of a flat gradient, for the upstream ``dq`` = ∂L/∂Q (B, A)."""
        mlp_backward(acts, dq, self.layers, gl)


def mlp_backward(acts: list[np.ndarray], d: np.ndarray, layers: list, gl: list) -> None:
    """Backpropagation through :func:`mlp_forward`: ∂L/∂(W, b) into the views ``gl`` for the upstream ``d`` = ∂L/∂output,
    (B, A) with (in, out) weights or a stack (K, B, A) with (K, in, out) weights and (K, 1, out) biases."""
    for i in range(len(layers) - 1, -1, -1):
        gw, gb = gl[i]
        np.matmul(acts[i].swapaxes(-1, -2), d, out=gw)
        np.sum(d, axis=-2, out=gb, keepdims=gb.ndim == d.ndim)
        if i:
            d = d @ layers[i][0].swapaxes(-1, -2)
            d *= acts[i] > 0


class NumpyDDQN:
    """Online network, target network and Adam state of one DDQN learner (``DDQNAgent``'s interface)."""

    def __init__(self, net: NumpyMLP, config: Any, n_actions: int, rng: np.random.Generator) -> None:
        self.net, self.config, self.n_actions, self.rng = net, config, int(n_actions), rng
        self.target = net.theta.copy()
        self.target_layers = NumpyMLP.views(self.target, net.shapes)  # the target network's (W, b), for forward()
        self.m = np.zeros_like(net.theta)
        self.v = np.zeros_like(net.theta)
        self.grad = np.zeros_like(net.theta)
        self.grad_layers = NumpyMLP.views(self.grad, net.shapes)
        self.n_updates = 0

    def q_values(self, obs: np.ndarray) -> np.ndarray:
        return self.net.forward(obs)[0]

    def update(self, batch: dict[str, np.ndarray], mapped: bool = False) -> dict:
        """One Adam step on the IS-weighted Huber TD loss (eqs. 6.4, 6.5; Polyak eq. 6.6); returns ``td_errors`` for PER.
        ``mapped``: ``obs`` / ``next_obs`` are already the network's mapped inputs (``NumpyMLP.input_map``).
        The arithmetic is :func:`td_updates`' with K = 1, on this learner's own arrays."""
        return td_updates([self], [batch], mapped)[0]


def adam_step(theta: np.ndarray, grad: np.ndarray, m: np.ndarray, v: np.ndarray, t: int | list[int], lr: float,
              b1: float = 0.9, b2: float = 0.999, eps: float = 1e-8) -> None:
    """torch.optim.Adam's step (no weight decay, no amsgrad), in place: flat parameters ``theta`` (P,) at step
    ``t`` (1 at the first step), or a stack (K, P) with one step count per row."""
    ts = [int(x) for x in t] if isinstance(t, (list, tuple)) else [int(t)]
    if len(ts) == 1:  # one learner: scalars, as in torch
        step, root = np.float32(lr / (1 - b1 ** ts[0])), np.float32(np.sqrt(1 - b2 ** ts[0]))
    else:
        step = np.array([np.float32(lr / (1 - b1 ** x)) for x in ts], np.float32)[:, None]
        root = np.array([np.float32(np.sqrt(1 - b2 ** x)) for x in ts], np.float32)[:, None]
    m *= b1
    m += (1 - b1) * grad
    v *= b2
    v += (1 - b2) * grad * grad
    denom = np.sqrt(v) / root
    denom += np.float32(eps)
    theta -= step * m / denom


def _stack_forward(x: np.ndarray, layers: list, net: NumpyMLP | None) -> tuple[np.ndarray, list[np.ndarray]]:
    """:meth:`NumpyMLP.forward` for K networks at once: ``x`` (K, B, ...) raw observations mapped by ``net``'s
    input map, or (``net`` None) already mapped inputs (K, B, d); ``layers`` [(W (K, in, out), b (K, 1, out))].
    Each slice is the same matmul / add / ReLU as the single network's, so the results are the same floats."""
    if net is not None:
        k, nb = x.shape[:2]
        x = net.input_map(x.reshape(k * nb, *x.shape[2:])).reshape(k, nb, -1)
    return mlp_forward(x, layers)


def _stack_views(flat: np.ndarray, shapes: list) -> list[tuple[np.ndarray, np.ndarray]]:
    """(W (K, in, out), b (K, 1, out)) views into a (K, P) stack of flat parameter vectors."""
    out, i, k = [], 0, flat.shape[0]
    for ws, bs in shapes:
        nw, nb = ws[0] * ws[1], bs[0]
        out.append((flat[:, i:i + nw].reshape(k, *ws), flat[:, i + nw:i + nw + nb].reshape(k, 1, nb)))
        i += nw + nb
    return out


def td_updates(agents: list[NumpyDDQN], batches: list[dict[str, np.ndarray]], mapped: bool = False) -> list[dict]:
    """One :meth:`NumpyDDQN.update` of each of K learners of the same architecture and config on its own batch: DDQN's
    target (eq. 6.4) y = r + γ (1 − done) Q_target(s', argmax_a Q(s', a)), the IS-weighted Huber loss (eq. 6.5), its
    gradient, Adam and Polyak averaging (eq. 6.6). K > 1 runs as one stacked (K, ...) pass, element by element the
    same floats as one learner at a time (``tests/test_hrl_speed.py`` checks it exactly), ~K times fewer numpy calls;
    K = 1 works on the learner's own arrays. ``mapped``: the batches hold mapped inputs. Returns each learner's
    ``{"loss", "td_errors", "q_mean"}``."""
    a0 = agents[0]
    cfg, net, k = a0.config, a0.net, len(agents)
    one = k == 1
    if one:  # (P,) arrays and (in, out) layers
        theta, target, m, v, grad = a0.net.theta, a0.target, a0.m, a0.v, a0.grad
        layers, t_layers, g_layers = net.layers, a0.target_layers, a0.grad_layers
    else:  # (K, P) stacks and (K, in, out) layers
        theta, target, m, v = (np.stack(x) for x in zip(*[(a.net.theta, a.target, a.m, a.v) for a in agents]))
        grad = np.empty_like(theta)
        layers, t_layers, g_layers = (_stack_views(p, net.shapes) for p in (theta, target, grad))

    def field(key: str, dtype: Any = None) -> np.ndarray:
        return np.asarray(batches[0][key], dtype) if one else np.stack([np.asarray(b[key], dtype) for b in batches])

    obs, next_obs = field("obs"), field("next_obs")
    axis = 0 if one else 1  # the batch axis
    n = obs.shape[axis]
    both = np.concatenate([obs, next_obs], axis=axis)
    if one:
        q_all, acts = net.forward_mapped(both) if mapped else net.forward(both)
    else:
        q_all, acts = _stack_forward(both, layers, None if mapped else net)
    q_next_t = mlp_forward(acts[0][..., n:, :], t_layers)[0]  # the features of next_obs, computed once
    a_star = q_all[..., n:, :].argmax(axis=-1)
    ix = () if one else (np.arange(k)[:, None],)  # (learner,) batch row, action: the index of one Q per sample
    rows = np.arange(n) if one else np.arange(n)[None, :]
    shape = (n,) if one else (k, n)
    y = field("rewards", np.float32) + np.float32(cfg.gamma) * (1.0 - field("terminated", np.float32)) * q_next_t[(*ix, rows, a_star)]
    actions = field("actions", np.int64).reshape(shape)
    q_sa = q_all[(*ix, rows, actions)]
    diff = q_sa - y
    w = field("weights", np.float32) if "weights" in batches[0] else np.ones(diff.shape, np.float32)
    kappa = np.float32(cfg.huber_delta)
    absd = np.abs(diff)
    huber = np.where(absd < kappa, 0.5 * diff * diff, kappa * (absd - 0.5 * kappa))
    dq = np.zeros((*shape, q_all.shape[-1]), np.float32)
    dq[(*ix, rows, actions)] = w * np.minimum(np.maximum(diff, -kappa), kappa) / np.float32(n)
    mlp_backward([a[..., :n, :] for a in acts], dq, layers, g_layers)
    if cfg.max_grad_norm > 0:
        for g in grad.reshape(-1, grad.shape[-1]):  # per learner
            norm = float(np.sqrt(np.dot(g, g)))
            if norm > cfg.max_grad_norm:
                g *= np.float32(cfg.max_grad_norm / (norm + 1e-6))
    adam_step(theta, grad, m, v, [a.n_updates + 1 for a in agents], cfg.lr)
    for a in agents:
        a.n_updates += 1
    if cfg.tau < 1.0:
        target += np.float32(cfg.tau) * (theta - target)
    for j, a in enumerate(agents):
        if not one:
            a.net.theta[...] = theta[j]
            a.m[...] = m[j]
            a.v[...] = v[j]
            if cfg.tau < 1.0:
                a.target[...] = target[j]
        if cfg.tau >= 1.0 and a.n_updates % cfg.target_update_interval == 0:
            a.target[...] = a.net.theta
    diff, huber, q_sa, w = (x.reshape(k, n) for x in (diff, huber, q_sa, w))
    return [{"loss": float(np.mean(w[j] * huber[j])), "td_errors": -diff[j], "q_mean": float(q_sa[j].mean())} for j in range(k)]


def stacked_update(agents: list[NumpyDDQN], batches: list[dict[str, np.ndarray]], mapped: bool = False) -> list[np.ndarray]:
    """:func:`td_updates` of K learners; returns each learner's TD errors (for PER)."""
    return [info["td_errors"] for info in td_updates(agents, batches, mapped)]
