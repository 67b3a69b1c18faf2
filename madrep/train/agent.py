"""``train-agent``: one online agent on one grid world (or MontezumaRoom1), written as a run directory.

The run holds ``curve.csv`` (step, episode, return, length: one row per finished episode, step =
env steps so far), ``option_graph.json`` (the learned SMDP: regions, options, edges; empty for
flat agents) and ``summary.json`` (the greedy policy's return and path length at the end, wall
time and env steps per second)::

    run = train_agent("NineRooms3-v0", "runs/hrl3", AgentConfig(agent="hrl", partition="runs/part9", steps=100_000))
"""
from __future__ import annotations

import csv
import os
import time
from dataclasses import asdict
from typing import Any, Callable

import numpy as np

from madrep.agents.configs import AgentConfig, applies, set_for_another_agent, transfer_worlds
from madrep.atomic import atomic_path, write_json
from madrep.config import check_config
from madrep.errors import BadInput
from madrep.runs import RunDir, check_obs_shape, seed_everything, set_threads

KIND = "agent"
CURVE = "curve.csv"
GRAPH = "option_graph.json"


def make_world(env_id: str, env_kwargs: dict | None = None):
    """The GridWorld (or MontezumaRoom1) itself (no gym wrappers: the agents step it directly)."""
    from madrep.envs import make, provides_state

    if not provides_state(env_id):
        raise BadInput(f"--env {env_id}: the agents need a grid world or MontezumaRoom1-v0 (madrep envs list)")
    return make(env_id, **dict(env_kwargs or {})).unwrapped


def region_function(partition: str, env: Any) -> tuple[Callable[[np.ndarray, np.ndarray], int], dict[str, Any]]:
    """(obs, state) -> region: a saved partition's g (memoised per observation) or the world's known regions."""
    if partition == "known":
        if getattr(env.grid_spec, "regions", None) is None:
            raise BadInput(f"--partition known: {type(env).__name__} has no known regions")
        return (lambda obs, state: int(env.room_labels(state))), {"partition": "known"}
    from madrep.load import load_partition

    g = load_partition(partition)
    check_obs_shape(env.observation_space.shape, g.obs_shape, "--env", f"the partition {partition}")
    cache: dict[bytes, int] = {}

    def regions(obs: np.ndarray, state: np.ndarray) -> int:
        k = obs.tobytes()
        z = cache.get(k)
        if z is None:
            z = cache[k] = int(g(obs))
        return z

    return regions, {"partition": str(partition), "partition_kind": g.kind, "partition_from": g.made_from, "n_regions": g.n_regions}


def build_agent(name: str, env: Any, cfg: AgentConfig, seed: int, regions: Any = None):
    if name == "q":
        from madrep.agents.baselines import TabularQ

        return TabularQ.create(env, cfg, seed)
    if name == "ddqn-per":
        from madrep.agents.baselines import DDQNPer

        return DDQNPer.create(env, cfg, seed)
    if name in ("hrl", "hrl-transfer"):
        from madrep.agents.hrl.manager import HRLAgent

        return HRLAgent.create(env, regions, cfg, seed)
    if name in ("sil", "sil-exp"):
        from madrep.agents.sil import SILAgent

        return SILAgent.create(env, cfg, seed, bonus=cfg.count_beta if name == "sil-exp" else 0.0)
    if name == "invariant-hrl":
        from madrep.agents.hrl.invariant import InvariantHRL

        return InvariantHRL.create(env, cfg, seed)
    if name == "skill-smdp":
        from madrep.agents.skill_smdp import SkillSMDP

        return SkillSMDP.create(env, cfg, seed)
    raise BadInput(f"--agent: unknown agent {name!r}")


def shortest_path_length(env: Any, env_id: str, env_kwargs: dict | None = None) -> int | None:
    """Exact MAD from the start state to the goal of the world ``env`` (``make_world(env_id, env_kwargs)``,
    not yet reset: a reset may sample another goal); None without a fixed start and goal."""
    from madrep.envs import exact_mad

    goal = env.goal_state()
    if goal is None or env.random_start:
        return None
    graph = exact_mad(env_id, **dict(env_kwargs or {}))
    d = float(graph.mad(env.start_states()[0], goal))
    return int(d) if np.isfinite(d) else None


