"""Plan-Dist (thesis Algorithm 8.1): model-predictive control in the latent space of a MAD embedding.

At every step N action sequences of length H are sampled, all N rollouts are unrolled at once in
latent space with rho_zeta from z_0 = phi(s), scored by -sum_t d(z_t, z_goal), and the first action of
the best is applied. Box actions are discretised into K bins per dimension (``search="bins"``), or
searched in the continuous box by random shooting or the cross-entropy method (``shooting``, ``cem``).
"""
from __future__ import annotations

import itertools
import os
from dataclasses import dataclass, field, replace

import numpy as np
import torch

from madrep.data.actions import ActionSpec
from madrep.errors import BadInput
from madrep.load import Dynamics, Embedding, load_dynamics, load_embedding
from madrep.models.dynamics import FusedActionStep, Scratch, unroll

from .configs import PlanDistConfig
from .waypoints import WaypointGraph


def discretise_actions(spec: ActionSpec, bins: int) -> np.ndarray:
    """The planner's action set: every discrete action, or the K^d grid of bin centres of a box."""
    if spec.discrete:
        return np.arange(spec.n)
    if bins < 2:
        raise BadInput(f"--action-bins must be >= 2, got {bins}")
    axes = [np.linspace(lo, hi, bins) for lo, hi in zip(spec.low, spec.high)]
    grid = np.array(list(itertools.product(*axes)), dtype=np.float32)
    if len(grid) > 1 << 16:
        raise BadInput(f"--action-bins {bins}: {len(grid)} discrete actions for a {len(spec.low)}-d box; use fewer bins")
    return grid


def plan_scores(embedding: Embedding, zs: torch.Tensor, z_goal: torch.Tensor) -> torch.Tensor:
    """r = −Σ_{t=0}^{H} d(z_t, z_goal) of every rollout (Algorithm 8.1, lines 10–14); zs (..., H+1, D)."""
    return -embedding.distance_t(zs, z_goal.unsqueeze(-2)).sum(-1)


