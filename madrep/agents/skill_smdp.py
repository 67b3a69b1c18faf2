"""Skill-SMDP (thesis §7.2.1, §7.4): SMDP Q-learning over A ∪ O with MAD-centroid options, all learned online.

* d_MAD: a Wide-Norm MAD network (``online_mad.OnlineMAD``) trained with loss 7.11 on the growing dataset D of
  the agent's own trajectories (pairs on one trajectory, d_TD = j − i), one round of ``mad_updates`` steps at
  the end of the episode in which ``train_every`` env steps have passed (1: after every episode, Alg. 7.1).
* Centroids C (Algorithm 7.1): s' joins C when d_MAD(c, s') > d_t for every c in C; the initial state is the
  first centroid. d_t is ``threshold`` learned one-step lengths (``threshold_unit`` step: the mean learned
  d_MAD(s_t, s_t+1), re-measured each round; loss 7.11 on random-walk data overestimates MAD) or raw units.
  "Refine C" after each round (``refine``): 'add' (visited states now farther than d_t join C) or 'farthest'
  (earlier centroids kept while d_t apart, then farthest-first traversal of the visited states; O re-derived).
  g(s, C) = argmin_c d_MAD(c, s) (eq. 7.13), tabled per state id.
* Options o_{c,c'} for every region transition c -> c' seen; they share one centroid-conditioned DDQN
  Q(s, c', ·) (numpy, radial-basis features of s and c') trained each round with hindsight goals (half the
  goal the transition reached, half uniform over C) and reward eq. 7.14. ``option_goal`` region: 0 when
  g(s', C) = c' (the thesis); centroid: 0 on the centroid state c' itself (goal region → its centroid). An
  option ends at its goal or after ``option_steps`` steps. Its greedy actions are tabled per (state id, c').
* SMDP Q-learning on the tabular states over A ∪ O_{g(s)} (``smdp_q_update``):
  Q(s, o) ← Q(s, o) + α [R + γ^τ max_{b ∈ A ∪ O_{g(s')}} Q(s', b) − Q(s, o)], R = Σ_i γ^i r_i; every
  primitive step inside an option also updates Q(s, a) (one-step Q-learning, intra-option); ``intra_option`` all: every
  env step also updates every option whose policy takes that action there (``intra_option.intra_option_q_update``).
  ``q_replay``: minibatches of stored transitions replayed through the same one-step / intra-option update each round.
  ε-greedy with ε ← ε·0.9995 after every env step, as FLAT; while learning, ties go to the column whose target region
  has seen the fewest env steps (``smdp_ties`` visits; random: the thesis); the final greedy policy breaks them at random.
"""
from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import torch
from torch import nn

from madrep.agents.common import Boundary, ObsScale, mlp, run_episode, seeded
from madrep.agents.numpy_q import NumpyDDQN, NumpyMLP
from madrep.agents.common import greedy_fewest_ties, greedy_random_ties
from madrep.agents.intra_option import IntraOptionLearning
from madrep.agents.online_mad import OnlineMAD
from madrep.models.encoders import InputFeatures

MAX_OPTIONS = 512
MAX_CENTROIDS = 256


