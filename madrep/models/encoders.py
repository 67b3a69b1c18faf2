"""Encoders phi_theta: observation -> R^dim (thesis §7.1.2). MLP for vectors; for images a registry of networks
(:data:`FRAME_ENCODERS`: ``cnn``, ``cnn-s4``, ``cnn-thesis`` (Table 6.1), ``drq``, ``impala``) and DrQ's random shift.

Vector inputs are first standardised with statistics of the training data (stored in the run, so
a loaded embedding reproduces them) and optionally expanded into per-coordinate radial-basis
features ("soft one-hot bins" spanning the data range). The expansion lets a small MLP cut sharply
at walls that separate observations which are close in input space, while staying a smooth
function that answers for observations never seen (jittered or continuous states).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np
import torch
from torch import nn


class InputFeatures(nn.Module):
    """x -> [(x - mean) / std, rbf_1(x_1) .. rbf_B(x_1), .., rbf_B(x_n)].

    rbf_b(x_i) = exp(-((x_i - c_ib) / w_i)^2 / 2) (0 below 1e-4) with B centres c_ib evenly spread over the data
    range [low_i, high_i] and width w_i = (high_i - low_i) / (B - 1). Coordinates that take a single
    value in the data get no bins (their width would be 0).
    """

    def __init__(self, low: torch.Tensor, high: torch.Tensor, mean: torch.Tensor, std: torch.Tensor, bins: int = 0) -> None:
        super().__init__()
        self.register_buffer("mean", mean.float().clone())
        self.register_buffer("std", std.float().clamp_min(1e-6).clone())
        self.bins = int(bins)
        span = (high - low).float()
        live = span > 1e-6
        self.register_buffer("live", live.clone())
        if self.bins > 1:
            t = torch.linspace(0.0, 1.0, self.bins)
            centres = low.float()[:, None] + span[:, None] * t[None, :]
            width = (span / (self.bins - 1)).clamp_min(1e-6)
            self.register_buffer("centres", centres[live])
            self.register_buffer("width", width[live])
        self.out_dim = int(mean.numel()) + (int(live.sum()) * self.bins if self.bins > 1 else 0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        rbf = (self.centres, self.width) if self.bins > 1 else None
        return input_features(x.float(), self.mean, self.std, self.live, rbf, torch)

    def arrays(self) -> dict:
        """The buffers as numpy arrays, for :func:`input_features` with ``xp=numpy`` (the numpy Q-networks)."""
        return {k: v.numpy().copy() for k, v in self.named_buffers()}


def radial_basis(u, xp):
    """exp(-u²/2) of the scaled distances ``u`` to the centres, its tails below 1e-4 set to 0 (tiny values would be
    denormal floats, which slow matmuls ~3x); torch (``xp=torch``) or numpy."""
    r = xp.exp(-0.5 * (u * u))
    return xp.where(r < 1e-4, xp.zeros_like(r), r)


def input_features(x, mean, std, live, rbf, xp):
    """The map of :class:`InputFeatures` on torch tensors (``xp=torch``) or numpy arrays (``xp=numpy``):
    [(x - mean) / std, rbf_b(x_i) for the live coordinates i], ``rbf = (centres, width)`` or None (no bins)."""
    feats = [(x - mean) / std]
    if rbf is not None:
        centres, width = rbf
        r = radial_basis((x[..., live, None] - centres) / width[:, None], xp)
        feats.append(r.reshape(*r.shape[:-2], -1))
    return xp.concatenate(feats, axis=-1)


def hidden_widths(arch: dict[str, Any]) -> tuple[int, ...]:
    """The hidden-layer widths a run's ``arch`` records: a list, or (runs written before ``--hidden`` took
    widths) one width and a layer count (``"hidden": 128, "layers": 2`` = 128,128)."""
    hidden = arch["hidden"]
    if isinstance(hidden, (list, tuple)):
        return tuple(int(w) for w in hidden)
    return (int(hidden),) * int(arch.get("layers", 2))


def mlp(n_in: int, widths: Sequence[int], n_out: int, act: type[nn.Module] = nn.ReLU, batchnorm_last: bool = False) -> nn.Sequential:
    """(Linear(w) [BatchNorm1d on the last] act) for each hidden width w, then Linear(n_out)."""
    mods: list[nn.Module] = []
    n = n_in
    for i, w in enumerate(widths):
        mods.append(nn.Linear(n, int(w)))
        if batchnorm_last and i == len(widths) - 1:
            mods.append(nn.BatchNorm1d(int(w)))
        mods.append(act())
        n = int(w)
    mods.append(nn.Linear(n, n_out))
    return nn.Sequential(*mods)


class ProjectionFeatures(nn.Module):
    """x -> ((x * scale - mean) @ axes) / std: a fixed projection of frames (or any wide input) on their top
    principal components (computed from a sample of the training data; buffers, saved with the weights).

    The features of frames no gradient reaches: the trainer computes them once for the dataset when the table
    is small (``madrep.train.mad_embedding``), so an MLP on them trains at the speed of a vector observation.
    """

    def __init__(self, mean: torch.Tensor, axes: torch.Tensor, std: torch.Tensor, scale: float = 1.0) -> None:
        super().__init__()
        self.scale = float(scale)
        self.register_buffer("mean", mean.float().clone())
        self.register_buffer("axes", axes.float().clone())
        self.register_buffer("std", std.float().clamp_min(1e-6).clone())
        self.out_dim = int(axes.shape[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return ((x.flatten(1).float() * self.scale - self.mean) @ self.axes) / self.std

    def table(self, x: np.ndarray) -> torch.Tensor:
        """forward() of a whole array of observations (a dataset's frames, memory-mapped or not) on the CPU, by
        :func:`madrep.projection.project_rows` (sparse differences between frames of a fixed background)."""
        from madrep.projection import project_rows

        axes, mean, std = self.axes.cpu(), self.mean.cpu(), self.std.cpu()
        return torch.from_numpy(project_rows(x, (axes * self.scale / std).numpy()) - ((mean @ axes) / std).numpy())


class MLPEncoder(nn.Module):
    """phi(x) = MLP(InputFeatures(x)) for flat vector observations."""

    def __init__(self, features: InputFeatures, dim: int = 64, hidden: Sequence[int] = (256, 256)) -> None:
        super().__init__()
        self.features = features
        self.net = mlp(features.out_dim, hidden, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.features(x.flatten(1) if x.dim() > 2 else x))


def random_shift(x: torch.Tensor, pad: int, channels_last: bool) -> torch.Tensor:
    """DrQ's random shift (Yarats et al. 2021): every frame of the batch moved by its own integer offset (dy, dx),
    uniform in [-pad, pad]^2, the edge pixels repeated: the same as padding by ``pad`` (replicate) and cropping H x W
    back at a random corner. One gather for the whole batch, any dtype (uint8 frames stay uint8); ``x`` is
    (B, H, W, C) when ``channels_last``, else (B, C, H, W), and so is the result."""
    b = x.shape[0]
    h, w = (x.shape[1], x.shape[2]) if channels_last else (x.shape[2], x.shape[3])
    d = torch.randint(-pad, pad + 1, (2, b), device=x.device)
    rows = (torch.arange(h, device=x.device)[None, :] + d[0][:, None]).clamp_(0, h - 1)
    cols = (torch.arange(w, device=x.device)[None, :] + d[1][:, None]).clamp_(0, w - 1)
    bi = torch.arange(b, device=x.device)[:, None, None]
    if channels_last:
        return x[bi, rows[:, :, None], cols[:, None, :]]
    return x[bi, :, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)  # the indexed dims come first: (B, H, W, C)


def frame_layout(obs_shape: tuple[int, ...]) -> tuple[bool, int, int]:
    """(channels last, height, width) of frames of ``obs_shape``: (H, W, C) when the last axis has at most 4
    entries (grey, RGB, RGBA), else (C, H, W)."""
    last = obs_shape[-1] <= 4
    return last, int(obs_shape[0] if last else obs_shape[1]), int(obs_shape[1] if last else obs_shape[2])


AUGMENTS = {"none": 0, "shift": 4}  # --augment: the random shift's largest offset in pixels (DrQ's pad 4)
FRAME_ENCODERS: dict[str, type["FrameEncoder"]] = {}  # --encoder NAME for frames: the registry of image networks


def frame_encoder(cls: type["FrameEncoder"]) -> type["FrameEncoder"]:
    """Class decorator: register an image network under its ``name`` (``--encoder NAME`` accepts it at once)."""
    FRAME_ENCODERS[cls.name] = cls
    return cls


class FrameEncoder(nn.Module):
    """phi(x) for image observations (H, W, C) or (C, H, W): pixels times ``scale``, a convolutional trunk
    (:meth:`trunk`), then a projection to ``dim`` (:meth:`projection`). A new network is a subclass with a
    ``name`` and a trunk, decorated with :func:`frame_encoder`.

    ``augment``: a key of :data:`AUGMENTS`; ``shift`` applies :func:`random_shift` (4 px) to every frame while
    the module is in training mode (never in eval mode: a loaded embedding answers the frame it is given).
    ``channels_last``: the convolutions run on NHWC tensors (frames stored (H, W, C) are NHWC already, so no
    copy; measured faster on CPU: benchmarks/bench_cnn.py).
    """

    name = ""
    description = ""
    min_side = 1  # the smallest frame height and width the trunk takes

    def __init__(self, obs_shape: tuple[int, ...], dim: int = 64, hidden: int = 256, channels_last: bool | None = None,
                 scale: float = 1.0 / 255.0, augment: str = "none", memory_channels_last: bool = True) -> None:
        super().__init__()
        self.scale = float(scale)
        if len(obs_shape) != 3:
            raise ValueError(f"{type(self).__name__} needs (H, W, C) or (C, H, W) observations, got shape {obs_shape}")
        if augment not in AUGMENTS:
            raise ValueError(f"augment {augment!r}: expected one of {sorted(AUGMENTS)}")
        self.shift = AUGMENTS[augment]
        self.channels_last = frame_layout(obs_shape)[0] if channels_last is None else channels_last
        self.memory_channels_last = bool(memory_channels_last)
        c, h, w = (obs_shape[2], obs_shape[0], obs_shape[1]) if self.channels_last else obs_shape
        if min(h, w) < self.min_side:
            raise ValueError(f"encoder {self.name}: needs frames of at least {self.min_side} x {self.min_side} pixels, got {h} x {w}")
        self.conv = self.trunk(c)
        with torch.no_grad():
            n = self.conv(torch.zeros(1, c, h, w)).numel()
        self.head = self.projection(n, int(hidden), int(dim))
        if self.memory_channels_last:
            self.conv.to(memory_format=torch.channels_last)

    def trunk(self, c: int) -> nn.Module:
        raise NotImplementedError

    def projection(self, n: int, hidden: int, dim: int) -> nn.Module:
        """Flatten, Linear(n, hidden), ReLU, Linear(hidden, dim)."""
        return nn.Sequential(nn.Flatten(), nn.Linear(n, hidden), nn.ReLU(), nn.Linear(hidden, dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if self.shift and self.training:
            x = random_shift(x, self.shift, self.channels_last)
        x = x.float() * self.scale
        if self.channels_last:
            x = x.permute(0, 3, 1, 2)  # an NCHW view with NHWC strides
        x = x.contiguous(memory_format=torch.channels_last if self.memory_channels_last else torch.contiguous_format)
        return self.head(self.conv(x))


@frame_encoder
class CNNEncoder(FrameEncoder):
    """Three 3x3 convolutions (32 stride 2, 64 stride 2, 64), ReLU, then Linear(hidden), ReLU, Linear(dim)."""

    name = "cnn"
    description = "three 3x3 convolutions, strides 2, 2, 1"

    def trunk(self, c: int) -> nn.Module:
        return nn.Sequential(
            nn.Conv2d(c, 32, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1), nn.ReLU(),
        )


@frame_encoder
class StridedStemEncoder(FrameEncoder):
    """The ``cnn`` with a 4x4 stride-4 stem: 4x4/4 (32), 3x3/2 (64), 3x3 (64), ReLU; then the ``cnn``'s projection.
    A quarter of the ``cnn``'s work per frame; the stem sees every pixel once."""

    name = "cnn-s4"
    description = "the cnn with a 4x4 stride-4 stem"
    min_side = 4

    def trunk(self, c: int) -> nn.Module:
        return nn.Sequential(
            nn.Conv2d(c, 32, 4, stride=4), nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1), nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=1, padding=1), nn.ReLU(),
        )


