"""Skill-SMDP (thesis §7.2.1, §7.4): SMDP Q-learning over A ∪ O with MAD-centroid options, all learned online.

* d_MAD: a Wide-Norm MAD network trained after every episode with loss 7.11 on the growing dataset
  D of the agent's own trajectories (pairs on one trajectory, d_TD = j − i).
* Centroids C (Algorithm 7.1): s' joins C when d_MAD(c, s') > d_t for every c in C; the initial
  state is the first centroid. g(s, C) = argmin_c d_MAD(c, s) (eq. 7.13), recomputed (memoised per
  state) after every retraining.
* Options o_{c,c'} for every region transition c -> c' seen; they share one centroid-conditioned
  DDQN Q(s, c', ·) trained on every transition with hindsight goals (half the goals the region
  reached, half uniform over C) and reward eq. 7.14: 0 when g(s', C) = c' (and the option ends),
  −1 otherwise. An option ends in c' or after ``option_steps`` steps.
* SMDP Q-learning on the tabular states over A ∪ O_{g(s)}:
  Q(s, o) ← Q(s, o) + α [R + γ^τ max_{b ∈ A ∪ O_{g(s')}} Q(s', b) − Q(s, o)], R = Σ_i γ^i r_i; every
  primitive step inside an option also updates Q(s, a) (one-step Q-learning, intra-option).
  ε-greedy with ε ← ε·0.9995 after every env step, as FLAT.
"""
from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch
from torch import nn

from madrep.agents.common import ObsScale, mlp, run_episode, seeded, soft_update
from madrep.agents.ddqn import ddqn_target
from madrep.agents.flat import greedy_random_ties
from madrep.models.encoders import default_bins
from madrep.models.madnet import build_mad_net
from madrep.losses import loss_thesis_ch7

MAX_OPTIONS = 512


