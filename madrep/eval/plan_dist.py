"""``madrep eval plan-dist``: Plan-Dist (thesis Algorithm 8.1), model-predictive control in latent space.

At every step N action sequences of length H are sampled, all N rollouts are unrolled at once in
latent space with ρ_ζ from z_0 = φ(s), scored by −Σ_t d(z_t, z_goal), and the first action of the
best is applied. Box actions are discretised into K bins per dimension.

This module also holds the goal-reaching episode runner and metrics shared by ``eval gcsl`` and
``eval compare``: success rate, final true distance to the goal (cell L1 on grids, Euclidean
otherwise), path length and return.
"""
from __future__ import annotations

import itertools
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from madrep.envs.goal_tasks import BASE_TASKS
from madrep.errors import BadInput
from madrep.models.dynamics import FusedActionStep, Scratch, unroll
from madrep.train.dynamics import ActionSpec, DynamicsRun, Latent, load_dynamics, open_embedding

# Plain gymnasium ids map to the goal tasks of §8.2.1 (same dynamics and reward, plus the goal state).
GOAL_ALIASES = {base: goal for goal, base in BASE_TASKS.items()} | {
    "CartPole-v1": "CartPoleGoal-v0", "Pendulum-v0": "PendulumGoal-v0",
    "FetchReach": "FetchReachGoal-v0", "FetchReach-v4": "FetchReachGoal-v0",
}
SUCCESS_RADIUS = 0.1  # success on goal tasks whose termination is not the goal (Euclidean, obs space)


@dataclass
class PlanDistConfig:
    """Plan-Dist (Algorithm 8.1). For sampled sequences a_{0:H−1} ~ U(A^H), n = 1..N:

        z_0 = φ_θ(s),  z_{t+1} = ρ_ζ(z_t, a_t),  r(a_{0:H−1}) = −Σ_{t=0}^{H} d(z_t, z_goal)
        act a*_0 of argmax_n r,  replan at every step.
    """

    n_sequences: int = 1024  # N
    horizon: int = 10  # H
    bins: int = 5  # K bins per box-action dimension
    episodes: int = 20
    seed: int = 0

    def to_dict(self) -> dict:
        return asdict(self)


# ---------------------------------------------------------------------------- environments
def make_goal_env(env_id: str, **kwargs: Any) -> gym.Env:
    """A goal-reaching env: a madrep id (grid worlds, goal tasks) or a classic-control / FetchReach alias."""
    import madrep.envs as menvs

    name = env_id.split("/", 1)[1] if env_id.startswith("madrep/") else env_id
    return menvs.make(GOAL_ALIASES.get(name, name), **kwargs)


def max_episode_steps(env: gym.Env) -> int:
    steps = getattr(env.spec, "max_episode_steps", None) if env.spec is not None else None
    return int(steps or getattr(env.unwrapped, "max_steps", 0) or 1000)


def is_grid(env: gym.Env) -> bool:
    from madrep.envs.grid import GridWorld

    return isinstance(env.unwrapped, GridWorld)


def true_distance(env: gym.Env, obs: np.ndarray, info: dict[str, Any], goal: np.ndarray) -> float:
    """The env's own distance to the goal: cell L1 on grids (the MAD of open grids), else Euclidean."""
    if is_grid(env):
        g = env.unwrapped.goal
        return float(abs(int(info["state"][0]) - g[0]) + abs(int(info["state"][1]) - g[1]))
    if "goal_distance" in info:
        return float(info["goal_distance"])
    return float(np.linalg.norm(np.asarray(obs, np.float64).ravel() - np.asarray(goal, np.float64).ravel()))


def reached(env: gym.Env, terminated: bool, info: dict[str, Any], distance: float) -> bool:
    """Goal reached: ``info["is_success"]``; termination on grids, MountainCar and Acrobot (their goal
    ends the episode); else final distance <= SUCCESS_RADIUS."""
    from gymnasium.envs.classic_control import AcrobotEnv, MountainCarEnv

    if "is_success" in info:
        return bool(info["is_success"])
    if is_grid(env) or isinstance(env.unwrapped, (MountainCarEnv, AcrobotEnv)):
        return bool(terminated)
    return distance <= SUCCESS_RADIUS


