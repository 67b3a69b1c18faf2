"""The ``stitch`` objective: MAD embeddings on continuous states, by distilling a directed stitching graph.

Where no observation repeats (continuous states: point mazes, MountainCar, a continuous one-way
world), the trajectories of a dataset never share a node, so the ``graph`` objective has nothing to
search and the thesis ch. 8 objective only fits time gaps inside one trajectory. This objective
links the trajectories first (``madrep.data.neighbours.stitch_graph``: voxel nodes at a fraction of
one step, trajectory edges, directed stitching edges s_i -> s_{j+1} for s_i near s_j, edge cost =
move length in steps), takes shortest paths from and to K sampled source nodes, and regresses the
embedding onto them with the graph loss (``loss_graph``): d(phi(s_i), phi(s_j)) ~ t(i, j). It
stays an embedding that answers observations it never saw, and memory is O(transitions + K V).

Targets are divided by ``target_scale`` (so that the largest is about 100) while training; the
encoder's last layer is multiplied back by it at the end (``finalize``), so the saved network
answers in steps (the max-mean, Lp and Wide Norm heads are positively homogeneous).
"""
from __future__ import annotations

from typing import Any

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.neighbours import StitchGraph, StitchPairSampler, stitch_graph

from .objectives import loss_graph

ASYMMETRY_THRESHOLD = 0.1  # graph asymmetry above which the default head is the asymmetric max-mean


def graph_asymmetry(graph: StitchGraph, max_sources: int = 256) -> float:
    """mean |t(u, v) - t(v, u)| / mean t over pairs of source nodes finite both ways (0: symmetric)."""
    s = graph.sources[:max_sources]
    d = graph.dist_from[: len(s)][:, s].astype(np.float64)
    m = np.isfinite(d) & np.isfinite(d.T) & ~np.eye(len(s), dtype=bool)
    return float(np.abs(d - d.T)[m].mean() / d[m].mean()) if m.any() and d[m].mean() > 0 else 0.0


def build_stitch_graph(config: Any, dataset: Dataset, rng: np.random.Generator) -> StitchGraph:
    """The stitching graph with the options of an EmbeddingConfig (``stitch_*`` fields)."""
    return stitch_graph(dataset, rng, voxel=config.stitch_voxel, stitch=config.stitch_radius, cost=config.stitch_cost,
                        max_nodes=config.stitch_max_nodes, max_entries=config.graph_max_entries)


class StitchObjective:
    """L = E_(i,j)[(d - t)^2 / t] (+ max(0, d_far - d)^2 / d_far where no path), t = shortest path on the
    directed stitching graph (module docstring), pairs from ``StitchPairSampler`` (half along trajectories)."""

    name = "stitch"
    aliases: tuple[str, ...] = ()
    default_lr = 3e-3
    default_head = "l1"  # measured; "maxmean" when the graph is asymmetric (see ``head_for``)
    raw_inputs = False

    def __init__(self, config: Any, dataset: Dataset, rng: np.random.Generator, graph: StitchGraph | None = None) -> None:
        self.config, self.rng = config, rng
        self.graph = graph if graph is not None else build_stitch_graph(config, dataset, rng)
        self.sampler = StitchPairSampler(self.graph, rng, dataset.obs_episode(), dataset.obs_offsets, local=config.stitch_local)
        finite = self.graph.dist_from[np.isfinite(self.graph.dist_from)]
        top = float(finite.max()) if len(finite) else 1.0
        self.target_scale = max(top / 100.0, 1e-6)
        self.d_far = (top + 1.0) / self.target_scale
        self.asymmetry = graph_asymmetry(self.graph)

    def head_for(self) -> str:
        return "maxmean" if self.asymmetry > ASYMMETRY_THRESHOLD else self.default_head

    def setup(self, net: torch.nn.Module) -> dict:
        """JSON info for config.json."""
        return {**self.graph.info, "asymmetry": self.asymmetry, "target_scale": self.target_scale}

    def sample(self, batch: int) -> tuple[np.ndarray, np.ndarray, torch.Tensor]:
        i, j, t = self.sampler.sample(batch)
        return i, j, torch.as_tensor(t / self.target_scale, dtype=torch.float32)

    def loss(self, d: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        return loss_graph(d, t, self.d_far, self.config.graph_power)

    @torch.no_grad()
    def finalize(self, net: torch.nn.Module) -> None:
        """Multiply the encoder's last linear layer by ``target_scale`` so that distances come out in steps."""
        last = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Linear)][-1]
        last.weight.mul_(self.target_scale)
        last.bias.mul_(self.target_scale)

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass
