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

from madrep.agents import snapshot
from madrep.agents.configs import AgentConfig, applies, set_for_another_agent, transfer_worlds
from madrep.atomic import atomic_path, write_json
from madrep.config import check_config
from madrep.errors import BadInput, RunDirError
from madrep.runs import CHECKPOINT, RunDir, check_obs_shape, seed_everything, set_threads
from madrep.stopping import GracefulStop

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
                overwrite: bool = False, resume: bool = False) -> RunDir:
    """Train ``config.agent`` on ``env_id`` for ``config.steps`` env steps; write an ``agent`` run at ``out``.

    Checkpoints (``checkpoint.pt``, every ``config.checkpoint_every`` seconds, and on SIGINT / SIGTERM, which
    then raise :class:`madrep.stopping.Stopped`) are taken at episode boundaries; ``resume`` continues the
    unfinished run at ``out`` from its checkpoint, bit-identically.
    """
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
    run = RunDir.create(out, kind=KIND, config=asdict(cfg), seed=cfg.seed, overwrite=overwrite, resume=resume,
                        extra={"env_id": env_id, "env_kwargs": env_kwargs or {}, **part_rec})
    if resume:
        if (run / "summary.json").exists():
            raise RunDirError(f"{run.path}: run already finished (summary.json exists); nothing to resume")
        old = run.read_config()
        for key, now in (("env_id", env_id), ("env_kwargs", env_kwargs or {})):
            if old.get(key) != now:
                raise RunDirError(f"{run / 'config.json'}: cannot resume, '{key}' differs from this command's ({old.get(key)!r}, not {now!r})")
    agent = build_agent(cfg.agent, env, cfg, cfg.seed, regions)
    phases = _phases(cfg, env_id, env_kwargs, env, regions)
    st = _Progress()
    ck = run.load_checkpoint() if resume else None
    if ck is not None:
        agent = st.restore(ck, agent, run)
    total = sum(ph.steps for ph in phases)
    t0 = time.perf_counter()
    with GracefulStop(every_s=cfg.checkpoint_every) as stop:
        def save(step: int, began: bool = True) -> None:
            st.step, st.began, st.elapsed_now = step, began, st.elapsed + time.perf_counter() - t0
            run.save_checkpoint(st.checkpoint(agent, phases[st.phase].world if began else None))

        for i, ph in enumerate(phases):
            if i < st.phase:
                continue
            offset = sum(p.steps for p in phases[:i])

            def boundary(step: int, offset: int = offset) -> None:
                if stop.checkpoint_due():
                    save(step)
                stop.raise_if_requested(offset + step, total)

            if ck is not None and i == st.phase and st.began:
                world = ph.world = ph.make()
                st.restore_env(world, run)
                start = st.step
            else:
                st.phase, st.step, st.began, st.returns = i, 0, True, []
                world = ph.world = ph.make()
                ph.before(agent)
                start = 0
            on_episode = (lambda s, r, n: st.rows.append((s, len(st.rows), r, n))) if ph.kind == "main" else \
                         (lambda s, r, n: st.returns.append(r)) if ph.kind == "task" else None
            agent.learn(world, ph.steps, on_episode, seed=ph.seed, start=start, boundary=boundary)
            ph.after(agent, st)
            if i + 1 < len(phases) and stop.requested:  # between phases: the next one has not begun
                st.phase = i + 1
                stop.raise_if_requested(offset + ph.steps, total, lambda _: save(0, began=False))
    wall = st.elapsed + time.perf_counter() - t0
    extra, rows = st.extra, st.rows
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
    (run / CHECKPOINT).unlink(missing_ok=True)
    return run


def final_evaluation(agent: Any, env: Any, seed: int, episodes: int = 5) -> tuple[float, float | None]:
    """The final policy (greedy; ε = 0.05 for neural workers) over a few episodes: (mean return,
    mean length of the episodes that got the best return, None when none got any)."""
    out = [agent.greedy_episode(env, seed=seed if i == 0 else None) for i in range(episodes)]
    rets = np.array([r for r, _ in out])
    ok = [n for r, n in out if r > 0 and r >= rets.max() - 1e-12]
    return round(float(rets.mean()), 4), (round(float(np.mean(ok)), 2) if ok else None)


class _Phase:
    """One ``agent.learn`` of a run: the pretraining world, a world of ``--transfer``, or ``--env`` itself ("main")."""

    def __init__(self, kind: str, name: str, make: Callable[[], Any], steps: int, seed: int,
                 before: Callable[[Any], None] = lambda agent: None, after: Callable[[Any, "_Progress"], None] = lambda agent, st: None) -> None:
        self.kind, self.name, self.make, self.steps, self.seed, self.before, self.after = kind, name, make, int(steps), int(seed), before, after
        self.world: Any = None


