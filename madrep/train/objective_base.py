"""What a MAD embedding objective is: the :class:`Objective` base class, the :class:`PairModel` face of the
network it calls, the :class:`DataFacts` it asks of the dataset, and the output rescaling of objectives
that fit scaled targets. The registry of every objective and the ``--objective auto`` rule are in
:mod:`madrep.train.objectives`.
"""
from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING, Any, Callable, ClassVar

import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.data.coords import Coords
from madrep.data.neighbours import drift_fraction
from madrep.data.samplers import action_coverage, aggregate_observations, repeat_ratio, transition_scale
from madrep.device import as_tensor

if TYPE_CHECKING:
    from .configs import EmbeddingConfig


class PairModel:
    """What an objective may call: phi and d on observations given by dataset index.

    ``embed(idx)`` = phi(obs[idx]); ``head(za, zb)`` = d(za, zb); ``dist(i, j)`` = d(phi(obs[i]),
    phi(obs[j])) with one encoder pass for both sides. ``inputs`` is either a tensor on ``device``
    (the MLP's input features of every observation, computed once when they are small) or the
    observations where they are (numpy, maybe memory-mapped): then only the gathered rows are moved
    to ``device`` (pinned on CUDA) and turned into the encoder's input by ``prepare``, so training
    needs memory for the batch, not for the whole dataset. ``tensor(a)`` puts targets there too.
    """

    def __init__(self, net: Any, inputs: Any, encode: Callable[[torch.Tensor], torch.Tensor],
                 prepare: Callable[[torch.Tensor], torch.Tensor] | None = None, device: torch.device | None = None) -> None:
        self.net, self.inputs, self.encode = net, inputs, encode
        self.prepare = prepare or (lambda x: x if x.dtype == torch.uint8 else x.float())
        self.device = device or torch.device("cpu")

    def tensor(self, a: Any, dtype: torch.dtype = torch.float32) -> torch.Tensor:
        """A numpy batch (targets, weights) as a tensor on the training device."""
        return as_tensor(np.asarray(a), self.device, dtype)

    def embed(self, idx: np.ndarray) -> torch.Tensor:
        if torch.is_tensor(self.inputs):  # a precomputed table, already on the device
            return self.encode(self.prepare(self.inputs[torch.as_tensor(np.asarray(idx), device=self.inputs.device)]))
        return self.encode(self.prepare(as_tensor(self.inputs[np.asarray(idx)], self.device)))

    def head(self, za: torch.Tensor, zb: torch.Tensor) -> torch.Tensor:
        return self.net.head(za, zb)

    def dist(self, i: np.ndarray, j: np.ndarray) -> torch.Tensor:
        z = self.embed(np.concatenate([i, j]))
        return self.net.head(z[: len(i)], z[len(i) :])


class DataFacts:
    """What ``resolve_auto`` and the objectives ask of a dataset, each computed once."""

    def __init__(self, dataset: Dataset, min_repeat: float) -> None:
        self.dataset, self.min_repeat = dataset, float(min_repeat)

    @cached_property
    def repeat_ratio(self) -> float:
        return repeat_ratio(self.dataset)

    @cached_property
    def repeats(self) -> bool:
        return self.repeat_ratio >= self.min_repeat

    @cached_property
    def groups(self) -> tuple[np.ndarray, dict] | None:
        """Noisy observations grouped into states (None when observations repeat or no grouping is credible)."""
        return None if self.repeats else aggregate_observations(self.dataset, transition_scale(self.dataset))

    @cached_property
    def coords(self) -> Coords:
        """The coordinates stitching graphs are built in (``madrep.data.neighbours.Coords``)."""
        return Coords(self.dataset)

    @cached_property
    def drift(self) -> float:
        """How much of the one-step move the observation predicts (``drift_fraction``)."""
        return drift_fraction(self.dataset, coords=self.coords)

    @cached_property
    def coverage(self) -> float | None:
        return action_coverage(self.dataset, None if self.groups is None else self.groups[0])

    def record(self) -> dict[str, Any]:
        """JSON for config.json (only what was computed)."""
        out: dict[str, Any] = {"repeat_ratio": self.repeat_ratio}
        if "groups" in self.__dict__:
            out["observation_groups"] = None if self.groups is None else dict(self.groups[1])
        return out


class Objective:
    """Base class: how pairs are drawn and the loss on them (see the module docstring)."""

    name: ClassVar[str] = ""
    aliases: ClassVar[dict[str, dict[str, Any]]] = {}  # alias -> options it forces, e.g. {"head": "widenorm"}
    default_lr: ClassVar[float] = 3e-3
    default_head: ClassVar[str] = "maxmean"
    default_head_groups: ClassVar[int] = 1  # max-mean groups when --head-groups is 0
    auto_bins: ClassVar[int | None] = None  # radial-basis bins when `auto` picks it (None: by observation size)
    pairs_per_step: ClassVar[int] = 1  # pairs seen per step, in units of the batch (for pairs/s)

    def __init__(self, config: "EmbeddingConfig", dataset: Dataset, rng: np.random.Generator, facts: DataFacts) -> None:
        self.config, self.dataset, self.rng, self.facts = config, dataset, rng, facts

    @classmethod
    def head_for(cls, config: "EmbeddingConfig", facts: DataFacts) -> str:
        """The head used when --head is "" (``default_head``; an objective may decide from the data)."""
        return cls.default_head

    def setup(self, net: Any) -> dict[str, Any]:
        """Build samplers and targets (``net`` is the freshly built MADNet); return JSON info."""
        return {}

    def finalize(self, net: Any) -> None:
        """Called once after the last step, before the weights are saved (e.g. undo a target scaling)."""

    def distance_cap(self) -> float | None:
        """The most the finished embedding answers (output units), or None: beyond its longest target the loss
        only said "no path". Recorded as the summary's ``distance_cap``; the loader clamps every distance to it
        (min(d, cap) of a quasimetric is a quasimetric)."""
        return None

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        """The loss of one step of ``batch`` pairs, and scalars to log with the metrics (floats, or 0-d
        tensors, which the trainer reads only at logging steps: no device sync per step)."""
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        """Extra state a checkpoint must hold to resume bit-identically (tensors / plain values)."""
        return {}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


@torch.no_grad()
def scale_encoder_output(net: Any, k: float) -> None:
    """Multiply the encoder's last linear layer by ``k`` (targets were divided by it while training), so
    distances come out in steps: the max-mean, IQE, Lp and Wide Norm heads are positively homogeneous;
    a head that is not (``iqe-mono``) rescales itself too."""
    last = [m for m in net.encoder.modules() if isinstance(m, torch.nn.Linear)][-1]
    last.weight.mul_(k)
    last.bias.mul_(k)
    if hasattr(net.head, "rescale"):
        net.head.rescale(k)