def centroid_reward(next_region: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Eq. 7.14: r(s, a, s', c) = 0 if g(s', C) = c, −1 otherwise."""
    return np.where(np.asarray(next_region) == np.asarray(goal), 0.0, -1.0).astype(np.float32)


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

    def train(self, updates: int) -> None:
        """``updates`` Adam steps of loss 7.11: E[γ^{d_TD} (d − d_TD)²] + E[max(0, d(s, s') − 1)²]."""
        anchors = np.flatnonzero(self.end[: self.size] > np.arange(self.size))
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
    def embed(self, obs: np.ndarray) -> torch.Tensor:
        return self.net.embed(torch.as_tensor(np.asarray(obs, np.float32).reshape(-1, self.obs.shape[1])))

    @torch.no_grad()
    def from_centroids(self, zc: torch.Tensor, obs: np.ndarray) -> np.ndarray:
        """D[c, s] = d_MAD(c, s) for centroid embeddings zc and observations ``obs``."""
        return self.net.head(zc[:, None, :], self.embed(obs)[None, :, :]).numpy()


class SkillSMDP:
    """Online MAD, online centroids, centroid-conditioned DDQN options and SMDP Q-learning over A ∪ O."""

    def __init__(self, env: Any, cfg: Any, seed: int) -> None:
        self.env, self.cfg = env, cfg
        self.n_actions = int(env.action_space.n)
        sp = env.observation_space
        self.obs_dim = int(np.prod(sp.shape))
        self.mad = OnlineMAD(sp, cfg.steps + cfg.steps // 2 + 1000, cfg, seed)
        self.q = np.zeros((env.n_codes, self.n_actions + MAX_OPTIONS))
        self.rng = np.random.default_rng([seed, 13])
        self.eps = 1.0
        self.trained = False  # no centroid but the first before d_MAD has been trained once
        self.centroids: list[np.ndarray] = []
        self.zc: torch.Tensor | None = None
        self.region_of: dict[int, int] = {}
        self.opt_src: list[int] = []
        self.opt_dst: list[int] = []
        self.pairs: dict[tuple[int, int], int] = {}
        self._avail: dict[int, np.ndarray] = {}
        with seeded(seed + 1):
            net = nn.Sequential(ObsScale(np.tile(sp.low, 2), np.tile(sp.high, 2)), *mlp(2 * self.obs_dim, tuple(cfg.hidden), self.n_actions))
        self.gq, self.gq_target = net, copy.deepcopy(net).requires_grad_(False)
        self.gq_opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, foreach=True)
        cap = cfg.buffer_size
        self.b_obs = np.zeros((cap, self.obs_dim), np.float32)
        self.b_next = np.zeros((cap, self.obs_dim), np.float32)
        self.b_code = np.zeros(cap, np.int64)
        self.b_act = np.zeros(cap, np.int64)
        self.b_size = self.b_pos = 0

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "SkillSMDP":
        return cls(env, cfg, seed)

    # ------------------------------------------------------------------ partition
    def _refresh(self) -> None:
        self.zc = self.mad.embed(np.stack(self.centroids)) if self.centroids else None
        self.region_of.clear()

    def regions(self, codes: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """g(s, C) (eq. 7.13) of states given by code and observation, memoised per code."""
        out = np.array([self.region_of.get(int(c), -1) for c in codes], dtype=np.int64)
        miss = np.flatnonzero(out < 0)
        if len(miss) and self.zc is not None:
            out[miss] = np.argmin(self.mad.from_centroids(self.zc, obs[miss]), axis=0)
            for c, r in zip(codes[miss], out[miss]):
                self.region_of[int(c)] = int(r)
        return np.maximum(out, 0)

    def region(self, code: int, obs: np.ndarray) -> int:
        r = self.region_of.get(code)
        return r if r is not None else int(self.regions(np.array([code]), obs[None])[0])

    def maybe_centroid(self, obs: np.ndarray) -> None:
        """Algorithm 7.1: s joins C when d_MAD(c, s) > d_t for every centroid c (the first state always)."""
        if not self.centroids or (self.zc is not None and self.trained and self.mad.from_centroids(self.zc, obs[None]).min() > self.cfg.threshold):
            self.centroids.append(np.asarray(obs, np.float32).copy())
            self._refresh()

    def _link(self, c: int, c2: int) -> None:
        if (c, c2) not in self.pairs and len(self.opt_src) < MAX_OPTIONS:
            self.pairs[(c, c2)] = len(self.opt_src)
            self.opt_src.append(c)
            self.opt_dst.append(c2)
            self._avail.pop(c, None)

    def available(self, region: int) -> np.ndarray:
        """Columns of Q usable in a region: the primitive actions and the options o_{region, c'}."""
        cols = self._avail.get(region)
        if cols is None:
            opts = [self.n_actions + k for k, s in enumerate(self.opt_src) if s == region]
            cols = self._avail[region] = np.array(list(range(self.n_actions)) + opts, dtype=np.int64)
        return cols

    # ------------------------------------------------------------------ options
    def _store(self, obs: np.ndarray, a: int, obs2: np.ndarray, code2: int) -> None:
        i = self.b_pos
        self.b_obs[i], self.b_act[i], self.b_next[i], self.b_code[i] = obs, a, obs2, code2
        self.b_pos = (i + 1) % len(self.b_obs)
        self.b_size = min(self.b_size + 1, len(self.b_obs))

    def train_options(self) -> None:
        """One DDQN step of Q(s, c, ·) on hindsight-relabelled transitions (reward eq. 7.14)."""
        cfg, n = self.cfg, len(self.centroids)
        if self.b_size < cfg.learning_starts or n < 2:
            return
        idx = self.rng.integers(self.b_size, size=cfg.batch_size)
        reached = self.regions(self.b_code[idx], self.b_next[idx])
        goal = np.where(self.rng.random(len(idx)) < 0.5, reached, self.rng.integers(n, size=len(idx)))
        cent = np.stack(self.centroids)[goal]
        r = torch.as_tensor(centroid_reward(reached, goal))
        done = torch.as_tensor((reached == goal).astype(np.float32))
        x = torch.as_tensor(np.concatenate([self.b_obs[idx], cent], 1))
        x2 = torch.as_tensor(np.concatenate([self.b_next[idx], cent], 1))
        q_all = self.gq(torch.cat([x, x2]))
        with torch.no_grad():
            y = ddqn_target(q_all[len(idx):], self.gq_target(x2), r, done, cfg.gamma)
        q_sa = q_all[: len(idx)].gather(1, torch.as_tensor(self.b_act[idx])[:, None]).squeeze(1)
        loss = torch.nn.functional.huber_loss(q_sa, y)
        self.gq_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.gq_opt.step()
        soft_update(self.gq_target, self.gq, cfg.tau)

    @torch.no_grad()
    def option_action(self, obs: np.ndarray, target: int) -> int:
        x = torch.as_tensor(np.concatenate([obs, self.centroids[target]])[None].astype(np.float32))
        return int(self.gq(x).argmax(1)[0])

    # ------------------------------------------------------------------ SMDP Q-learning
    def _choose(self, code: int, region: int, greedy: bool) -> int:
        cols = self.available(region)
        if not greedy and self.rng.random() < self.eps:
            return int(cols[self.rng.integers(len(cols))])
        return int(cols[greedy_random_ties(self.q[code, cols], self.rng)])

    def _target(self, code: int, region: int) -> float:
        return float(self.q[code, self.available(region)].max())

    def learn(self, env: Any, steps: int, on_episode: Any = None, *, seed: int = 0) -> None:
        cfg, g, lr = self.cfg, self.cfg.q_gamma, self.cfg.q_lr
        obs, info = env.reset(seed=seed)
        code = int(env.encode(info["state"]))
        self.maybe_centroid(obs)
        region = self.region(code, obs)
        episode = [obs]
        col, start, ret, disc, t_opt, ep_ret = None, None, 0.0, 1.0, 0, 0.0
        for step in range(1, steps + 1):
            if col is None:
                col, start, ret, disc, t_opt = self._choose(code, region, False), code, 0.0, 1.0, 0
            k = col - self.n_actions
            a = col if k < 0 else self.option_action(obs, self.opt_dst[k])
            obs2, r, term, trunc, info = env.step(a)
            code2 = int(env.encode(info["state"]))
            episode.append(obs2)
            self.maybe_centroid(obs2)
            region2 = self.region(code2, obs2)
            if region2 != region:
                self._link(region, region2)
            self._store(obs, a, obs2, code2)
            self.train_options()
            boot = 0.0 if term else g * self._target(code2, region2)
            if k >= 0:  # intra-option update of the primitive action taken
                self.q[code, a] += lr * (r + boot - self.q[code, a])
            ret += disc * r
            disc *= g
            t_opt += 1
            ep_ret += r
            self.eps = max(cfg.eps_min, self.eps * cfg.eps_decay)
            ended = k < 0 or region2 == self.opt_dst[k] or t_opt >= cfg.option_steps or term or trunc
            if ended:
                cont = 0.0 if term else disc * self._target(code2, region2)
                self.q[start, col] += lr * (ret + cont - self.q[start, col])
                col = None
            obs, code, region = obs2, code2, region2
            if term or trunc:
                self.mad.add_episode(np.stack(episode))
                self.mad.train(cfg.mad_updates)
                self.trained = True
                self._refresh()
                if on_episode is not None:
                    on_episode(step, ep_ret, len(episode) - 1)
                obs, info = env.reset()
                code = int(env.encode(info["state"]))
                region = self.region(code, obs)
                episode, col, ep_ret = [obs], None, 0.0

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        """The greedy SMDP policy: (return, primitive steps). A column runs until its option reaches its
        region (a primitive action: one step) or ``option_steps`` pass."""
        run: dict[str, int] = {}  # the running column, its option (< 0: a primitive action) and its steps

        def act(obs: np.ndarray, info: dict) -> int:
            code = int(env.encode(info["state"]))
            if run and (run["k"] < 0 or self.region(code, obs) == self.opt_dst[run["k"]] or run["t"] >= self.cfg.option_steps):
                run.clear()
            if not run:
                col = self._choose(code, self.region(code, obs), True)
                run.update(col=col, k=col - self.n_actions, t=0)
            run["t"] += 1
            return run["col"] if run["k"] < 0 else self.option_action(obs, self.opt_dst[run["k"]])

        return run_episode(env, act, seed)

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [{"id": i, "centroid": c.tolist()} for i, c in enumerate(self.centroids)],
                "options": [{"id": k, "from": s, "to": d} for k, (s, d) in enumerate(zip(self.opt_src, self.opt_dst))],
                "edges": sorted([[s, d] for s, d in zip(self.opt_src, self.opt_dst)])}
