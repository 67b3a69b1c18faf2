"""What checkpointing costs: seconds per checkpoint, and the share of a run's time at the default interval.

Usage: python benchmarks/checkpoint_cost.py [--agent ddqn-per] [--env NineRooms2-v0] [--agent-steps 5000]
                                           [--embedding-steps 2000] [--every 1.0] [--only agent|embedding]

Each command runs once with ``--checkpoint-every EVERY`` (short, so that a short run writes several checkpoints);
every checkpoint is timed (train-agent: packing the agent, its world and the generators, then the atomic
``torch.save``; train-embedding: gathering the state and the save). The share at the default interval
(``--checkpoint-every`` default, 60 s) is the slowest checkpoint over that interval: one checkpoint per
interval, whatever the run's speed. The target is <= 3 %.
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

from madrep.stopping import checkpoint_option

DEFAULT_EVERY = checkpoint_option().default


def _timed(owner: Any, name: str, times: list[float], sizes: list[int] | None = None) -> Callable[[], None]:
    """Time every call of ``owner.name`` (with ``sizes``: record the checkpoint file's size after it); returns the undo."""
    real = getattr(owner, name)

    def wrapper(self: Any, *a: Any, **kw: Any) -> Any:
        t = time.perf_counter()
        try:
            return real(self, *a, **kw)
        finally:
            times.append(time.perf_counter() - t)
            if sizes is not None:
                run = getattr(self, "run", self)
                p = Path(run.path) / "checkpoint.pt"
                sizes.append(p.stat().st_size if p.exists() else 0)

    setattr(owner, name, wrapper)
    return lambda: setattr(owner, name, real)


def _report(what: str, wall: float, per: list[float], sizes: list[int], parts: str = "") -> None:
    if not per:
        print(f"{what}: the run wrote no checkpoint (run longer or lower --every)")
        return
    worst, mean = max(per), sum(per) / len(per)
    print(f"{what}: run {wall:.1f} s, {len(per)} checkpoints of up to {max(sizes) / 2**20:.1f} MiB, {mean * 1e3:.0f} ms each "
          f"(slowest {worst * 1e3:.0f} ms{parts})")
    print(f"{what}: cost at the default interval ({DEFAULT_EVERY:.0f} s): {100 * worst / DEFAULT_EVERY:.2f} % of the run's time "
          f"(this run, every {args.every:g} s: {100 * sum(per) / wall:.1f} %)")


def bench_agent(tmp: Path) -> None:
    from madrep.agents.configs import AgentConfig
    from madrep.runs import RunDir
    from madrep.train import agent as agent_mod

    pack: list[float] = []
    save: list[float] = []
    sizes: list[int] = []
    undo = [_timed(agent_mod._Progress, "checkpoint", pack), _timed(RunDir, "save_checkpoint", save, sizes)]
    try:
        cfg = AgentConfig(agent=args.agent, steps=args.agent_steps, checkpoint_every=args.every,
                          partition="known" if args.agent.startswith("hrl") else "")
        t = time.perf_counter()
        agent_mod.train_agent(args.env, tmp / "agent", cfg)
        wall = time.perf_counter() - t
    finally:
        for u in undo:
            u()
    per = [p + s for p, s in zip(pack, save)]
    parts = f"; packing up to {max(pack) * 1e3:.0f} ms, writing up to {max(save) * 1e3:.0f} ms" if per else ""
    _report(f"train-agent --agent {args.agent} --env {args.env} --steps {args.agent_steps}", wall, per, sizes, parts)


def bench_embedding(tmp: Path) -> None:
    from madrep.data import load_dataset
    from madrep.train import EmbeddingConfig, train_embedding
    from madrep.train.embedding_loop import EmbeddingLoop

    ds = load_dataset(args.dataset) if args.dataset else _walks()
    save: list[float] = []
    sizes: list[int] = []
    undo = _timed(EmbeddingLoop, "save_checkpoint", save, sizes)
    try:
        cfg = EmbeddingConfig(steps=args.embedding_steps, checkpoint_every=args.every, seed=0)
        t = time.perf_counter()
        train_embedding(ds, tmp / "emb", cfg, progress=False)
        wall = time.perf_counter() - t
    finally:
        undo()
    _report(f"train-embedding --steps {args.embedding_steps}", wall, save, sizes)


def _walks() -> Any:
    """NineRooms0 random walks (100 episodes)."""
    import madrep.envs as envs
    from madrep.envs.grid_walks import grid_random_walks

    return grid_random_walks(envs.make("madrep/NineRooms0-v0").unwrapped, 100, seed=0)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--agent", default="ddqn-per", help="an agent with a replay memory (ddqn-per, hrl, sil)")
    ap.add_argument("--env", default="NineRooms2-v0")
    ap.add_argument("--agent-steps", type=int, default=5000)
    ap.add_argument("--embedding-steps", type=int, default=2000)
    ap.add_argument("--dataset", default="", help="train-embedding's dataset (default: NineRooms0 random walks)")
    ap.add_argument("--every", type=float, default=1.0, help="--checkpoint-every of the timed runs (seconds)")
    ap.add_argument("--only", choices=("agent", "embedding"), default=None)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as d:
        if args.only in (None, "agent"):
            bench_agent(Path(d))
        if args.only in (None, "embedding"):
            bench_embedding(Path(d))
