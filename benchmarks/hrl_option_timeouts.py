"""Diagnostic: how often the HRL manager's transition options o_{z,z'} reach z', time out in z, or leave z elsewhere.

    PYTHONPATH=. python benchmarks/hrl_option_timeouts.py --partition runs/hrl/comp-nine --input-bins 32 --steps 5000 --budget 10000

(NineRooms2 seed 0, steps 0-5000 of a 10000-step run: --input-bins 0: 41 % of 356 timed out, 49 % reached z'; 32: 22 % of 445, 65 %.)
"""
from __future__ import annotations

import argparse

from madrep.agents.configs import AgentConfig
from madrep.agents.hrl.smdp import EXPLORE
from madrep.runs import seed_everything, set_threads
from madrep.train.agent import build_agent, make_world, region_function


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="NineRooms2-v0")
    ap.add_argument("--partition", required=True)
    ap.add_argument("--input-bins", type=int, default=32)
    ap.add_argument("--manager-ties", default="visits")
    ap.add_argument("--steps", type=int, default=5000, help="steps diagnosed (the first of the run)")
    ap.add_argument("--budget", type=int, default=10000, help="the run's --steps (PER's beta anneals over it)")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    set_threads(1)
    seed_everything(a.seed)  # as train_agent
    env = make_world(a.env)
    cfg = AgentConfig(agent="hrl", partition=a.partition, steps=a.budget, seed=a.seed, input_bins=a.input_bins, manager_ties=a.manager_ties)
    agent = build_agent("hrl", env, cfg, a.seed, region_function(cfg.partition, env)[0])
    n = {"run": 0, "reached": 0, "timeout": 0, "elsewhere": 0}
    cur: dict = {"o": None, "t": 0}
    choose, act, store = agent.choose, agent._act, agent.workers.store

    def choose_(z, greedy=False):
        cur.update(o=choose(z, greedy), t=0)
        return cur["o"]

    def act_(o, obs, greedy):
        cur["t"] += 1
        return act(o, obs, greedy)

    def store_(z, obs, a_, r, obs2, z2, term):
        o = cur["o"]
        if o is not None and agent.smdp.dst[o] != EXPLORE:
            end = "reached" if z2 == agent.smdp.dst[o] else "elsewhere" if z2 != z else "timeout" if cur["t"] >= cfg.option_steps else None
            if end:
                n["run"] += 1
                n[end] += 1
            if end or term:
                cur["o"] = None
        return store(z, obs, a_, r, obs2, z2, term)

    agent.choose, agent._act, agent.workers.store = choose_, act_, store_
    agent.learn(env, a.steps, seed=a.seed)
    k = max(n["run"], 1)
    print(f"input_bins {a.input_bins} manager_ties {a.manager_ties}: {n}; timed out {n['timeout'] / k:.2f}, reached z' {n['reached'] / k:.2f}")


if __name__ == "__main__":
    main()