def _phases(cfg: AgentConfig, env_id: str, env_kwargs: dict | None, env: Any, regions: Any) -> list[_Phase]:
    """The learning phases of ``cfg.agent``, in order; the last learns ``env`` itself.

    hrl-transfer (§6.2.3): options pretrained on a reward-free world (manager explores only), then the
    ``--transfer`` worlds in order; the SMDP graph and workers carry over, manager values reset per world.
    invariant-hrl, sil-exp (ch. 5, Fig. 5.6): the ``--transfer`` worlds in order, ``agent.new_task()`` after
    each (invariant-hrl: manager and task options reset; sil-exp: replay cleared).
    """
    shape = env.observation_space.shape
    main = _Phase("main", env_id, lambda: env, cfg.steps, cfg.seed)
    out: list[_Phase] = []
    if cfg.agent == "hrl-transfer":
        n_task = cfg.task_steps or cfg.steps
        if cfg.pretrain_steps:
            def pre() -> Any:
                world = make_world(cfg.pretrain_env)
                check_obs_shape(world.observation_space.shape, shape, cfg.pretrain_env, env_id)
                return world

            def pre_before(agent: Any) -> None:
                agent.explore_only = True

            def pre_after(agent: Any, st: _Progress) -> None:
                agent.explore_only = False
                st.extra["pretrain_options"] = agent.smdp.n_options
                st.extra["pretrain_steps"] = cfg.pretrain_steps

            out.append(_Phase("pretrain", cfg.pretrain_env, pre, cfg.pretrain_steps, cfg.seed + 1000, pre_before, pre_after))
        for i, task in enumerate(transfer_worlds(cfg)):
            def after(agent: Any, st: _Progress, task: str = task) -> None:
                st.extra[f"task_{task}_mean_return"] = round(float(np.mean(st.returns)), 4) if st.returns else 0.0
                st.extra["task_steps"] = st.extra.get("task_steps", 0) + n_task

            out.append(_Phase("task", task, lambda task=task: make_world(task), n_task, cfg.seed + 2000 + i, lambda agent: agent.new_task(), after))
        main.before = lambda agent: agent.new_task(regions)
    elif applies("transfer", cfg.agent) and transfer_worlds(cfg):
        n_task = cfg.task_steps or cfg.steps
        for i, task in enumerate(transfer_worlds(cfg)):
            def make(task: str = task) -> Any:
                world = make_world(task, env_kwargs)
                check_obs_shape(world.observation_space.shape, shape, task, env_id)
                return world

            def after(agent: Any, st: _Progress, task: str = task) -> None:
                agent.new_task()
                st.extra[f"task_{task}_mean_return_last_100"] = round(float(np.mean(st.returns[-100:])), 4) if st.returns else 0.0
                st.extra["task_steps"] = st.extra.get("task_steps", 0) + n_task

            out.append(_Phase("task", task, make, n_task, cfg.seed + 2000 + i, after=after))
    return out + [main]


class _Progress:
    """What a run has done so far, and its checkpoint: the phase and step (an episode boundary), the curve rows,
    the current world's episode returns, the summary's extra fields, the seconds spent."""

    FORMAT = 1

    def __init__(self) -> None:
        self.phase, self.step, self.began = 0, 0, True
        self.rows: list[tuple[int, int, float, int]] = []
        self.returns: list[float] = []
        self.extra: dict[str, Any] = {}
        self.elapsed = self.elapsed_now = 0.0
        self._env: Any = None

    def checkpoint(self, agent: Any, world: Any) -> dict[str, Any]:
        """Everything a resumed run needs: the agent whole (networks, optimisers, replay memories with their
        priorities, manager tables, option graphs, generators), the world's state, the global generators."""
        return {"format": self.FORMAT, "phase": self.phase, "step": self.step, "began": self.began, "elapsed": self.elapsed_now,
                "state": snapshot.pack({"agent": agent, "rows": self.rows, "returns": self.returns, "extra": self.extra}),
                "env": snapshot.env_state(world) if world is not None else None, "rngs": snapshot.global_rngs()}

    def restore(self, ck: dict[str, Any], fresh: Any, run: RunDir) -> Any:
        """Load ``ck`` (:meth:`checkpoint`); return the agent, its live parts (world, region function) taken from ``fresh``."""
        where = str(run / CHECKPOINT)
        try:
            if ck.get("format") != self.FORMAT:
                raise KeyError("format")
            self.phase, self.step, self.began, self.elapsed = int(ck["phase"]), int(ck["step"]), bool(ck["began"]), float(ck["elapsed"])
            state = snapshot.unpack(ck["state"], {"agent": fresh}, where)
            self.rows, self.returns, self.extra = list(state["rows"]), list(state["returns"]), dict(state["extra"])
            snapshot.set_global_rngs(ck["rngs"], where)
            self._env = ck["env"]
            agent = state["agent"]
        except (KeyError, TypeError, ValueError, IndexError, RuntimeError) as e:
            raise RunDirError(f"{where}: not a checkpoint of this run ({type(e).__name__}: {e}); rerun with --overwrite") from None
        if type(agent) is not type(fresh):
            raise RunDirError(f"{where}: holds a {type(agent).__name__}, not this run's {type(fresh).__name__}; rerun with --overwrite")
        return agent

    def restore_env(self, world: Any, run: RunDir) -> None:
        if self._env is not None:
            snapshot.set_env_state(world, self._env, str(run / CHECKPOINT))
