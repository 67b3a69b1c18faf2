"""The ``stitch`` objective: MAD embeddings on continuous states (issue 10), registered in ``objectives``.

The graph itself (voxel nodes, trajectory and directed stitching edges, shortest paths from and to
sampled sources) is ``madrep.data.neighbours.stitch_graph``; this module distils it into the
embedding with the graph loss. Measurements: ``docs/results/continuous.md``.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from madrep.data.neighbours import StitchPairSampler, stitch_graph

from madrep.losses import loss_graph
from .objective_base import DataFacts, Objective, PairModel, scale_encoder_output

if TYPE_CHECKING:
    from .configs import EmbeddingConfig

# --------------------------------------------------------------------------- continuous states
STITCH_ASYMMETRY = 0.1  # stitching-graph asymmetry above which the stitch objective's head is max-mean


def stitch_facts(facts: DataFacts, config: "EmbeddingConfig"):
    """The dataset's stitching graph (``madrep.data.neighbours.stitch_graph``), built once per DataFacts.

    Its source nodes are drawn with a generator of their own, seeded by ``config.seed``, so that
    ``resolve_auto`` (which runs before the training generator exists) and the objective see one graph.
    """
    if "stitch_graph" not in facts.__dict__:
        facts.__dict__["stitch_graph"] = stitch_graph(
            facts.dataset, np.random.default_rng([config.seed, 0x57]), voxel=config.stitch_voxel, stitch=config.stitch_radius,
            cost=config.stitch_cost, max_nodes=config.stitch_max_nodes, max_entries=config.graph_max_entries, coords=facts.coords,
            nodes=config.stitch_nodes, unit_neighbours=config.stitch_unit_neighbours,
            directional=config.stitch_directional)
        facts.coords.forget()  # the graph was the last reader of every observation's coordinates
    return facts.__dict__["stitch_graph"]


def graph_asymmetry(graph: Any, max_sources: int = 256) -> float:
    """mean |t(u, v) - t(v, u)| / mean t over pairs of source nodes finite both ways (0: symmetric)."""
    rows = np.unique(np.linspace(0, len(graph.sources) - 1, min(max_sources, len(graph.sources))).astype(np.int64))  # spread over the space
    s = graph.sources[rows]
    d = graph.dist_from[rows][:, s].astype(np.float64)
    m = np.isfinite(d) & np.isfinite(d.T) & ~np.eye(len(s), dtype=bool)
    d = np.where(m, d, 0.0)
    return float(np.abs(d - d.T)[m].mean() / d[m].mean()) if m.any() and d[m].mean() > 0 else 0.0


class Stitch(Objective):
    """Regression to shortest paths on a directed stitching graph over continuous observations.

    L = E_(i,j)[(d - t)^2 / t^power] (+ max(0, d_far - d)^2 / d_far where no path), t = shortest
    path from s_i to s_j on ``madrep.data.neighbours.stitch_graph``: voxel nodes at a fraction of
    one step (split by the side of every thin one-way barrier that refused moves certify,
    ``madrep.data.refusals``), trajectory edges s_j -> s_{j+1} and stitching edges s_i -> s_{j+1} for s_i near s_j
    (within ``stitch_radius`` x the move's length, so edges stay directed), each costing its move
    length in steps (between landmarks in a local unit, ``madrep.data.neighbours.local_units``). Pairs (``StitchPairSampler``) have one end in a source node (BFS from and to
    sampled sources) and the other half of the time on that observation's own trajectory, Delta
    log-uniform steps away (short pairs as often as long). Targets are divided by the largest /
    100 while training and the encoder's last layer multiplied back at the end, so distances come
    out in steps. Head: l1 when the graph is symmetric, max-mean when its asymmetry exceeds 0.1
    (one-way dynamics).
    """

    name = "stitch"
    default_head = "l1"

    @classmethod
    def head_for(cls, config: "EmbeddingConfig", facts: DataFacts) -> str:
        """l1 on (nearly) symmetric graphs (measured better there), max-mean on asymmetric ones."""
        return "maxmean" if graph_asymmetry(stitch_facts(facts, config)) > STITCH_ASYMMETRY else cls.default_head

    def setup(self, net: Any) -> dict[str, Any]:
        self.graph = stitch_facts(self.facts, self.config)
        self.pairs = StitchPairSampler(self.graph, self.rng, self.dataset.obs_episode(), self.dataset.obs_offsets,
                                       local=self.config.stitch_local)
        finite = self.graph.dist_from[np.isfinite(self.graph.dist_from)]
        top = float(finite.max()) if len(finite) else 1.0
        self.target_scale = max(top / 100.0, 1e-6)
        self.d_far = (top + 1.0) / self.target_scale
        return {"stitch_graph": dict(self.graph.info), "stitch_asymmetry": graph_asymmetry(self.graph), "target_scale": self.target_scale}

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        i, j, t = self.pairs.sample(batch)
        t = model.tensor(t / self.target_scale)
        return loss_graph(model.dist(i, j), t, self.d_far, self.config.graph_power), {}

    def finalize(self, net: Any) -> None:
        scale_encoder_output(net, self.target_scale)
