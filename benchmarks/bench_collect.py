"""Collection throughput of ``madrep collect`` against the raw env step rate.

    python benchmarks/bench_collect.py            # full budgets
    python benchmarks/bench_collect.py --quick    # a smoke-sized run

Raw rate: a bare Python loop of ``env.step`` with uniform random actions (resets included).
``collect`` rates include writing the Minari dataset; DDQN includes learning (one update per step).
"""
from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from madrep.collect import collect
from madrep.collect.core import CollectConfig
from madrep.envs import make_env

GRID = ("madrep/NineRooms0-v0", {"random_start": True, "max_steps": 100, "goal": None})


def raw_step_rate(env_id: str, env_kwargs: dict, steps: int, seed: int = 0) -> float:
    env = make_env(env_id, env_kwargs)
    env.action_space.seed(seed)
    env.reset(seed=seed)
    t = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t)


def collect_rate(tmp: Path, name: str, env_id: str, policy: str, episodes: int, env_kwargs: dict | None = None, **kw) -> tuple[float, float, int]:
    t = time.perf_counter()
    res = collect(env_id, tmp / name, CollectConfig(policy=policy, episodes=episodes, **kw), env_kwargs=env_kwargs, progress=False)
    total = time.perf_counter() - t
    s = res.summary
    return s["steps_per_s"], s["steps"] / total, s["steps"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small budgets (smoke test)")
    args = ap.parse_args()
    q = 10 if args.quick else 1
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        rows.append(("raw env.step loop", GRID[0], "random", "-", raw_step_rate(*GRID, 30_000 // q), None))
        sps, _, steps = collect_rate(tmp, "g", GRID[0], "random", 3000 // q, GRID[1])
        rows.append(("collect (batched walks)", GRID[0], "random", steps, sps, None))
        rows.append(("raw env.step loop", "CartPole-v1", "random", "-", raw_step_rate("CartPole-v1", {}, 50_000 // q), None))
        for n in (1, 8, 64):
            sps, _, steps = collect_rate(tmp, f"c{n}", "CartPole-v1", "random", 5000 // q, n_envs=n)
            rows.append((f"collect n_envs={n}", "CartPole-v1", "random", steps, sps, None))
        rows.append(("raw env.step loop", "Pendulum-v1", "random", "-", raw_step_rate("Pendulum-v1", {}, 20_000 // q), None))
        sps, _, steps = collect_rate(tmp, "p", "Pendulum-v1", "random", 100 // q)
        rows.append(("collect n_envs=16", "Pendulum-v1", "random", steps, sps, None))
        t = time.perf_counter()
        res = collect("CartPole-v0", tmp / "dq", CollectConfig(policy="ddqn", episodes=100 // q), progress=False)
        rows.append(("collect (learning)", "CartPole-v0", "ddqn", res.summary["steps"], res.summary["steps_per_s"],
                     f"mean return {res.summary['mean_return']:.1f}, last 20 {np.mean(_last(tmp / 'dq', 20)):.1f}"))
    fixed = []
    for what, env, pol, steps, sps, note in rows:
        if steps != "-" and not isinstance(steps, str):
            steps = f"{int(steps)}"
        fixed.append((what, env, pol, steps, f"{sps:,.0f}" if isinstance(sps, float) else str(sps), note or ""))
    header = ("what", "env", "policy", "steps", "steps/s", "note")
    widths = [max(len(str(r[i])) for r in fixed + [header]) for i in range(6)]
    line = lambda r: "  ".join(str(c).ljust(w) if i < 3 or i == 5 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths)))  # noqa: E731
    print(line(header))
    print("  ".join("-" * w for w in widths))
    for r in fixed:
        print(line(r))


def _last(path: Path, k: int) -> np.ndarray:
    from madrep.data import load_dataset

    return load_dataset(path).episode_returns()[-k:]


if __name__ == "__main__":
    main()