# ---------------------------------------------------------------------------- the episode runner
@dataclass
class Episode:
    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    goal: np.ndarray
    success: bool
    final_distance: float
    path_length: int

    @property
    def ret(self) -> float:
        return float(self.rewards.sum())


# act(obs (B, ...), goal (B, ...), remaining steps (B,)) -> actions (B, ...)
Actor = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def run_goal_episodes(env_fn: Callable[[], gym.Env], act: Actor, episodes: int, seed: int, *, parallel: int = 16,
                      progress: bool = False, desc: str = "episodes") -> list[Episode]:
    """Run ``episodes`` goal-reaching episodes, ``parallel`` envs in lockstep so ``act`` sees batches.

    Episode i is reset with seed ``seed + i`` (its start and goal depend only on that), the goal is
    ``info["goal"]`` (an observation-shaped goal).
    """
    from tqdm import tqdm

    out: list[Episode] = []
    bar = tqdm(total=episodes, desc=desc, disable=not progress, leave=False)
    for first in range(0, episodes, parallel):
        ids = list(range(first, min(first + parallel, episodes)))
        envs = [env_fn() for _ in ids]
        limit = max_episode_steps(envs[0])
        obs, goals, traj, acts, rews, done, last = [], [], [], [], [], [], []
        for env, i in zip(envs, ids):
            o, info = env.reset(seed=seed + i)
            if "goal" not in info:
                raise BadInput(f"env {env.spec.id if env.spec else type(env).__name__}: no info['goal'] at reset (not a goal-reaching env)")
            obs.append(o); goals.append(np.asarray(info["goal"])); traj.append([o]); acts.append([]); rews.append([])
            done.append(False); last.append((False, info))
        t = 0
        while not all(done):
            alive = [j for j, d in enumerate(done) if not d]
            a = act(np.stack([obs[j] for j in alive]), np.stack([goals[j] for j in alive]), np.full(len(alive), limit - t))
            for j, aj in zip(alive, a):
                env_action = int(aj) if isinstance(envs[j].action_space, gym.spaces.Discrete) else np.asarray(aj, np.float32)
                o, r, term, trunc, info = envs[j].step(env_action)
                obs[j] = o
                traj[j].append(o); acts[j].append(aj); rews[j].append(r)
                last[j] = (term, info)
                if term or trunc:
                    done[j] = True
            t += 1
        for j, env in enumerate(envs):
            term, info = last[j]
            dist = true_distance(env, obs[j], info, goals[j])
            out.append(Episode(np.stack(traj[j]), np.asarray(acts[j]), np.asarray(rews[j], np.float64), goals[j],
                               reached(env, bool(term), info, dist), dist, len(acts[j])))
            env.close()
        bar.update(len(ids))
    bar.close()
    return out


def goal_metrics(episodes: list[Episode]) -> dict[str, float]:
    """Aggregated goal-reaching metrics (flat, snake_case)."""
    fd = np.array([e.final_distance for e in episodes])
    pl = np.array([e.path_length for e in episodes], dtype=np.float64)
    ret = np.array([e.ret for e in episodes])
    ok = np.array([e.success for e in episodes], dtype=np.float64)
    return {
        "n_episodes": len(episodes),
        "success_rate": float(ok.mean()),
        "mean_final_distance": float(fd.mean()), "std_final_distance": float(fd.std()),
        "mean_path_length": float(pl.mean()), "std_path_length": float(pl.std()),
        "mean_path_length_success": float(pl[ok > 0].mean()) if ok.any() else None,
        "mean_return": float(ret.mean()), "std_return": float(ret.std()),
    }