@dataclass
class PlanDist:
    """Algorithm 8.1 over a frozen embedding φ_θ and transition model ρ_ζ, batched over episodes."""

    embedding: Embedding
    dynamics: Dynamics
    config: PlanDistConfig = field(default_factory=PlanDistConfig)
    seed: int = 0  # of the action-sequence sampler
    rows_per_pass: int = 2048  # sequences scored per prefix-tree pass (a speed knob, not part of the algorithm)
    waypoints: WaypointGraph | None = None  # aim at landmark subgoals (config.waypoints > 0)

    def __post_init__(self) -> None:
        spec = self.dynamics.action_spec
        self.device = self.embedding.device
        self.continuous = not spec.discrete and self.config.search != "bins"
        # continuous sequences are drawn on the CPU (same on any device); only their scoring moves
        self.low = torch.as_tensor(np.asarray(spec.low, np.float32)) if not spec.discrete else None
        self.high = torch.as_tensor(np.asarray(spec.high, np.float32)) if not spec.discrete else None
        if self.continuous and self.config.search == "cem" and self.config.elites > self.config.n_sequences:
            raise BadInput(f"--elites {self.config.elites}: more than --n-sequences {self.config.n_sequences}")
        self.actions = discretise_actions(spec, self.config.bins) if not self.continuous else np.zeros((1, len(spec.low)), np.float32)
        a = torch.as_tensor(self.actions).to(self.device)
        self.action_feats = self.dynamics.model.encode_action(a)  # (M, action_dim), encoded once
        self.step = FusedActionStep(self.dynamics.model, self.action_feats)
        self.gen = torch.Generator().manual_seed(int(self.seed))
        self._scratch = Scratch(self.device)  # the latents of every tree node

    @torch.no_grad()
    def plan(self, z: torch.Tensor, z_goal: torch.Tensor) -> np.ndarray:
        """First action of the best of N sampled sequences, for each of B states: z, z_goal (B, D)."""
        if self.continuous:
            return self.plan_continuous(z, z_goal)
        B = len(z)
        N, H = self.config.n_sequences, self.config.horizon
        idx = torch.randint(len(self.actions), (B * N, H), generator=self.gen).to(self.device)  # drawn on the CPU: same on any device
        per = max(1, self.rows_per_pass // N)  # episodes per tree pass: small passes stay in cache
        scores = torch.cat([self.tree_scores(z[b:b + per], z_goal[b:b + per], idx[b * N:(b + per) * N])
                            for b in range(0, B, per)])
        best = scores.reshape(B, N).argmax(dim=1)
        return self.actions[idx.reshape(B, N, H)[torch.arange(B, device=idx.device), best, 0].cpu().numpy()]

    @torch.no_grad()
    def tree_scores(self, z: torch.Tensor, z_goal: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """r of every sequence ``idx`` (B·N, H) (action-set indices; rows b·N..(b+1)·N−1 start at z[b]).

        The sequences form a prefix tree: rollouts that share a prefix share its latents (ρ_ζ is
        deterministic). Sorted lexicographically once, equal prefixes are adjacent rows, so the tree's
        nodes, parents and each row's node at every depth are found up front with a few vectorised
        ops; depth t then unrolls only its distinct prefixes in one batched pass, and the distances of
        all nodes to the goal are taken together at the end. Equal to :meth:`reference_scores`.
        """
        B, M = len(z), len(self.actions)
        n, H = idx.shape
        dev = idx.device
        ep = torch.arange(B, device=dev).repeat_interleave(n // B)
        code, k, cap = ep.clone(), 0, (1 << 62) // max(B, 1)
        while k < H and M ** (k + 1) <= cap:  # sort key: (episode, a_0..a_{k-1}) for the deepest k fitting int64
            code, k = code * M + idx[:, k], k + 1
        order = torch.argsort(code)
        seq, ep = idx.index_select(0, order), ep.index_select(0, order)
        # new[i, t]: row i starts a new depth-t node (its prefix a_0..a_{t-1} differs from row i-1's)
        new = torch.ones(n, H + 1, dtype=torch.bool, device=dev)
        new[1:, 0] = ep[1:] != ep[:-1]
        new[1:, 1:] = seq[1:] != seq[:-1]
        new = new.cumsum(1, dtype=torch.int32) > 0
        node_of = new.cumsum(0) - 1  # (n, H+1): each row's node at every depth (depth 0: its episode's z)
        counts = new.sum(0).tolist()
        offsets = [0, *itertools.accumulate(counts)]
        node_of += torch.tensor(offsets[:-1], device=dev)  # ... as an index into all nodes, depth after depth
        t_of, row = new[:, 1:].t().nonzero().unbind(1)  # the nodes below the roots, depth-major
        act = seq[row, t_of].split(counts[1:])
        parent = node_of[row, t_of].split(counts[1:])
        goal_of = torch.cat([torch.arange(B, device=dev), ep[row]]) if B > 1 else None
        nodes = self._scratch("nodes", offsets[-1], z.shape[1])
        nodes[:B] = z
        for t in range(H):  # depth t+1 from depth t, one batched ρ_ζ pass
            # one child per node (as deep in the tree) means parent[t] is the previous depth, in order
            prev = nodes[offsets[t]:offsets[t + 1]] if counts[t + 1] == counts[t] else nodes.index_select(0, parent[t])
            self.step(prev, act[t], out=nodes[offsets[t + 1]:offsets[t + 2]])
        d = torch.cat([self.embedding.distance_t(nodes[a:a + 1024], z_goal if goal_of is None else z_goal.index_select(0, goal_of[a:a + 1024]))
                       for a in range(0, offsets[-1], 1024)])  # in chunks: megabyte temporaries cost page faults
        scores = -d[node_of].sum(1)
        out = torch.empty(n, device=dev)
        out[order] = scores
        return out

    @torch.no_grad()
    def sequence_scores(self, z: torch.Tensor, z_goal: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """r of continuous sequences ``a`` (B, N, H, d) from z[b] toward z_goal[b]: (B, N)."""
        B, N, H, d = a.shape
        feats = self.dynamics.model.encode_action(a.to(z.device).reshape(B * N, H, d))
        zt = z.repeat_interleave(N, dim=0)
        zg = z_goal.repeat_interleave(N, dim=0)
        total = self.embedding.distance_t(zt, zg)
        for t in range(H):
            zt = self.dynamics.model.step_features(zt, feats[:, t])
            total = total + self.embedding.distance_t(zt, zg)
        return -total.reshape(B, N).cpu()

    @torch.no_grad()
    def plan_continuous(self, z: torch.Tensor, z_goal: torch.Tensor) -> np.ndarray:
        """Random shooting or CEM over continuous box sequences (``config.search``): first action of the best."""
        B, (N, H), d = len(z), (self.config.n_sequences, self.config.horizon), len(self.low)
        low, high = self.low, self.high
        if self.config.search == "shooting":
            a = low + (high - low) * torch.rand(B, N, H, d, generator=self.gen)
            s = self.sequence_scores(z, z_goal, a)
            return a[torch.arange(B), s.argmax(1), 0].numpy()
        mean = ((low + high) / 2).expand(B, H, d)
        std = ((high - low) / 2).expand(B, H, d)
        best_s, best_a = torch.full((B,), -float("inf")), torch.zeros(B, d)
        rows = torch.arange(B)
        for _ in range(self.config.cem_iters):
            a = torch.maximum(torch.minimum(mean[:, None] + std[:, None] * torch.randn(B, N, H, d, generator=self.gen), high), low)
            s = self.sequence_scores(z, z_goal, a)
            top = s.topk(self.config.elites, dim=1).indices  # (B, k)
            elite = a[rows[:, None], top]  # (B, k, H, d)
            mean, std = elite.mean(1), elite.std(1).clamp_min(1e-3)
            better = s[rows, top[:, 0]] > best_s
            best_s = torch.where(better, s[rows, top[:, 0]], best_s)
            best_a = torch.where(better[:, None], elite[:, 0, 0], best_a)
        return best_a.numpy()

    @torch.no_grad()
    def reference_scores(self, z: torch.Tensor, z_goal: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The same scores by unrolling every sequence separately (Algorithm 8.1 as written)."""
        N = len(idx) // len(z)
        zs = unroll(self.dynamics.model, z.repeat_interleave(N, dim=0), self.action_feats[idx])
        return plan_scores(self.embedding, zs, z_goal.repeat_interleave(N, dim=0))

    def act(self, obs: np.ndarray, goal: np.ndarray, remaining: np.ndarray | None = None) -> np.ndarray:
        z, z_goal = self.embedding.embed_t(obs), self.embedding.embed_t(goal)
        if self.waypoints is not None:
            z_goal = self.waypoints.subgoals(z, z_goal)
        return self.plan(z, z_goal)


def load_planner(embedding_run: str | os.PathLike, dynamics_run: str | os.PathLike,
                 config: PlanDistConfig | None = None, seed: int = 0, device: str = "cpu") -> PlanDist:
    """Plan-Dist from run directories, on ``device``; refuses a dynamics run trained on another embedding."""
    embedding = load_embedding(embedding_run, device)
    dyn = load_dynamics(dynamics_run, embedding.device)
    dyn.check_embedding(embedding)
    cfg = resolve_auto(config or PlanDistConfig(), embedding)
    graph = waypoint_graph(embedding, cfg, seed) if cfg.waypoints else None
    return PlanDist(embedding, dyn, cfg, seed, waypoints=graph)


AUTO_WAYPOINTS, AUTO_WAYPOINTS_MIN_STEPS = 2000, 500_000
AUTO_N_SEQUENCES, AUTO_N_SEQUENCES_WAYPOINTS = 1024, 256


def resolve_auto(cfg: PlanDistConfig, embedding: Embedding) -> PlanDistConfig:
    """``cfg`` with ``--waypoints auto`` and ``--n-sequences auto`` decided (see :class:`PlanDistConfig`).

    Waypoints come on when the embedding run's own dataset is still at hand (or ``--waypoint-data`` names
    one) and the run records at least ``AUTO_WAYPOINTS_MIN_STEPS`` transitions."""
    waypoints = cfg.waypoints
    if waypoints == -1:
        trained_on = embedding.config.get("dataset") or {}
        source = cfg.waypoint_data or str(trained_on.get("source") or "")
        big = int(trained_on.get("n_steps") or 0) >= AUTO_WAYPOINTS_MIN_STEPS
        waypoints = AUTO_WAYPOINTS if big and source and os.path.exists(source) else 0
    n = cfg.n_sequences or (AUTO_N_SEQUENCES_WAYPOINTS if waypoints else AUTO_N_SEQUENCES)
    return replace(cfg, waypoints=waypoints, n_sequences=n)


def waypoint_graph(embedding: Embedding, cfg: PlanDistConfig, seed: int = 0) -> WaypointGraph:
    """The landmark graph of ``--waypoints`` from ``--waypoint-data`` or the embedding run's own dataset."""
    from madrep.data import load_dataset
    from madrep.runs import check_obs_shape

    trained_on = embedding.config.get("dataset") or {}
    source = cfg.waypoint_data or str(trained_on.get("source") or "")
    if not source:
        raise BadInput(f"--waypoint-data: {embedding.path} records no dataset; name the dataset the landmarks come from")
    if not cfg.waypoint_data and not os.path.exists(source):
        raise BadInput(f"--waypoint-data: {embedding.path} was trained on {source}, which is gone; name a dataset")
    ds = load_dataset(source, validate=False)
    if len(ds.observations) == 0:
        raise BadInput(f"{source}: --waypoint-data: empty dataset, no observations to draw landmarks from")
    check_obs_shape(ds.obs_shape, embedding.obs_shape, source, f"embedding {embedding.path}")
    env_id, want = ds.metadata.get("env_id"), trained_on.get("env_id")
    if env_id and want and env_id != want:
        raise BadInput(f"{source}: --waypoint-data: env_id {env_id}, but embedding {embedding.path} was trained on {want} data")
    return WaypointGraph.from_observations(embedding, ds.observations, cfg.waypoints, cfg.waypoint_radius, seed)
