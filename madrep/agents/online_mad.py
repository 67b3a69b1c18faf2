"""The online d_MAD of Skill-SMDP (thesis §7.2, §7.4): a Wide-Norm MAD network trained with loss 7.11 on
the agent's growing dataset of its own trajectories (pairs on one trajectory, d_TD = j − i)."""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from madrep.agents.common import seeded
from madrep.losses import loss_thesis_ch7
from madrep.models.encoders import default_bins
from madrep.models.madnet import build_mad_net


class OnlineMAD:
    """A Wide-Norm MAD network trained on the agent's growing trajectory dataset with loss 7.11."""

    def __init__(self, obs_space: Any, capacity: int, cfg: Any, seed: int) -> None:
        low, high = np.asarray(obs_space.low, np.float32).ravel(), np.asarray(obs_space.high, np.float32).ravel()
        n = len(low)
        stats = {"low": torch.as_tensor(low), "high": torch.as_tensor(high), "mean": torch.as_tensor((low + high) / 2),
                 "std": torch.as_tensor(np.maximum((high - low) / 4, 1e-3))}
        arch = {"obs_shape": [n], "encoder": "mlp", "dim": 16, "hidden": 64, "layers": 2, "bins": default_bins(n),
                "head": "widenorm", "head_groups": 8, "head_alpha": 0.5}
        with seeded(seed):
            self.net = build_mad_net(arch, stats)
        self.opt = torch.optim.Adam(self.net.parameters(), lr=1e-3, foreach=True)
        self.obs = np.zeros((capacity, n), np.float32)
        self.end = np.zeros(capacity, np.int64)  # index of the last observation of the episode holding each one
        self.size, self.cfg, self.rng = 0, cfg, np.random.default_rng([seed, 11])

    def add_episode(self, observations: np.ndarray) -> None:
        k = min(len(observations), len(self.obs) - self.size)
        self.obs[self.size : self.size + k] = observations[:k]
        self.end[self.size : self.size + k] = self.size + k - 1
        self.size += k

    def _anchors(self) -> np.ndarray:
        return np.flatnonzero(self.end[: self.size] > np.arange(self.size))

    def train(self, updates: int) -> None:
        """``updates`` Adam steps of loss 7.11: E[γ^{d_TD} (d − d_TD)²] + E[max(0, d(s, s') − 1)²]."""
        anchors = self._anchors()
        if len(anchors) == 0:
            return
        m, cfg = self.cfg.mad_batch, self.cfg
        self.net.train()
        for _ in range(updates):
            i = anchors[self.rng.integers(len(anchors), size=m)]
            k = 1 + (self.rng.random(m) * (self.end[i] - i)).astype(np.int64)
            xs, xg, x1 = (torch.as_tensor(self.obs[j]) for j in (i, i + k, i + 1))
            z = self.net.embed(torch.cat([xs, xg, x1]))
            d = self.net.head(z[:m], z[m : 2 * m])
            d1 = self.net.head(z[:m], z[2 * m :])
            loss = loss_thesis_ch7(d, torch.as_tensor(k, dtype=torch.float32), d1, cfg.mad_gamma)
            self.opt.zero_grad(set_to_none=True)
            loss.backward()
            self.opt.step()
        self.net.eval()

    @torch.no_grad()
    def one_step(self, n: int = 1024) -> float:
        """Mean learned d_MAD(s_t, s_{t+1}) over up to ``n`` transitions of the dataset (1.0 before any):
        the learned length of one step, the unit of ``--distance-threshold-unit step``."""
        anchors = self._anchors()
        if len(anchors) == 0:
            return 1.0
        i = anchors if len(anchors) <= n else anchors[self.rng.choice(len(anchors), n, replace=False)]
        z = self.embed(np.concatenate([self.obs[i], self.obs[i + 1]]))
        return float(self.net.head(z[: len(i)], z[len(i) :]).mean())

    @torch.no_grad()
    def embed(self, obs: np.ndarray) -> torch.Tensor:
        return self.net.embed(torch.as_tensor(np.asarray(obs, np.float32).reshape(-1, self.obs.shape[1])))

    @torch.no_grad()
    def distances(self, zc: torch.Tensor, z: torch.Tensor) -> np.ndarray:
        """D[c, s] = d_MAD(c, s) between centroid embeddings ``zc`` (C, k) and state embeddings ``z`` (S, k)."""
        return self.net.head(zc[:, None, :], z[None, :, :]).numpy().astype(np.float64)