@frame_encoder
class ThesisEncoder(FrameEncoder):
    """The compression network of the thesis' Table 6.1: CONV1(16, 1x1) BN, CONV2(32, 5x5) BN, CONV3(32, 3x3) BN
    (stride 1, sizes kept), FC1(hidden) BatchNorm1d, FC(dim), SELU activations."""

    name = "cnn-thesis"
    description = "Table 6.1: 1x1 (16), 5x5 (32), 3x3 (32), stride 1, BatchNorm, SELU"

    def trunk(self, c: int) -> nn.Module:
        return nn.Sequential(
            nn.Conv2d(c, 16, 1), nn.BatchNorm2d(16), nn.SELU(),
            nn.Conv2d(16, 32, 5, padding=2), nn.BatchNorm2d(32), nn.SELU(),
            nn.Conv2d(32, 32, 3, padding=1), nn.BatchNorm2d(32), nn.SELU(),
        )

    def projection(self, n: int, hidden: int, dim: int) -> nn.Module:
        return nn.Sequential(nn.Flatten(), nn.Linear(n, hidden), nn.BatchNorm1d(hidden), nn.SELU(), nn.Linear(hidden, dim))


@frame_encoder
class DrQEncoder(FrameEncoder):
    """DrQ's encoder (Yarats et al. 2021, after SAC-AE): 3x3 convolutions of 32 channels, stride 2 then three of
    stride 1, no padding, ReLU; Linear(hidden), LayerNorm, tanh; then Linear(dim)."""

    name = "drq"
    description = "DrQ: four 3x3 convolutions of 32, strides 2, 1, 1, 1; LayerNorm, tanh"
    min_side = 15  # no padding: (15 - 3) // 2 + 1 = 7 rows left for the three 3x3 convolutions

    def trunk(self, c: int) -> nn.Module:
        return nn.Sequential(
            nn.Conv2d(c, 32, 3, stride=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3), nn.ReLU(),
            nn.Conv2d(32, 32, 3), nn.ReLU(),
            nn.Conv2d(32, 32, 3), nn.ReLU(),
        )

    def projection(self, n: int, hidden: int, dim: int) -> nn.Module:
        return nn.Sequential(nn.Flatten(), nn.Linear(n, hidden), nn.LayerNorm(hidden), nn.Tanh(), nn.Linear(hidden, dim))