def per_episode(episodes: list[Episode]) -> list[dict[str, Any]]:
    return [{"episode": i, "success": e.success, "final_distance": e.final_distance, "path_length": e.path_length,
             "return": e.ret, "goal": np.asarray(e.goal).ravel().tolist()} for i, e in enumerate(episodes)]


def format_metrics(rows: dict[str, dict[str, float]]) -> str:
    """Aligned table, one row per method."""
    cols = [("method", None), ("episodes", "n_episodes"), ("success_rate", "success_rate"),
            ("final_distance", "mean_final_distance"), ("path_length", "mean_path_length"), ("return", "mean_return")]
    table = [[c for c, _ in cols]]
    for name, m in rows.items():
        cells = [name]
        for _, key in cols[1:]:
            v = m.get(key)
            cells.append("-" if v is None or (isinstance(v, float) and np.isnan(v)) else (f"{v:d}" if isinstance(v, int) else f"{v:.3f}"))
        table.append(cells)
    w = [max(len(r[c]) for r in table) for c in range(len(cols))]
    return "\n".join("  ".join(v.ljust(w[c]) if c == 0 else v.rjust(w[c]) for c, v in enumerate(r)) for r in table)


def save_episodes(episodes: list[Episode], metrics: dict[str, Any], out_dir: str | os.PathLike, title: str,
                  env: gym.Env | None = None) -> list[Path]:
    """Write trajectories (``trajectories.npz``, ``episodes.json``) and plots into ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from madrep.eval.plots import save_png
    from madrep.atomic import atomic_path, write_json

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lengths = np.array([len(e.observations) for e in episodes])
    with atomic_path(out / "trajectories.npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez_compressed(f, observations=np.concatenate([e.observations for e in episodes]).astype(np.float32),
                                obs_offsets=np.concatenate([[0], np.cumsum(lengths)]),
                                actions=np.concatenate([np.asarray(e.actions, np.float32).reshape(len(e.actions), -1) for e in episodes]),
                                goals=np.stack([np.asarray(e.goal, np.float32).ravel() for e in episodes]),
                                success=np.array([e.success for e in episodes]),
                                final_distance=np.array([e.final_distance for e in episodes]))
    write_json(out / "episodes.json", {"metrics": metrics, "episodes": per_episode(episodes)})
    paths = [out / "trajectories.npz", out / "episodes.json"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    obs_dim = episodes[0].observations.reshape(len(episodes[0].observations), -1).shape[1]
    ax = axes[0]
    if obs_dim >= 2:
        for e in episodes[:20]:
            o = e.observations.reshape(len(e.observations), -1)
            line, = ax.plot(o[:, 0], o[:, 1], lw=1, alpha=0.8)
            g = np.asarray(e.goal).ravel()
            ax.plot(g[0], g[1], marker="*", ms=10, color=line.get_color())
            ax.plot(o[0, 0], o[0, 1], marker="o", ms=4, color=line.get_color())
        ax.set_xlabel("obs[0]")
        ax.set_ylabel("obs[1]")
        if env is not None and is_grid(env):
            ax.invert_yaxis()
        ax.set_title(f"{title}: trajectories (o start, * goal)")
    ax = axes[1]
    ax.hist([e.final_distance for e in episodes], bins=20)
    ax.set_xlabel("final distance to goal")
    ax.set_ylabel("episodes")
    ax.set_title(f"success {metrics['success_rate']:.2f}, mean path {metrics['mean_path_length']:.1f}")
    fig.tight_layout()
    save_png(fig, out / "trajectories.png")
    paths.append(out / "trajectories.png")
    return paths


# ---------------------------------------------------------------------------- Plan-Dist
def discretise_actions(spec: ActionSpec, bins: int) -> np.ndarray:
    """The planner's action set: every discrete action, or the K^d grid of bin centres of a box."""
    if spec.discrete:
        return np.arange(spec.n)
    if bins < 2:
        raise BadInput(f"--bins must be >= 2, got {bins}")
    axes = [np.linspace(lo, hi, bins) for lo, hi in zip(spec.low, spec.high)]
    grid = np.array(list(itertools.product(*axes)), dtype=np.float32)
    if len(grid) > 1 << 16:
        raise BadInput(f"--bins {bins}: {len(grid)} discrete actions for a {len(spec.low)}-d box; use fewer bins")
    return grid


