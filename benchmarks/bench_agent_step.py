"""What OGBench's published manipulation agents cost on this machine: one gradient step of GCIQL's networks.

OGBench's GCIQL (``impls/agents/gciql.py`` in its repository) trains 1M steps of batch 1024 with
512 x 3 MLPs (LayerNorm, GELU): a value net, an ensemble of two Q nets and their targets, and a
DDPG+BC actor whose loss runs through the Q nets. This times the same passes in torch at
cube-single's sizes (28-D states, 5-D actions) and projects 1M and 100k steps::

    python benchmarks/bench_agent_step.py --threads 1 2 --report agent-step.json
"""
from __future__ import annotations

import argparse
import sys
import time

import torch
import torch.nn as nn


def mlp(i: int, o: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers: list[nn.Module] = []
    for k in hidden:
        layers += [nn.Linear(i, k), nn.GELU(), nn.LayerNorm(k)]
        i = k
    return nn.Sequential(*layers, nn.Linear(i, o))


def seconds_per_step(obs: int, act: int, batch: int, hidden: tuple[int, ...], steps: int) -> float:
    v, a = mlp(2 * obs, 1, hidden), mlp(2 * obs, act, hidden)
    q, q_target = [mlp(2 * obs + act, 1, hidden) for _ in range(2)], [mlp(2 * obs + act, 1, hidden) for _ in range(2)]
    opt = torch.optim.Adam([p for m in [v, a, *q] for p in m.parameters()], 3e-4)
    s, s2, g, u = torch.randn(batch, obs), torch.randn(batch, obs), torch.randn(batch, obs), torch.randn(batch, act)

    def step() -> None:
        sg, s2g = torch.cat([s, g], 1), torch.cat([s2, g], 1)
        with torch.no_grad():
            target_q = torch.min(*[m(torch.cat([sg, u], 1)) for m in q_target])
            next_v = v(s2g)
        value_loss = (v(sg) - target_q).pow(2).mean()
        critic_loss = sum((m(torch.cat([sg, u], 1)) - next_v).pow(2).mean() for m in q)
        pa = torch.tanh(a(sg))
        actor_loss = -torch.min(*[m(torch.cat([sg, pa], 1)) for m in q]).mean() + (pa - u).pow(2).mean()
        opt.zero_grad()
        (value_loss + critic_loss + actor_loss).backward()
        opt.step()

    for _ in range(3):
        step()
    t = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t) / steps


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2], help="torch CPU threads to time (default 1 2)")
    ap.add_argument("--batch", type=int, default=1024, help="batch size (GCIQL's: 1024)")
    ap.add_argument("--hidden", default="512,512,512", help="hidden layers (GCIQL's: 512,512,512)")
    ap.add_argument("--obs-dim", type=int, default=28, help="state size (cube-single: 28)")
    ap.add_argument("--steps", type=int, default=20, help="timed steps (default 20)")
    ap.add_argument("--report", default=None, help="write the figures to this JSON file")
    a = ap.parse_args()
    from madrep.atomic import check_report_path, write_report
    from madrep.errors import BadInput

    try:
        try:
            hidden = tuple(int(h) for h in a.hidden.split(","))
        except ValueError:
            raise BadInput(f"--hidden {a.hidden!r}: expected comma-separated layer sizes, e.g. 512,512,512") from None
        if min(hidden) < 1 or min(a.threads) < 1 or a.batch < 1 or a.obs_dim < 1 or a.steps < 1:
            raise BadInput("--hidden, --threads, --batch, --obs-dim and --steps must be positive")
        if a.report:
            check_report_path(a.report)
    except BadInput as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = {"batch": a.batch, "hidden": list(hidden), "obs_dim": a.obs_dim}
    for n in a.threads:
        torch.set_num_threads(n)
        dt = seconds_per_step(a.obs_dim, 5, a.batch, hidden, a.steps)
        out[f"threads_{n}"] = {"ms_per_step": round(dt * 1000, 1), "hours_1m_steps": round(dt * 1e6 / 3600, 1), "hours_100k_steps": round(dt * 1e5 / 3600, 1)}
        print(f"{n} thread(s): {dt * 1000:.0f} ms per step; 1M steps {dt * 1e6 / 3600:.0f} h, 100k steps {dt * 1e5 / 3600:.1f} h", flush=True)
    if a.report:
        write_report(a.report, out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
