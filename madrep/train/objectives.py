"""MAD embedding objectives: one class each, in one registry.

An objective decides which pairs of observations a training step sees and the loss on them; the
trainer (``mad_embedding.train_embedding``) owns the network, the optimiser, checkpoints and
logging. The losses themselves are equations in ``madrep.losses``.

Adding an objective is one class::

    @register
    class MyObjective(Objective):
        \"\"\"What it fits (eq. N.M).\"\"\"
        name = "my-objective"
        default_lr = 3e-3           # used when --lr is 0
        default_head = "maxmean"    # used when --head is ""

        def setup(self, net):       # build samplers / targets; return JSON info for config.json
            self.pairs = PairSampler(self.dataset, self.rng)
            return {}

        def loss(self, model, batch, step):
            pb = self.pairs.sample(batch)
            return my_loss(model.dist(pb.i, pb.j), ...), {}

``resolve_auto`` (the ``--objective auto`` rule) is the one place that chooses between them.
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.samplers import GraphPairSampler, PairSampler, PrioritizedPairSampler, TransitionSampler, transition_graph, transition_scale
from madrep.errors import BadInput
from madrep.losses import loss_graph, loss_thesis_ch7, loss_thesis_ch8, qrl_objective

from .min_time import MinTime
from .objective_base import DataFacts, Objective, PairModel
from .stitch import Stitch, stitch_facts

if TYPE_CHECKING:
    from .configs import EmbeddingConfig


OBJECTIVES: dict[str, type[Objective]] = {}
ALIASES: dict[str, tuple[str, dict[str, Any]]] = {}


def register(cls: type[Objective]) -> type[Objective]:
    """Add an objective class to the registry (by its name and its aliases)."""
    OBJECTIVES[cls.name] = cls
    for alias, forced in cls.aliases.items():
        ALIASES[alias] = (cls.name, forced)
    return cls


def objective_names() -> list[str]:
    """Every name --objective accepts: auto, the objectives, their aliases."""
    return ["auto", *OBJECTIVES, *ALIASES]


def canonical(name: str) -> tuple[str, dict[str, Any]]:
    """(registered name, options the alias forces) of an objective name or alias."""
    if name in OBJECTIVES:
        return name, {}
    if name in ALIASES:
        return ALIASES[name]
    raise BadInput(f"objective: unknown {name!r} (choose from {', '.join(objective_names())})")


def resolve_auto(config: "EmbeddingConfig", facts: DataFacts) -> str:
    """The ``--objective auto`` rule.

    graph          when observations repeat (or noisy ones form credible groups) and the data
                   tried at least ``graph_min_coverage`` of the (state, action) pairs: shortest
                   observed paths are then d_MAD;
    min-time       continuous states (nothing repeats, no credible grouping) of at most
                   ``min_time_max_dim`` coordinates with discrete actions where the observation
                   predicts at least ``stitch_max_drift`` of the one-step move (the full state of
                   smooth dynamics; MountainCar 0.84-0.95): a step model learned from the data and
                   searched (Pearson on the Table 8.1 DDQN dataset 0.80 against 0.72 for
                   td-regression, against the forward-search truth);
    stitch         continuous states (nothing repeats, no credible grouping), any number of
                   coordinates or frames, whose stitching graph links the trajectories: its
                   largest strongly connected component holds at least ``stitch_min_core`` of the
                   observations (point mazes 0.97-0.99, continuous OneWayMaze 1.0, and the same
                   mazes through 29-D / 64-D lifts and 6 distractors, where the graph is built on
                   landmarks in isotropic step units and ignores coordinates that do not persist;
                   ``madrep.data.neighbours.Coords``; docs/results/continuous.md and
                   docs/results/views.md for the measurements), and the observation predicts less than
                   ``stitch_max_drift`` of the one-step move (``drift_fraction``: point mazes
                   0.07-0.50; MountainCar 0.84-0.95, where a stitch teleports: Pearson 0.54 on the
                   DDQN dataset), and the data hold at
                   least ``stitch_min_steps`` transitions (100 random FetchReachXYZ episodes, 4508
                   steps: td-regression 0.977 against the gripper distance, stitch 0.684);
    td-regression  otherwise, with raw inputs: sparse data (100 walks of 50 steps on the 40x40
                   GridWorld: Pearson 0.998 against 0.46 for graph) and continuous states the
                   stitching graph cannot link (100 random FetchReach episodes, 10-D: 0.98 against
                   the gripper distance, qrl 0.79).
    """
    if not facts.repeats and facts.groups is None:
        if facts.dataset.discrete_actions and facts.dataset.actions.ndim == 1 and facts.dataset.observations[0].size <= config.min_time_max_dim \
                and facts.drift >= config.stitch_max_drift:
            return "min-time"
        if facts.dataset.n_steps >= config.stitch_min_steps \
                and facts.drift < config.stitch_max_drift \
                and stitch_facts(facts, config).info["core_fraction_obs"] >= config.stitch_min_core:
            return "stitch"
        return "td-regression"
    if facts.coverage is not None and facts.coverage < config.graph_min_coverage:
        return "td-regression"
    return "graph"


# --------------------------------------------------------------------------- the objectives
@register
class TDRegression(Objective):
    """Regression to trajectory distances, weighted 1/d_TD^2, with the upper-bound penalty on every
    pair (eqs. 8.2, 8.3); pairs drawn by PER on the violation (§8.2.2); L1 head, lr 5e-4.

    L = E_pairs[w (d - d_TD)^2 / d_TD^2] + E_pairs[w max(0, d - d_TD)^2 / d_TD^2]
    """

    name = "td-regression"
    aliases = {"thesis-ch8": {}}
    default_lr = 5e-4
    default_head = "l1"
    auto_bins = 0

    def setup(self, net: Any) -> dict[str, Any]:
        self.pairs = PrioritizedPairSampler(self.dataset, self.rng, alpha=self.config.per_alpha, beta=self.config.per_beta)
        return {}

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        pb = self.pairs.sample(batch)
        d = model.dist(pb.i, pb.j)
        loss, viol = loss_thesis_ch8(d, model.tensor(pb.d_td), model.tensor(pb.weight))
        self.pairs.update(pb.anchor, viol.detach().cpu().numpy())
        return loss, {}

    def state_dict(self) -> dict[str, Any]:
        return {"priority": torch.as_tensor(self.pairs.priority)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.pairs.priority = state["priority"].numpy().astype(np.float64)
        self.pairs._cum = None


@register
class TDDiscounted(Objective):
    """Regression to trajectory distances weighted gamma^d_TD plus the one-step penalty (eqs. 7.9,
    7.10); with the asymmetric Wide Norm head (alias thesis-ch7-wide) eqs. 7.11, 7.12. lr 5e-4.

    L = E_pairs[gamma^d_TD (d - d_TD)^2] + E_(s,s')[max(0, d(s, s') - 1)^2]
    """

    name = "td-discounted"
    aliases = {"thesis-ch7": {}, "thesis-ch7-wide": {"head": "widenorm"}}
    default_lr = 5e-4
    default_head = "l1"
    pairs_per_step = 2

    def setup(self, net: Any) -> dict[str, Any]:
        self.pairs, self.trans = PairSampler(self.dataset, self.rng), TransitionSampler(self.dataset, self.rng)
        return {}

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        pb = self.pairs.sample(batch)
        si, sj, _ = self.trans.sample(batch)
        d = model.dist(np.concatenate([pb.i, si]), np.concatenate([pb.j, sj]))
        return loss_thesis_ch7(d[:batch], model.tensor(pb.d_td), d[batch:], self.config.gamma), {}


@register
class ObservedGraph(Objective):
    """Regression to shortest paths over the dataset's observed transitions (BFS from sampled sources).

    L = E_(u,v)[(d - t)^2 / t^power] (+ max(0, d_far - d)^2 / d_far where no path). Nodes are exact
    observations when they repeat, else groups of noisy observations of one state found by density
    (``aggregate_observations``); each node is fed to phi through its own observations, so phi
    answers for unseen ones. A symmetric head fits min(t(u, v), t(v, u)) (eq. 7.7).
    """

    name = "graph"
    # two max-mean groups: rooms joined in a cycle by one-way doors 0.998 / ratio CV 0.037 (one group
    # 0.984 / 0.061); the six thesis grids stay >= 0.998 (benchmarks/embedding_table.py --set head_groups=2)
    default_head_groups = 2

    def __init__(self, config: "EmbeddingConfig", dataset: Dataset, rng: np.random.Generator, facts: DataFacts) -> None:
        super().__init__(config, dataset, rng, facts)
        if not facts.repeats and facts.groups is None:
            raise BadInput(f"{dataset.source or 'dataset'}: objective 'graph' needs observations that repeat or form separable groups "
                           f"(repeat ratio {facts.repeat_ratio:.3f}, no credible grouping); use --objective qrl")

    def setup(self, net: Any) -> dict[str, Any]:
        groups = self.facts.groups
        graph = transition_graph(self.dataset, self.rng, max_entries=self.config.graph_max_entries,
                                 node_of_obs=None if groups is None else groups[0])
        finite = graph.distances[np.isfinite(graph.distances)]
        self.d_far = float(finite.max() + 1.0) if len(finite) else 1.0
        if getattr(net.head, "symmetric", False) and len(graph.sources) == graph.n_nodes:
            graph.distances = np.minimum(graph.distances, graph.distances.T)  # eq. 7.7
        self.pairs = GraphPairSampler(graph, self.rng)
        return {}

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        i, j, t = self.pairs.sample(batch)
        return loss_graph(model.dist(i, j), model.tensor(t), self.d_far, self.config.graph_power), {}


@register
class QRL(Objective):
    """Quasimetric RL (Wang et al. 2023): spread random pairs apart while every transition stays
    within one step, by a Lagrange multiplier trained by dual ascent.

    max E_(s,g)[-softplus(offset - d(s, g))] s.t. E_(s,s')[relu(d(s, s') - 1)^2] <= eps^2
    """

    name = "qrl"
    pairs_per_step = 2

    def setup(self, net: Any) -> dict[str, Any]:
        cfg = self.config
        self.trans = TransitionSampler(self.dataset, self.rng)
        device = next(net.parameters()).device
        self.lagrange = torch.zeros((), device=device, requires_grad=True)
        self.lam_opt = torch.optim.Adam([self.lagrange], lr=cfg.qrl_lagrange_lr)
        self.offset = 2.0 * float(self.dataset.episode_lengths.max()) + 10.0
        self.step_scale = torch.as_tensor(transition_scale(self.dataset), dtype=torch.float32, device=device)
        self.tie = cfg.qrl_tie > 0 and len(self.dataset.obs_shape) != 3  # the local tie needs the MLP's input features
        self.net = net
        return {}

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        cfg, b = self.config, batch
        si, sj, _ = self.trans.sample(b)
        g = self.rng.integers(len(self.dataset.observations), size=b)
        z = model.embed(np.concatenate([si, sj, g]))
        zs, zn, zg = z[:b], z[b : 2 * b], z[2 * b :]
        d_tie = tie_bound = None
        if self.tie:
            x = model.tensor(self.dataset.observations[si]).reshape(b, -1)
            delta = torch.randn(x.shape, device=x.device) * (cfg.qrl_tie * self.step_scale)
            zt = model.encode(self.net.encoder.features(x + delta))
            d_tie = torch.cat([model.head(zs, zt), model.head(zt, zs)])
            tie_bound = (delta / self.step_scale.clamp_min(1e-9)).abs().sum(-1).repeat(2)
        loss, lam_loss, _ = qrl_objective(model.head(zs, zg), model.head(zs, zn), self.lagrange, cfg.qrl_eps, self.offset,
                                          cfg.qrl_beta, d_tie, tie_bound)
        self.lam_opt.zero_grad(set_to_none=True)
        lam_loss.backward()
        self.lam_opt.step()
        return loss, {"lagrange": torch.nn.functional.softplus(self.lagrange.detach())}  # a tensor: read when logged

    def state_dict(self) -> dict[str, Any]:
        return {"lam_opt": self.lam_opt.state_dict(), "lagrange": self.lagrange.detach().clone()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.lam_opt.load_state_dict(state["lam_opt"])
        with torch.no_grad():
            self.lagrange.copy_(state["lagrange"])


# Objectives in modules of their own, registered after this module's own (the order of --objective's choices).
register(MinTime)
register(Stitch)
