"""``madrep.load_embedding(run_dir)``: a trained MAD embedding as a batched numpy function."""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from madrep.errors import RunDirError


class Embedding:
    """A loaded MAD embedding phi and its distance head d.

    ``embed(obs)`` maps observations (B, *obs_shape) -> (B, dim); ``distance(src, dst)`` is the
    directed estimate of d_MAD(src -> dst) for broadcastable batches; a single observation
    (shape ``obs_shape``) is accepted wherever a batch is.
    """

    def __init__(self, net: Any, config: dict[str, Any], path: Path) -> None:
        self.net = net.eval()
        self.config = config
        self.path = path
        self.arch = config["arch"]
        self.obs_shape: tuple[int, ...] = tuple(self.arch["obs_shape"])
        self.dim = int(self.arch["dim"])
        self.head = str(self.arch["head"])
        self.symmetric = bool(getattr(net.head, "symmetric", False))

    def __repr__(self) -> str:
        return f"Embedding({str(self.path)!r}, obs_shape={self.obs_shape}, dim={self.dim}, head={self.head!r})"

    def _batch(self, obs: Any, what: str) -> tuple[np.ndarray, tuple[int, ...]]:
        a = np.asarray(obs)
        k = len(self.obs_shape)
        if a.shape[a.ndim - k :] != self.obs_shape or a.ndim < k:
            raise RunDirError(f"{self.path}: {what} has shape {a.shape}, but the embedding takes observations of shape {self.obs_shape}")
        lead = a.shape[: a.ndim - k]
        return a.reshape((-1, *self.obs_shape)), lead

    def _tensor(self, a: np.ndarray):
        import torch

        return torch.as_tensor(a) if a.dtype == np.uint8 else torch.as_tensor(a, dtype=torch.float32)

    def embed(self, obs: Any, chunk: int = 8192) -> np.ndarray:
        """phi(obs): (..., *obs_shape) -> (..., dim) float32."""
        import torch

        flat, lead = self._batch(obs, "obs")
        out = np.empty((len(flat), self.dim), dtype=np.float32)
        with torch.no_grad():
            for k in range(0, len(flat), chunk):
                out[k : k + chunk] = self.net.embed(self._tensor(flat[k : k + chunk])).numpy()
        return out.reshape(*lead, self.dim)

    def distance_z(self, zs: np.ndarray, zg: np.ndarray) -> np.ndarray:
        """d(z_s, z_g) on embeddings (broadcast over leading dimensions)."""
        import torch

        with torch.no_grad():
            return self.net.head(torch.as_tensor(zs, dtype=torch.float32), torch.as_tensor(zg, dtype=torch.float32)).double().numpy()

    def distance(self, src_obs: Any, dst_obs: Any) -> np.ndarray:
        """Estimated MAD from each ``src_obs`` to the matching ``dst_obs`` (batched, broadcast)."""
        return self.distance_z(self.embed(src_obs), self.embed(dst_obs))

    def pairwise(self, src_obs: Any, dst_obs: Any | None = None, rows: int = 256) -> np.ndarray:
        """Matrix D[a, b] = distance(src_obs[a], dst_obs[b]) (dst defaults to src)."""
        zs = self.embed(src_obs).reshape(-1, self.dim)
        zg = zs if dst_obs is None else self.embed(dst_obs).reshape(-1, self.dim)
        out = np.empty((len(zs), len(zg)))
        for k in range(0, len(zs), rows):
            out[k : k + rows] = self.distance_z(zs[k : k + rows, None, :], zg[None, :, :])
        return out


def load_embedding(run_dir: str | os.PathLike) -> Embedding:
    """Load a finished ``train-embedding`` run: weights checked against their recorded sha256.

    Weights are safetensors (tensors only) and the architecture is rebuilt from config.json, so no
    code from the run directory is ever executed. Raises RunDirError (one line) for a missing,
    unfinished or tampered run.
    """
    from madrep.models import build_mad_net
    from madrep.runs import RunDir

    run = RunDir.open(run_dir, kind="embedding")
    cfg = run.read_config()
    if "arch" not in cfg:
        raise RunDirError(f"{run.path / 'config.json'}: no 'arch' entry; not a train-embedding run")
    try:
        net = build_mad_net(cfg["arch"])
    except (KeyError, TypeError, ValueError) as e:
        raise RunDirError(f"{run.path / 'config.json'}: bad 'arch' entry ({type(e).__name__}: {e})") from None
    tensors = run.load_weights()
    try:
        net.load_state_dict(tensors, strict=True)
    except RuntimeError as e:
        first = str(e).splitlines()[0][:160]
        raise RunDirError(f"{run.path / 'model.safetensors'}: weights do not fit the architecture in config.json ({first})") from None
    return Embedding(net, cfg, run.path)