def centroid_reward(next_region: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Eq. 7.14: r(s, a, s', c) = 0 if g(s', C) = c, −1 otherwise."""
    return np.where(np.asarray(next_region) == np.asarray(goal), 0.0, -1.0).astype(np.float32)


def smdp_q_update(q: np.ndarray, s: int, col: int, ret: float, discount: float, v_next: float, lr: float) -> float:
    """SMDP Q-learning (§7.2.1; Sutton, Precup & Singh 1999): Q(s, o) ← Q(s, o) + α [R + γ^τ max_b Q(s', b) − Q(s, o)],
    R = Σ_{i<τ} γ^i r_i the option's discounted return, ``discount`` = γ^τ, ``v_next`` = max_b Q(s', b) (0 at a
    terminal state); a primitive action is the τ = 1 case. Returns the TD error."""
    td = ret + discount * v_next - q[s, col]
    q[s, col] += lr * td
    return float(td)


class SkillSMDP(IntraOptionLearning):
    """Online MAD, online centroids, centroid-conditioned DDQN options and SMDP Q-learning over A ∪ O.

    The world is tabular, so everything a step needs is a table lookup: d_MAD(c, s) and g(s, C) per
    state id (recomputed for every visited state after each retraining of d_MAD, and for a new
    state or a new centroid when it appears) and the options' greedy action per (state id, target
    centroid) (recomputed after each training round of the option network).
    """

    def __init__(self, env: Any, cfg: Any, seed: int) -> None:
        self.env, self.cfg = env, cfg
        self.n_actions = int(env.action_space.n)
        sp = env.observation_space
        self.obs_dim, n_codes = int(np.prod(sp.shape)), int(env.n_codes)
        self.mad = OnlineMAD(sp, cfg.steps + cfg.steps // 2 + 1000, cfg, seed)
        self.q = np.zeros((n_codes, self.n_actions + MAX_OPTIONS))
        self.rng = np.random.default_rng([seed, 13])
        self.eps = 1.0
        self.trained = False  # no centroid but the first before d_MAD has been trained once
        self.unit = 1.0  # the learned length of one step (--distance-threshold-unit step), re-measured after each retraining
        self.centroids: list[np.ndarray] = []
        self.cent_code: list[int] = []  # state id of each centroid
        # per state id: its observation, whether visited, d_MAD to each centroid, g(s, C), option actions per target
        self.code_obs = np.zeros((n_codes, self.obs_dim), np.float32)
        self.seen = np.zeros(n_codes, bool)
        self.code_steps = np.zeros(n_codes)  # env steps that ended in each state id (--smdp-ties visits)
        self.order: list[int] = []  # state ids in first-visit order (the order Refine C sweeps them)
        self.dist = np.full((MAX_CENTROIDS, n_codes), np.inf)
        self.dmin = np.full(n_codes, np.inf)
        self.region_of = np.zeros(n_codes, np.int64)
        self.pi = np.zeros((n_codes, MAX_CENTROIDS), np.int64)
        self.z: torch.Tensor | None = None  # embeddings of the visited state ids (rows by code)
        self.zc: torch.Tensor | None = None
        self.opt_src: list[int] = []
        self.opt_dst: list[int] = []
        self.pairs: dict[tuple[int, int], int] = {}
        self._avail: dict[int, np.ndarray] = {}
        lo, hi = np.ravel(sp.low).astype(np.float32), np.ravel(sp.high).astype(np.float32)
        scale = ObsScale(lo, hi)
        self.features: nn.Module = scale  # fixed input map of one observation; the option network sees features(s) ++ features(c)
        if cfg.option_bins > 1:  # radial-basis features over the observation box (the encoders' InputFeatures)
            self.features = InputFeatures(torch.as_tensor(lo), torch.as_tensor(hi), scale.center, scale.scale, bins=cfg.option_bins)
        n_feat = int(self.features(torch.zeros(1, self.obs_dim)).shape[1])
        self.code_feat = np.zeros((n_codes, n_feat), np.float32)  # features per state id, computed once at the first visit
        with seeded(seed + 1):  # torch's initialisation, then the numpy DDQN (the same update without torch's per-op overhead)
            layers = [m for m in mlp(2 * n_feat, tuple(cfg.hidden), self.n_actions) if isinstance(m, nn.Linear)]
        weights = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in layers]
        ddqn_cfg = SimpleNamespace(gamma=cfg.gamma, lr=cfg.lr, tau=cfg.tau, huber_delta=1.0, max_grad_norm=0.0, target_update_interval=1)
        self.gq = NumpyDDQN(NumpyMLP(weights, np.zeros(2 * n_feat), np.ones(2 * n_feat)), ddqn_cfg, self.n_actions, self.rng)
        cap = cfg.buffer_size
        self.b_code, self.b_act, self.b_next = (np.zeros(cap, np.int64) for _ in range(3))
        self.b_rew, self.b_term = np.zeros(cap), np.zeros(cap, bool)
        self.b_size = self.b_pos = 0
        self.option_runs = np.zeros(2, np.int64)  # options run to their end during learning, of which reached their target region

    @classmethod
    def create(cls, env: Any, cfg: Any, seed: int) -> "SkillSMDP":
        return cls(env, cfg, seed)

    # ------------------------------------------------------------------ partition (tables per state id)
    @property
    def threshold(self) -> float:
        """d_t in the learned distance's units (``--distance-threshold`` times the learned one-step length with --distance-threshold-unit step)."""
        return float(self.cfg.threshold) * (self.unit if self.cfg.threshold_unit == "step" else 1.0)

    def _visit(self, code: int, obs: np.ndarray) -> None:
        """A state id seen for the first time: its row of every table."""
        self.seen[code] = True
        self.order.append(code)
        self.code_obs[code] = obs
        with torch.no_grad():
            self.code_feat[code] = self.features(torch.as_tensor(np.asarray(obs, np.float32).reshape(1, -1)))[0].numpy()
        z = self.mad.embed(obs)
        self.z = z if self.z is None else torch.cat([self.z, z])
        self._rows(np.array([code]), z)

    def _rows(self, codes: np.ndarray, z: torch.Tensor) -> None:
        n = len(self.centroids)
        if n:
            self.dist[:n, codes] = self.mad.distances(self.zc, z)
            self.dmin[codes] = self.dist[:n, codes].min(0)
            self.region_of[codes] = self.dist[:n, codes].argmin(0)  # eq. 7.13: the first nearest centroid
            self.pi[codes, :n] = self._greedy_options(codes, np.arange(n))

    def _refresh(self) -> None:
        """After retraining d_MAD: embeddings, distances and regions of every visited state; Refine C."""
        codes = np.array(self.order)
        self.z = self.mad.embed(self.code_obs[codes])
        self.zc = self.mad.embed(np.stack(self.centroids))
        if self.cfg.threshold_unit == "step":
            self.unit = self.mad.one_step()
        self._rows(codes, self.z)
        if self.cfg.refine == "farthest":
            self._rechoose(codes)
        elif self.cfg.refine == "add":  # Alg. 7.1 "Refine C": the visited states still farther than d_t from every centroid join C
            while len(self.centroids) < MAX_CENTROIDS:
                far = np.flatnonzero(self.dmin[codes] > self.threshold)
                if len(far) == 0:
                    break
                self._add_centroid(int(codes[far[0]]))

    def _rechoose(self, codes: np.ndarray) -> None:
        """Refine C under the retrained d_MAD: the earlier centroids, in order, stay when farther than d_t from the ones
        kept; then farthest-first traversal (Gonzalez 1985): the visited state farthest from C joins it until every one
        is within d_t. The option set O is re-derived from the stored transitions' region changes; options whose two
        centroid states persist keep their Q values."""
        na, n0 = self.n_actions, len(self.opt_src)
        old = {(self.cent_code[a], self.cent_code[b]): k for (a, b), k in self.pairs.items()}
        old_q = self.q[:, na : na + n0].copy()
        pos = np.full(len(self.seen), -1)
        pos[codes] = np.arange(len(codes))
        new, rows = [], []
        dmin = np.full(len(codes), np.inf)
        for i, c in enumerate(self.cent_code):  # the earlier centroids first, in order, each kept when farther than d_t from the kept ones
            if not new or dmin[pos[c]] > self.threshold:
                new.append(c)
                rows.append(self.dist[i, codes].copy())  # fresh: _rows ran on the retrained d_MAD
                dmin = np.minimum(dmin, rows[-1])
        while len(new) < MAX_CENTROIDS and dmin.max() > self.threshold:
            c = int(codes[dmin.argmax()])
            new.append(c)
            rows.append(self.mad.distances(self.mad.embed(self.code_obs[c]), self.z)[0])
            dmin = np.minimum(dmin, rows[-1])
        n, d = len(new), np.stack(rows)
        self.cent_code, self.centroids = new, [self.code_obs[c].copy() for c in new]
        self.zc = self.mad.embed(self.code_obs[np.array(new)])
        self.dist[:n, codes], self.dmin[codes], self.region_of[codes] = d, dmin, d.argmin(0)
        src, dst = self.region_of[self.b_code[: self.b_size]], self.region_of[self.b_next[: self.b_size]]
        moved = src != dst
        pairs = np.unique(np.stack([src[moved], dst[moved]], 1), axis=0)[:MAX_OPTIONS] if moved.any() else np.zeros((0, 2), np.int64)
        self.q[:, na:] = 0.0
        self.pairs, self.opt_src, self.opt_dst = {}, [], []
        self._avail.clear()
        for a, b in pairs.tolist():
            k = self.pairs[(a, b)] = len(self.opt_src)
            self.opt_src.append(a)
            self.opt_dst.append(b)
            j = old.get((new[a], new[b]))
            if j is not None:
                self.q[:, na + k] = old_q[:, j]
        self.pi[codes, :n] = self._greedy_options(codes, np.arange(n))

    def _add_centroid(self, code: int) -> None:
        n = len(self.centroids)
        self.centroids.append(self.code_obs[code].copy())
        self.cent_code.append(code)
        zc = self.mad.embed(self.code_obs[code])
        self.zc = zc if self.zc is None else torch.cat([self.zc, zc])
        codes = np.array(self.order)
        d = self.mad.distances(zc, self.z)[0]
        self.dist[n, codes] = d
        self.region_of[codes] = np.where(d < self.dmin[codes], n, self.region_of[codes])
        self.dmin[codes] = np.minimum(self.dmin[codes], d)
        self.pi[codes, n] = self._greedy_options(codes, np.array([n]))[:, 0]

    def maybe_centroid(self, code: int) -> None:
        """Algorithm 7.1: s joins C when d_MAD(c, s) > d_t for every centroid c (the first state always)."""
        if len(self.centroids) < MAX_CENTROIDS and (not self.centroids or (self.trained and self.dmin[code] > self.threshold)):
            self._add_centroid(code)

    def regions(self, codes: np.ndarray) -> np.ndarray:
        """g(s, C) (eq. 7.13) of visited state ids."""
        return self.region_of[np.asarray(codes)]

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
    def reached(self, k: int, code: int, region: int) -> bool:
        """Whether option k = o_{c,c'} has reached its goal: the region c' (§7.2.1, β(s) = 1 iff g(s, C) = c'), or
        with ``--option-goal centroid`` the centroid state c' itself."""
        c2 = self.opt_dst[k]
        return code == self.cent_code[c2] if self.cfg.option_goal == "centroid" else region == c2

    def _greedy_options(self, codes: np.ndarray, targets: np.ndarray) -> np.ndarray:
        """argmax_a Q(s, c, a) of the option network for every (state id, target centroid): (len(codes), len(targets))."""
        goal = np.tile(np.asarray(targets), len(codes))
        return self.gq.q_values(self.option_input(np.repeat(codes, len(targets)), goal)).argmax(1).reshape(len(codes), len(targets))

    def option_input(self, codes: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """The option network's input for states ``codes`` and target centroids ``goal``: features(s) ++ features(c)."""
        return np.concatenate([self.code_feat[codes], self.code_feat[np.asarray(self.cent_code)[goal]]], 1)

    def train_options(self, updates: int) -> None:
        """``updates`` DDQN steps of Q(s, c, ·) on hindsight-relabelled transitions (reward eq. 7.14), then
        the option policies' table."""
        cfg, n = self.cfg, len(self.centroids)
        if self.b_size < cfg.learning_starts or n < 2:
            return
        cent_code = np.asarray(self.cent_code)
        which = np.full(len(self.seen), -1)
        which[cent_code] = np.arange(n)  # the centroid a state id is, -1 for the others
        hits = np.flatnonzero(which[self.b_next[: self.b_size]] >= 0) if cfg.option_goal == "centroid" else np.zeros(0, np.int64)
        m = cfg.option_batch // 4 if len(hits) else 0
        for _ in range(updates):
            idx = self.rng.integers(self.b_size, size=cfg.option_batch)
            idx[:m] = hits[self.rng.integers(len(hits), size=m)] if m else idx[:m]
            code, code2 = self.b_code[idx], self.b_next[idx]
            reached = self.region_of[code2]
            if cfg.option_goal == "centroid":  # hindsight goal: the centroid s' is, else its region's; success only on c' itself
                reached = np.where(which[code2] >= 0, which[code2], reached)
            goal = np.where(self.rng.random(len(idx)) < 0.5, reached, self.rng.integers(n, size=len(idx)))
            if cfg.option_goal == "centroid":
                reached = np.where(code2 == cent_code[goal], goal, -1)
            self.gq.update({"obs": self.option_input(code, goal), "next_obs": self.option_input(code2, goal), "actions": self.b_act[idx],
                            "rewards": centroid_reward(reached, goal), "terminated": (reached == goal).astype(np.float32)})
        codes = np.array(self.order)
        self.pi[codes, :n] = self._greedy_options(codes, np.arange(n))

    # ------------------------------------------------------------------ SMDP Q-learning
    def _choose(self, code: int, region: int, greedy: bool) -> int:
        cols = self.available(region)
        if not greedy and self.rng.random() < self.eps:
            return int(cols[self.rng.integers(len(cols))])
        if greedy or self.cfg.smdp_ties == "random":
            return int(cols[greedy_random_ties(self.q[code, cols], self.rng)])
        def steps_in_target(best: np.ndarray) -> np.ndarray:  # a primitive's target: its own region
            steps = np.bincount(self.region_of[self.seen], weights=self.code_steps[self.seen], minlength=len(self.centroids))
            k = cols[best] - self.n_actions
            return steps[np.where(k < 0, region, np.asarray(self.opt_dst + [0], np.int64)[np.maximum(k, 0)])]

        return int(cols[greedy_fewest_ties(self.q[code, cols], steps_in_target, self.rng)])  # --smdp-ties visits

    def _target(self, code: int, region: int) -> float:
        return float(self.q[code, self.available(region)].max())

    def _observe(self, env: Any, obs: np.ndarray, info: dict) -> int:
        code = int(env.encode(info["state"]))
        if not self.seen[code]:
            self._visit(code, obs)
        return code

    def learn(self, env: Any, steps: int, on_episode: Any = None, *, seed: int = 0, start: int = 0, boundary: Boundary | None = None) -> None:
        cfg, g, lr, na = self.cfg, self.cfg.q_gamma, self.cfg.q_lr, self.n_actions
        obs, info = env.reset(seed=seed if start == 0 else None)
        code = self._observe(env, obs, info)
        if start == 0:
            self.maybe_centroid(code)
            self.last_round = 0  # the step of the last training round (--train-every)
        region = int(self.region_of[code])
        episode = [obs]
        col, begin, ret, disc, t_opt, ep_ret = None, None, 0.0, 1.0, 0, 0.0
        for step in range(start + 1, steps + 1):
            if col is None:
                col, begin, ret, disc, t_opt = self._choose(code, region, False), code, 0.0, 1.0, 0
            k = col - na
            a = col if k < 0 else int(self.pi[code, self.opt_dst[k]])
            obs2, r, term, trunc, info = env.step(a)
            code2 = self._observe(env, obs2, info)
            self.code_steps[code2] += 1
            episode.append(obs2)
            self.maybe_centroid(code2)
            region2 = int(self.region_of[code2])
            if region2 != region:
                self._link(region, region2)
            i = self.b_pos
            self.b_code[i], self.b_act[i], self.b_next[i], self.b_rew[i], self.b_term[i] = code, a, code2, r, term
            self.b_pos, self.b_size = (i + 1) % len(self.b_code), min(self.b_size + 1, len(self.b_code))
            v2 = 0.0 if term else self._target(code2, region2)
            if cfg.intra_option == "all" and self.opt_src:  # the primitive inside an option and every option taking a in s
                self._intra(np.array([code]), np.array([a]), np.array([r]), np.array([code2]), np.array([term]), np.array([v2]), k >= 0, True)
            elif k >= 0:  # intra-option update of the primitive action taken
                smdp_q_update(self.q, code, a, r, g, v2, lr)
            ret += disc * r
            disc *= g
            t_opt += 1
            ep_ret += r
            self.eps = max(cfg.eps_min, self.eps * cfg.eps_decay)
            if k < 0 or self.reached(k, code2, region2) or t_opt >= cfg.option_steps or term or trunc:
                if k >= 0:
                    self.option_runs += (1, self.reached(k, code2, region2))
                smdp_q_update(self.q, begin, col, ret, disc, v2, lr)  # disc = γ^τ
                col = None
            obs, code, region = obs2, code2, region2
            if term or trunc:
                self.mad.add_episode(np.stack(episode))
                if step - self.last_round >= cfg.train_every:  # Alg. 7.1: train d_MAD on D, refine C; then the options
                    self.mad.train(cfg.mad_updates)
                    self.trained = True
                    self._refresh()
                    self.train_options(cfg.option_updates)
                    self.replay_q(cfg.q_replay)
                    self.last_round = step
                if on_episode is not None:
                    on_episode(step, ep_ret, len(episode) - 1)
                if boundary is not None:
                    boundary(step)
                obs, info = env.reset()
                code = self._observe(env, obs, info)
                region = int(self.region_of[code])
                episode, col, ep_ret = [obs], None, 0.0

    def greedy_episode(self, env: Any, seed: int | None = None) -> tuple[float, int]:
        """The greedy SMDP policy: (return, primitive steps). A column runs until its option reaches its
        region (a primitive action: one step) or ``option_steps`` pass."""
        run: dict[str, int] = {}  # the running column, its option (< 0: a primitive action) and its steps

        def act(obs: np.ndarray, info: dict) -> int:
            code = self._observe(env, obs, info)
            region = int(self.region_of[code])
            if run and (run["k"] < 0 or self.reached(run["k"], code, region) or run["t"] >= self.cfg.option_steps):
                run.clear()
            if not run:
                col = self._choose(code, region, True)
                run.update(col=col, k=col - self.n_actions, t=0)
            run["t"] += 1
            return run["col"] if run["k"] < 0 else int(self.pi[code, self.opt_dst[run["k"]]])

        return run_episode(env, act, seed)

    def option_graph(self) -> dict[str, Any]:
        return {"regions": [{"id": i, "centroid": c.tolist()} for i, c in enumerate(self.centroids)],
                "options": [{"id": k, "from": s, "to": d} for k, (s, d) in enumerate(zip(self.opt_src, self.opt_dst))],
                "edges": sorted([[s, d] for s, d in zip(self.opt_src, self.opt_dst)])}
