"""Plan-Dist decisions per second (Algorithm 8.1) on a grid goal, N sequences of length H.

    python benchmarks/bench_plan_dist.py                                   # random-init default architecture
    python benchmarks/bench_plan_dist.py --embedding runs/emb --dynamics runs/dyn   # trained runs

One decision = sample N action sequences, unroll all N·H latent steps in one batched pass per depth,
score them, pick the best first action. ``--batch B`` plans for B episodes at once (as the evaluators
do) and reports decisions per second over all of them. ``--box 2 --search bins|shooting|cem`` times the
planner on a 2-D box action (the OGBench point mazes' continuous actions) instead of 4 discrete ones.
``--waypoints K`` (trained runs only: the landmarks come from the embedding's dataset) adds the subgoal
choice on the waypoint graph to every decision. Prints the machine's load average beside the figure,
since the 2-core development machine is shared.
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch


def _planner(args):
    from madrep.algorithms.plan_dist import PlanDist, PlanDistConfig, load_planner

    cfg = PlanDistConfig(n_sequences=args.n_sequences, horizon=args.horizon, search=args.search, bins=args.action_bins,
                         cem_iters=args.cem_iters, elites=args.elites, waypoints=args.waypoints)
    if args.embedding:
        return load_planner(args.embedding, args.dynamics, cfg, seed=0)
    from madrep.data.actions import ActionSpec
    from madrep.load import Dynamics
    from madrep.models.dynamics import TransitionModel
    from madrep.models.heads import make_head
    from madrep.train import EmbeddingConfig

    emb = EmbeddingConfig()

    class _Head:  # the head of an embedding run (train-embedding's defaults), on random latents
        head = make_head(args.head, args.dim, groups=emb.head_groups or 1, alpha=emb.head_alpha)
        device = torch.device("cpu")

        def distance_t(self, zs, zg):
            return self.head(zs, zg)

    torch.manual_seed(0)
    spec = ActionSpec(False, 0, [-1.0] * args.box, [1.0] * args.box) if args.box else ActionSpec(True, 4)
    model = TransitionModel(args.dim, args.box or 4, not args.box, [int(w) for w in args.hidden.split(",")]).eval()
    torch.nn.init.normal_(model.out.weight, std=0.1)
    return PlanDist(_Head(), Dynamics(None, model, spec, {}, (2,), {}), cfg, seed=0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--embedding", help="embedding run (with --dynamics); default: random-init models")
    p.add_argument("--dynamics")
    p.add_argument("--n-sequences", type=int, default=1024)
    p.add_argument("--horizon", type=int, default=10)
    p.add_argument("--dim", type=int, default=64, help="latent size of the random-init models (default 64)")
    p.add_argument("--hidden", default="64,64", help="dynamics hidden widths of the random-init models (default 64,64, as train-dynamics)")
    p.add_argument("--head", default="maxmean", help="distance head of the random-init models (default maxmean)")
    p.add_argument("--batch", type=int, nargs="+", default=[1, 16], help="episodes planned together (default 1 16)")
    p.add_argument("--decisions", type=int, default=100, help="timed decisions per repeat (default 100)")
    p.add_argument("--repeats", type=int, default=5, help="timed repeats per batch size; the median is reported (default 5)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--box", type=int, default=0, help="random-init models: a box action of this many dimensions (0: 4 discrete actions)")
    p.add_argument("--search", default="bins", help="box actions: bins | shooting | cem (PlanDistConfig.search)")
    p.add_argument("--action-bins", type=int, default=5)
    p.add_argument("--cem-iters", type=int, default=3)
    p.add_argument("--elites", type=int, default=32)
    p.add_argument("--waypoints", type=int, default=0, help="trained runs: K landmarks of the waypoint graph (default 0: off)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    if args.waypoints and not args.embedding:
        p.error("--waypoints needs --embedding and --dynamics (trained runs)")
    planner = _planner(args)
    wp = planner.waypoints

    def decide(z, zg):
        return planner.plan(z, zg if wp is None else wp.subgoals(z, zg))

    rng = np.random.default_rng(0)
    D = planner.dynamics.model.latent_dim
    spec = planner.dynamics.action_spec
    actions = f"{spec.n} discrete" if spec.discrete else f"box {len(spec.low)}, search {args.search}"
    print(f"Plan-Dist N={args.n_sequences} H={args.horizon} latent={D} actions={actions} "
          f"dynamics={planner.dynamics.model.hidden[0].out_features}x{len(planner.dynamics.model.hidden)} threads={args.threads}"
          + (f" waypoints={args.waypoints}" if wp is not None else ""))
    for B in args.batch:
        if args.embedding:
            obs = rng.integers(1, 41, size=(B, 2)).astype(np.float32)
            goal = rng.integers(1, 41, size=(B, 2)).astype(np.float32)
            z, zg = planner.embedding.embed_t(obs), planner.embedding.embed_t(goal)
        else:
            z, zg = torch.randn(B, D), torch.randn(B, D)
        for _ in range(3):
            decide(z, zg)  # warm-up (allocates the scratch buffers; one Dijkstra per goal with --waypoints)
        reps = max(1, args.decisions // B)
        rates = []
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            for _ in range(reps):
                decide(z, zg)
            rates.append(reps * B / (time.perf_counter() - t0))
        med = float(np.median(rates))
        print(f"batch {B:3d}: {med:8.1f} decisions/s median of {args.repeats} (range {min(rates):.0f}-{max(rates):.0f}; "
              f"{1e3 * B / med:6.2f} ms per planning call)  load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