def train_agent(env_id: str, out: str | os.PathLike, config: AgentConfig | None = None, *, env_kwargs: dict | None = None,
                overwrite: bool = False) -> RunDir:
    """Train ``config.agent`` on ``env_id`` for ``config.steps`` env steps; write an ``agent`` run at ``out``."""
    cfg = config or AgentConfig()
    check_config(cfg)
    if cfg.agent in ("hrl", "hrl-transfer") and not cfg.partition:
        raise BadInput("--partition: hrl needs a partition run (train-partition / train-compression) or 'known'")
    if set_for_another_agent(cfg, ("transfer",)):
        raise BadInput(f"--transfer: only hrl-transfer, invariant-hrl and sil-exp transfer, not {cfg.agent}")
    set_threads(cfg.threads)
    seed_everything(cfg.seed)
    env = make_world(env_id, env_kwargs)
    regions, part_rec = (region_function(cfg.partition, env) if applies("partition", cfg.agent) else (None, {}))
    run = RunDir.create(out, kind=KIND, config=asdict(cfg), seed=cfg.seed, overwrite=overwrite,
                        extra={"env_id": env_id, "env_kwargs": env_kwargs or {}, **part_rec})
    rows: list[tuple[int, int, float, int]] = []

    def on_episode(step: int, ret: float, length: int) -> None:
        rows.append((step, len(rows), ret, length))

    agent = build_agent(cfg.agent, env, cfg, cfg.seed, regions)
    t0 = time.perf_counter()
    extra: dict[str, Any] = {}
    shape = env.observation_space.shape
    if cfg.agent == "hrl-transfer":
        extra = _transfer_phases(agent, cfg, shape, env_id)
        agent.new_task(regions)
    elif applies("transfer", cfg.agent) and transfer_worlds(cfg):
        extra = _earlier_tasks(agent, cfg, env_kwargs, shape, env_id)
    agent.learn(env, cfg.steps, on_episode, seed=cfg.seed)
    wall = time.perf_counter() - t0
    total = cfg.steps + extra.get("pretrain_steps", 0) + extra.get("task_steps", 0)
    eval_env = make_world(env_id, env_kwargs)  # the one other build: a fresh world for the evaluation (env holds the last episode)
    shortest = shortest_path_length(eval_env, env_id, env_kwargs)
    g_ret, g_len = final_evaluation(agent, eval_env, cfg.seed + 1)
    with atomic_path(run / CURVE) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", "episode", "return", "length"])
        w.writerows([(s, e, f"{r:.6g}", n) for s, e, r, n in rows])
    graph = agent.option_graph()
    write_json(run / GRAPH, graph)
    rets = np.array([r for _, _, r, _ in rows]) if rows else np.zeros(0)
    summary = {
        "agent": cfg.agent, "env_id": env_id, "steps": cfg.steps, "episodes": len(rows),
        "mean_return_last_100": round(float(rets[-100:].mean()), 6) if len(rets) else 0.0,
        "greedy_return": g_ret, "greedy_length": g_len, "shortest_path_length": shortest,
        "n_regions": len(graph["regions"]), "n_options": len(graph["options"]),
        "wall_s": round(wall, 2), "total_env_steps": total, "env_steps_per_s": round(total / max(wall, 1e-9), 1), **extra,
    }
    run.write_summary(summary)
    return run


def final_evaluation(agent: Any, env: Any, seed: int, episodes: int = 5) -> tuple[float, float | None]:
    """The final policy (greedy; ε = 0.05 for neural workers) over a few episodes: (mean return,
    mean length of the episodes that got the best return, None when none got any)."""
    out = [agent.greedy_episode(env, seed=seed if i == 0 else None) for i in range(episodes)]
    rets = np.array([r for r, _ in out])
    ok = [n for r, n in out if r > 0 and r >= rets.max() - 1e-12]
    return round(float(rets.mean()), 4), (round(float(np.mean(ok)), 2) if ok else None)


def _transfer_phases(agent: Any, cfg: AgentConfig, shape: tuple[int, ...], env_id: str) -> dict[str, Any]:
    """HRL-TRANSFER (§6.2.3): options pretrained on a reward-free world (manager explores only), then
    the ``--transfer`` worlds in order; the SMDP graph and workers carry over, manager values reset per world."""
    out: dict[str, Any] = {}
    if cfg.pretrain_steps:
        pre = make_world(cfg.pretrain_env)
        check_obs_shape(pre.observation_space.shape, shape, cfg.pretrain_env, env_id)
        agent.explore_only = True
        agent.learn(pre, cfg.pretrain_steps, None, seed=cfg.seed + 1000)
        agent.explore_only = False
        out["pretrain_options"] = agent.smdp.n_options
        out["pretrain_steps"] = cfg.pretrain_steps
    for i, task in enumerate(transfer_worlds(cfg)):
        agent.new_task()
        ep: list[float] = []
        agent.learn(make_world(task.strip()), cfg.task_steps or cfg.steps, lambda s, r, n: ep.append(r), seed=cfg.seed + 2000 + i)
        out[f"task_{task.strip()}_mean_return"] = round(float(np.mean(ep)), 4) if ep else 0.0
        out["task_steps"] = out.get("task_steps", 0) + (cfg.task_steps or cfg.steps)
    return out


def _earlier_tasks(agent: Any, cfg: AgentConfig, env_kwargs: dict | None, shape: tuple[int, ...], env_id: str) -> dict[str, Any]:
    """Transfer of ch. 5 (Fig. 5.6): learn the ``--transfer`` worlds in order, then ``agent.new_task()``
    before each next one (invariant-hrl: manager and task options reset; sil-exp: replay cleared)."""
    out: dict[str, Any] = {"task_steps": 0}
    for i, task in enumerate(transfer_worlds(cfg)):
        world = make_world(task, env_kwargs)
        check_obs_shape(world.observation_space.shape, shape, task, env_id)
        ep: list[float] = []
        agent.learn(world, cfg.task_steps or cfg.steps, lambda s, r, n: ep.append(r), seed=cfg.seed + 2000 + i)
        agent.new_task()
        out[f"task_{task}_mean_return_last_100"] = round(float(np.mean(ep[-100:])), 4) if ep else 0.0
        out["task_steps"] += cfg.task_steps or cfg.steps
    return out