def plan_scores(latent: Latent, zs: torch.Tensor, z_goal: torch.Tensor) -> torch.Tensor:
    """r = −Σ_{t=0}^{H} d(z_t, z_goal) of every rollout (Algorithm 8.1, lines 10–14); zs (..., H+1, D)."""
    return -latent.distance(zs, z_goal.unsqueeze(-2)).sum(-1)


@dataclass
class PlanDist:
    """Algorithm 8.1 over a frozen embedding φ_θ and transition model ρ_ζ, batched over episodes."""

    latent: Latent
    dynamics: DynamicsRun
    config: PlanDistConfig = field(default_factory=PlanDistConfig)
    rows_per_pass: int = 2048  # sequences scored per prefix-tree pass (a speed knob, not part of the algorithm)

    def __post_init__(self) -> None:
        self.actions = discretise_actions(self.dynamics.action_spec, self.config.bins)
        a = torch.as_tensor(self.actions)
        self.action_feats = self.dynamics.model.encode_action(a)  # (M, action_dim), encoded once
        self.step = FusedActionStep(self.dynamics.model, self.action_feats)
        self.gen = torch.Generator().manual_seed(int(self.config.seed))
        self._scratch = Scratch()  # the latents of every tree node

    @torch.no_grad()
    def plan(self, z: torch.Tensor, z_goal: torch.Tensor) -> np.ndarray:
        """First action of the best of N sampled sequences, for each of B states: z, z_goal (B, D)."""
        B = len(z)
        N, H = self.config.n_sequences, self.config.horizon
        idx = torch.randint(len(self.actions), (B * N, H), generator=self.gen)
        per = max(1, self.rows_per_pass // N)  # episodes per tree pass: small passes stay in cache
        scores = torch.cat([self.tree_scores(z[b:b + per], z_goal[b:b + per], idx[b * N:(b + per) * N])
                            for b in range(0, B, per)])
        best = scores.reshape(B, N).argmax(dim=1)
        return self.actions[idx.reshape(B, N, H)[torch.arange(B), best, 0].numpy()]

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
        ep = torch.arange(B).repeat_interleave(n // B)
        code, k, cap = ep.clone(), 0, (1 << 62) // max(B, 1)
        while k < H and M ** (k + 1) <= cap:  # sort key: (episode, a_0..a_{k-1}) for the deepest k fitting int64
            code, k = code * M + idx[:, k], k + 1
        order = torch.argsort(code)
        seq, ep = idx.index_select(0, order), ep.index_select(0, order)
        # new[i, t]: row i starts a new depth-t node (its prefix a_0..a_{t-1} differs from row i-1's)
        new = torch.ones(n, H + 1, dtype=torch.bool)
        new[1:, 0] = ep[1:] != ep[:-1]
        new[1:, 1:] = seq[1:] != seq[:-1]
        new = new.cumsum(1, dtype=torch.int32) > 0
        node_of = new.cumsum(0) - 1  # (n, H+1): each row's node at every depth (depth 0: its episode's z)
        counts = new.sum(0).tolist()
        offsets = [0, *itertools.accumulate(counts)]
        node_of += torch.tensor(offsets[:-1])  # ... as an index into all nodes, depth after depth
        t_of, row = new[:, 1:].t().nonzero().unbind(1)  # the nodes below the roots, depth-major
        act = seq[row, t_of].split(counts[1:])
        parent = node_of[row, t_of].split(counts[1:])
        goal_of = torch.cat([torch.arange(B), ep[row]]) if B > 1 else None
        nodes = self._scratch("nodes", offsets[-1], z.shape[1])
        nodes[:B] = z
        for t in range(H):  # depth t+1 from depth t, one batched ρ_ζ pass
            # one child per node (as deep in the tree) means parent[t] is the previous depth, in order
            prev = nodes[offsets[t]:offsets[t + 1]] if counts[t + 1] == counts[t] else nodes.index_select(0, parent[t])
            self.step(prev, act[t], out=nodes[offsets[t + 1]:offsets[t + 2]])
        d = torch.cat([self.latent.distance(nodes[a:a + 1024], z_goal if goal_of is None else z_goal.index_select(0, goal_of[a:a + 1024]))
                       for a in range(0, offsets[-1], 1024)])  # in chunks: megabyte temporaries cost page faults
        scores = -d[node_of].sum(1)
        out = torch.empty(n)
        out[order] = scores
        return out

    @torch.no_grad()
    def reference_scores(self, z: torch.Tensor, z_goal: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
        """The same scores by unrolling every sequence separately (Algorithm 8.1 as written)."""
        N = len(idx) // len(z)
        zs = unroll(self.dynamics.model, z.repeat_interleave(N, dim=0), self.action_feats[idx])
        return plan_scores(self.latent, zs, z_goal.repeat_interleave(N, dim=0))

    def act(self, obs: np.ndarray, goal: np.ndarray, remaining: np.ndarray | None = None) -> np.ndarray:
        return self.plan(self.latent.embed(obs), self.latent.embed(goal))


def load_planner(embedding_run: str | os.PathLike, dynamics_run: str | os.PathLike,
                 config: PlanDistConfig | None = None) -> PlanDist:
    """Plan-Dist from run directories; refuses a dynamics run trained on another embedding."""
    latent = open_embedding(embedding_run)
    dyn = load_dynamics(dynamics_run)
    dyn.check_embedding(latent)
    return PlanDist(latent, dyn, config or PlanDistConfig())


def evaluate_plan_dist(embedding_run: str | os.PathLike, dynamics_run: str | os.PathLike, env_id: str,
                       config: PlanDistConfig | None = None, *, env_kwargs: dict[str, Any] | None = None,
                       plots: str | os.PathLike | None = None, report: str | os.PathLike | None = None,
                       threads: int | None = 1, progress: bool = False) -> dict[str, Any]:
    """Run Plan-Dist on ``env_id`` for ``config.episodes`` goal episodes; return (and optionally write) metrics."""
    from madrep.atomic import write_json
    from madrep.runs import check_obs_shape, seed_everything, set_threads

    cfg = config or PlanDistConfig()
    if cfg.n_sequences < 1 or cfg.horizon < 1 or cfg.episodes < 1:
        raise BadInput(f"--n-sequences, --horizon and --episodes must be >= 1 (got {cfg.n_sequences}, {cfg.horizon}, {cfg.episodes})")
    set_threads(threads)
    seed_everything(cfg.seed)
    planner = load_planner(embedding_run, dynamics_run, cfg)
    env_fn = lambda: make_goal_env(env_id, **(env_kwargs or {}))  # noqa: E731
    probe = env_fn()
    check_obs_shape(probe.observation_space.shape, planner.dynamics.obs_shape, f"--env {env_id}", str(dynamics_run))
    planner.dynamics.action_spec.check_env(probe.action_space, f"{dynamics_run}")
    episodes = run_goal_episodes(env_fn, planner.act, cfg.episodes, cfg.seed, progress=progress, desc="plan-dist")
    metrics = {"method": "plan-dist", "env_id": env_id, **goal_metrics(episodes), "n_sequences": cfg.n_sequences,
               "horizon": cfg.horizon, "seed": cfg.seed}
    if plots is not None:
        save_episodes(episodes, metrics, plots, "Plan-Dist", probe)
    probe.close()
    if report is not None:
        write_json(report, {**metrics, "episodes": per_episode(episodes)})
    return {**metrics, "_episodes": episodes}