class _Residual(nn.Module):
    """x + conv(relu(conv(relu(x)))), 3x3 convolutions keeping the channels (IMPALA's residual block)."""

    def __init__(self, c: int) -> None:
        super().__init__()
        self.body = nn.Sequential(nn.ReLU(), nn.Conv2d(c, c, 3, padding=1), nn.ReLU(), nn.Conv2d(c, c, 3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)


@frame_encoder
class ImpalaEncoder(FrameEncoder):
    """The IMPALA encoder (Espeholt et al. 2018): three stacks of 16, 32, 32 channels, each a 3x3 convolution,
    3x3 max-pool of stride 2 and two residual blocks; ReLU; then Linear(hidden), ReLU, Linear(dim)."""

    name = "impala"
    description = "IMPALA: three conv + max-pool + two residual blocks stacks (16, 32, 32)"

    def trunk(self, c: int) -> nn.Module:
        mods: list[nn.Module] = []
        for out in (16, 32, 32):
            mods += [nn.Conv2d(c, out, 3, padding=1), nn.MaxPool2d(3, stride=2, padding=1), _Residual(out), _Residual(out)]
            c = out
        return nn.Sequential(*mods, nn.ReLU())


def build_frame_encoder(name: str, obs_shape: tuple[int, ...], dim: int, hidden: int, scale: float = 1.0 / 255.0,
                        augment: str = "none") -> FrameEncoder:
    """The registered image network ``name`` (a key of :data:`FRAME_ENCODERS`)."""
    if name not in FRAME_ENCODERS:
        raise ValueError(f"encoder {name!r}: expected one of {sorted(FRAME_ENCODERS)}")
    return FRAME_ENCODERS[name](tuple(obs_shape), dim=dim, hidden=hidden, scale=scale, augment=augment)


def default_bins(obs_dim: int) -> int:
    """Radial-basis bins per coordinate: many for low-dimensional states, none for wide inputs."""
    if obs_dim <= 4:
        return 32
    if obs_dim <= 16:
        return 8
    return 0


