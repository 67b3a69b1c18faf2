"""Environment steps per second of every train-agent agent (one torch thread).

Usage: python benchmarks/bench_agents.py [--steps N] [--partition RUN] [--only AGENT,...] [--config JSON] [--sparse]
(``--config '{"sil_backend": "torch", "input_bins": 0}'``: AgentConfig fields for every agent; ``--sparse``: the
KeyDoorTreasure worlds with reward at the treasure only.)
Without --partition the HRL agent uses the world's known rooms (``--partition known``); the cost
of a learned partition is one network call per distinct observation (memoised).
"""
from __future__ import annotations

import argparse
import json
import time

from madrep.agents.configs import AgentConfig
from madrep.runs import set_threads
from madrep.train.agent import build_agent, make_world, region_function

CASES = [("q", "EmptyGridWorld-v0"), ("skill-smdp", "EmptyGridWorld-v0"), ("ddqn-per", "NineRooms3-v0"), ("hrl", "NineRooms3-v0"),
         ("sil", "NineRooms3-v0"), ("sil", "KeyDoorTreasure1-v0"), ("sil-exp", "KeyDoorTreasure1-v0"),
         ("invariant-hrl", "KeyDoorTreasure1-v0")]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--partition", default="known")
    ap.add_argument("--agents", "--only", dest="agents", default="", help="comma-separated subset of the agents (default: all)")
    ap.add_argument("--config", default="{}", help="JSON object of AgentConfig fields applied to every agent")
    ap.add_argument("--sparse", action="store_true", help="KeyDoorTreasure1/2 with sparse=true")
    args = ap.parse_args()
    fields = json.loads(args.config)
    set_threads(1)  # torch and numpy BLAS
    print(f"{'agent':14s} {'env':20s} {'steps':>7s} {'env steps/s':>12s}")
    for name, env_id in CASES:
        if args.agents and name not in args.agents.split(","):
            continue
        env = make_world(env_id, {"sparse": True} if args.sparse and env_id.startswith("KeyDoorTreasure") else None)
        steps = args.steps * (10 if name == "q" else 1)
        cfg = AgentConfig(**{"agent": name, "steps": steps, "partition": args.partition, **fields})
        regions = region_function(args.partition, env)[0] if name == "hrl" else None
        agent = build_agent(name, env, cfg, 0, regions)
        t0 = time.perf_counter()
        agent.learn(env, steps, None, seed=0)
        dt = time.perf_counter() - t0
        print(f"{name:14s} {env_id:20s} {steps:7d} {steps / dt:12.1f}")


if __name__ == "__main__":
    main()
