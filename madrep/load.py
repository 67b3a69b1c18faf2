"""Every run kind, loaded: the one place that reads a finished run directory back.

``load_embedding``, ``load_dynamics``, ``load_gcsl`` and ``load_compression`` rebuild the network
from config.json's ``arch`` and load sha256-checked safetensors weights: no code from the run
directory is ever executed. Each returns one runtime object with a numpy face (what scripts and
evaluators use) and, where a planner needs it, a torch face. A missing, unfinished, tampered or
malformed run raises :class:`~madrep.errors.RunDirError` (one line, exit status 2 in the CLI): every
file is checked against its schema (:mod:`madrep.schemas`) as it is read, so the loaders index checked
records.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from madrep.centroids import nearest_centroid
from madrep.data.actions import ActionSpec
from madrep.device import as_tensor, resolve_device
from madrep.errors import BadInput, RunDirError
from madrep.runs import RunDir

BULK_ROWS = 1024  # embed_t: frames of a pca encoder from this many at once are projected by ProjectionFeatures.table


def _as_input(a: np.ndarray | torch.Tensor, device: torch.device | None = None) -> torch.Tensor:
    """Observations as the encoders take them, on ``device``: uint8 stays (images), everything else float32.

    Read-only arrays (a memory-mapped or loaded dataset) are wrapped without a copy: the encoders
    never write to their input, so torch's warning about non-writable arrays does not apply.
    """
    if not torch.is_tensor(a):
        a = np.asarray(a)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
            a = torch.as_tensor(a)
    if device is not None and a.device != device:
        a = as_tensor(a, device)
    return a if a.dtype == torch.uint8 else a.float()


# --------------------------------------------------------------------------- embedding
class Embedding:
    """A loaded MAD embedding phi and its distance head d.

    numpy face: ``embed(obs)`` maps observations (..., *obs_shape) -> (..., dim);
    ``distance(src, dst)`` is the directed estimate of d_MAD(src -> dst) for broadcastable batches;
    ``pairwise(A, B)`` the matrix. A single observation (shape ``obs_shape``) is accepted wherever
    a batch is. torch face (no gradients; for planners and shaping): ``embed_t(obs)`` -> (N, dim)
    float32 tensor on ``device``, ``distance_t(zs, zg)`` the head on latent tensors. Every distance
    is at most ``cap`` where the run recorded one (summary ``distance_cap``; ``Objective.distance_cap``).
    """

    def __init__(self, net: Any, config: dict[str, Any], path: Path, weights_sha256: dict[str, str],
                 device: torch.device | None = None, cap: float | None = None) -> None:
        self.device = device or torch.device("cpu")
        self.net = net.to(self.device).eval().requires_grad_(False)
        self.config = config
        self.path = path
        self.weights_sha256 = dict(weights_sha256)
        self.arch = config["arch"]
        self.obs_shape: tuple[int, ...] = tuple(self.arch["obs_shape"])
        self.dim = int(self.arch["dim"])
        self.head = str(self.arch["head"])
        self.symmetric = bool(getattr(net.head, "symmetric", False))
        self.cap = None if cap is None else float(cap)

    def __repr__(self) -> str:
        return f"Embedding({str(self.path)!r}, obs_shape={self.obs_shape}, dim={self.dim}, head={self.head!r})"

    @property
    def identity(self) -> dict[str, Any]:
        """What a run trained on this embedding records about it: path and weights sha256."""
        return {"path": str(self.path.resolve()), "weights_sha256": self.weights_sha256}

    def _batch(self, obs: Any, what: str) -> tuple[np.ndarray, tuple[int, ...]]:
        a = np.asarray(obs)
        k = len(self.obs_shape)
        if a.shape[a.ndim - k :] != self.obs_shape or a.ndim < k:
            raise RunDirError(f"{self.path}: {what} has shape {a.shape}, but the embedding takes observations of shape {self.obs_shape}")
        return a.reshape((-1, *self.obs_shape)), a.shape[: a.ndim - k]

    # torch face
    @torch.no_grad()
    def embed_t(self, obs: np.ndarray | torch.Tensor, chunk: int = 16384) -> torch.Tensor:
        """phi(obs) of a batch (N, *obs_shape) as a float32 tensor (N, dim), in chunks. The principal components of
        many frames (``encoder: pca``) come from :meth:`ProjectionFeatures.table` (sparse differences between frames)."""
        from madrep.models.encoders import ProjectionFeatures

        features = getattr(self.net.encoder, "features", None)
        if isinstance(features, ProjectionFeatures) and not torch.is_tensor(obs) and len(obs) >= BULK_ROWS:
            out = [self.net.encoder.net(features.table(obs[i : i + chunk]).to(self.device)) for i in range(0, len(obs), chunk)]
            return torch.cat(out).float()
        out = [self.net.embed(_as_input(obs[i : i + chunk], self.device)) for i in range(0, len(obs), chunk)]
        return torch.cat(out).float() if out else torch.zeros(0, self.dim, device=self.device)

    def distance_t(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        """d(z_s, z_g) on latent tensors (broadcast over leading dimensions), at most ``cap``."""
        d = self.net.head(zs, zg)
        return d if self.cap is None else d.clamp(max=self.cap)

    # numpy face
    def embed(self, obs: Any, chunk: int = 8192) -> np.ndarray:
        """phi(obs): (..., *obs_shape) -> (..., dim) float32."""
        flat, lead = self._batch(obs, "obs")
        return self.embed_t(flat, chunk).cpu().numpy().reshape(*lead, self.dim)

    def distance_z(self, zs: np.ndarray, zg: np.ndarray) -> np.ndarray:
        """d(z_s, z_g) on embeddings (broadcast over leading dimensions)."""
        with torch.no_grad():
            dev = self.device
            return self.distance_t(as_tensor(zs, dev, torch.float32), as_tensor(zg, dev, torch.float32)).double().cpu().numpy()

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


def _open(run_dir: str | os.PathLike, kind: str) -> tuple[RunDir, dict[str, Any]]:
    run = RunDir.open(run_dir, kind=kind)
    return run, run.read_config()


def _malformed(run: RunDir, kind: str, e: Exception) -> RunDirError:
    return RunDirError(f"{run.path / 'config.json'}: malformed {kind} config ({type(e).__name__}: {e})")


def load_embedding(run_dir: str | os.PathLike, device: str | torch.device = "cpu") -> Embedding:
    """Load a finished ``train-embedding`` run onto ``device`` (``auto``, ``cpu``, ``cuda[:N]``)."""
    from madrep.models import build_mad_net

    run, cfg = _open(run_dir, "embedding")
    try:
        net = build_mad_net(cfg["arch"])
    except (KeyError, TypeError, ValueError) as e:  # the schema checks types; a head name it cannot check
        raise _malformed(run, "embedding", e) from None
    run.load_into(net)
    summary = run.read_summary()  # distance_cap, when recorded, is a positive finite number (schema)
    cap = summary.get("distance_cap")
    return Embedding(net, cfg, run.path, summary.get("weights_sha256") or {}, resolve_device(device), cap)


# --------------------------------------------------------------------------- dynamics
@dataclass
class Dynamics:
    """A loaded latent transition model rho_zeta, its action space and the embedding it was trained on."""

    path: Path
    model: Any  # madrep.models.dynamics.TransitionModel
    action_spec: ActionSpec
    embedding: dict[str, Any]
    obs_shape: tuple[int, ...]
    config: dict[str, Any]

    def check_embedding(self, embedding: Embedding) -> None:
        """RunDirError unless ``embedding`` is the one this model was trained on (weights sha256)."""
        if self.embedding.get("weights_sha256") != embedding.weights_sha256:
            raise RunDirError(f"{self.path / 'config.json'}: dynamics was trained on embedding {self.embedding.get('path')}"
                              f" (weights sha256 differs from {embedding.path})")

    @torch.no_grad()
    def predict(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """rho_zeta(z, a)."""
        return self.model(z, a)


def load_dynamics(run_dir: str | os.PathLike, device: str | torch.device = "cpu") -> Dynamics:
    """Load a finished ``train-dynamics`` run onto ``device``."""
    from madrep.models.dynamics import TransitionModel
    from madrep.models.encoders import hidden_widths

    run, cfg = _open(run_dir, "dynamics")
    try:
        spec = ActionSpec.from_dict(cfg["action_spec"])
        arch = cfg["arch"]
        model = TransitionModel(cfg["latent_dim"], spec.dim, spec.discrete, hidden_widths(arch),
                                arch.get("activation", "silu"))  # runs before the option were SiLU
    except (KeyError, TypeError, ValueError) as e:  # an activation name the schema cannot check
        raise _malformed(run, "dynamics", e) from None
    run.load_into(model)
    model.to(resolve_device(device)).eval().requires_grad_(False)
    return Dynamics(run.path, model, spec, dict(cfg["embedding"]), tuple(cfg.get("obs_shape", ())), cfg)


# --------------------------------------------------------------------------- GCSL
@dataclass
class GCSL:
    """A loaded GCSL / GCSL-TVP policy with its action space."""

    path: Path
    policy: Any  # madrep.models.policy.GCSLPolicy
    action_spec: ActionSpec
    obs_shape: tuple[int, ...]
    tvp: bool
    horizon: int
    config: dict[str, Any]
    device: torch.device = torch.device("cpu")

    @torch.no_grad()
    def act(self, obs: np.ndarray, goal: np.ndarray, h: np.ndarray | None = None) -> np.ndarray:
        """Greedy actions for batches of observations, goals and (TVP) remaining horizons."""
        dev = self.device
        s = as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), dev)
        g = as_tensor(np.asarray(goal, dtype=np.float32).reshape(len(goal), -1), dev)
        ht = None
        if self.tvp:
            hh = np.ones(len(obs)) * self.horizon if h is None else np.asarray(h, dtype=np.float64)
            ht = as_tensor(np.clip(hh, 1, self.horizon).astype(np.float32), dev)
        return self.policy.act(s, g, ht).cpu().numpy()


def load_gcsl(run_dir: str | os.PathLike, device: str | torch.device = "cpu") -> GCSL:
    """Load a finished ``train-gcsl`` run onto ``device``."""
    from madrep.models.policy import GCSLPolicy, policy_encoder

    run, cfg = _open(run_dir, "gcsl")
    spec = ActionSpec.from_dict(cfg["action_spec"])
    arch = cfg["arch"]
    try:
        policy = GCSLPolicy(arch["obs_dim"], spec.dim, spec.discrete, tuple(arch["hidden"]), cfg["tvp"], arch["horizon"],
                            encoder=policy_encoder({**arch, "obs_shape": cfg.get("obs_shape", ())}), obs_shape=cfg.get("obs_shape"))
    except (TypeError, ValueError, RuntimeError) as e:  # sizes the schema lets through but torch refuses (0 actions)
        raise _malformed(run, "gcsl", e) from None
    run.load_into(policy)
    dev = resolve_device(device)
    policy.to(dev).eval().requires_grad_(False)
    return GCSL(run.path, policy, spec, tuple(cfg.get("obs_shape", ())), cfg["tvp"], arch["horizon"], cfg, dev)


# --------------------------------------------------------------------------- compression
class Compression:
    """A trained compression function: ``probs(obs)`` = f_psi(.|s), ``region(obs)`` = g(s) = argmax (§6.1.2)."""

    def __init__(self, net: torch.nn.Module, arch: dict[str, Any], source: str = "", device: torch.device | None = None,
                 config: dict[str, Any] | None = None) -> None:
        self.device = device or next(net.parameters()).device
        self.net, self.arch, self.source, self.config = net.to(self.device).eval(), dict(arch), source, dict(config or {})
        self.obs_shape = tuple(int(k) for k in arch["obs_shape"])
        self.n_regions = int(arch["n_regions"])

    def _check(self, obs: np.ndarray) -> np.ndarray:
        obs = np.asarray(obs)
        if tuple(obs.shape[1:]) != self.obs_shape:
            raise BadInput(f"{self.source or 'compression run'}: trained on observations of shape {self.obs_shape}, got {tuple(obs.shape[1:])}")
        return obs

    @torch.no_grad()
    def logits(self, obs: np.ndarray, batch: int = 4096) -> np.ndarray:
        obs = self._check(obs)
        out = [self.net(as_tensor(obs[i : i + batch], self.device)).cpu().numpy() for i in range(0, len(obs), batch)]
        return np.concatenate(out) if out else np.zeros((0, self.n_regions), np.float32)

    def probs(self, obs: np.ndarray) -> np.ndarray:
        """f_psi(z|s) of each observation, (N, |Z|)."""
        return torch.softmax(torch.as_tensor(self.logits(obs)), dim=-1).numpy()

    def region(self, obs: np.ndarray) -> np.ndarray:
        """The deterministic compression g(s) = argmax_z f_psi(z|s) (§6.1.2), (N,) int64."""
        return self.logits(obs).argmax(-1).astype(np.int64)


def load_compression(run_dir: str | os.PathLike, device: str | torch.device = "cpu") -> Compression:
    """Load a finished ``train-compression`` run onto ``device``."""
    from madrep.models.compression import build_compression_net

    run, cfg = _open(run_dir, "compression")
    arch = cfg["arch"]
    try:
        net = build_compression_net(arch)
    except (KeyError, TypeError, ValueError) as e:  # live of the wrong length: the schema checks each entry
        raise _malformed(run, "compression", e) from None
    run.load_into(net)
    return Compression(net, arch, source=str(run.path), device=resolve_device(device), config=cfg)


# --------------------------------------------------------------------------- partitions
class RegionFunction:
    """g(obs) -> region ids of a saved partition: a MAD centroid run (g(s, C), eq. 7.13) or a
    compression run (g(s) = argmax_z f_psi(z|s), §6.1.2). ``source`` is the run; ``made_from``
    the embedding (centroid runs) or dataset (compression runs) it was built from."""

    def __init__(self, kind: str, n_regions: int, obs_shape: tuple[int, ...], assign: Any, source: str, made_from: dict[str, Any]) -> None:
        self.kind, self.n_regions, self.obs_shape = kind, int(n_regions), tuple(obs_shape)
        self._assign, self.source, self.made_from = assign, source, dict(made_from or {})

    def __repr__(self) -> str:
        return f"RegionFunction({self.source!r}, kind={self.kind!r}, n_regions={self.n_regions})"

    def __call__(self, obs: Any) -> np.ndarray:
        a = np.asarray(obs)
        single = a.shape == self.obs_shape
        a = a.reshape((-1, *self.obs_shape)) if single else a
        if tuple(a.shape[1:]) != self.obs_shape:
            raise BadInput(f"{self.source}: partition takes observations of shape {self.obs_shape}, got {tuple(a.shape[1:])}")
        out = np.asarray(self._assign(a), dtype=np.int64)
        return out[0] if single else out

    assign = __call__


def load_partition(run_dir: str | os.PathLike) -> RegionFunction:
    """One loader for every saved partition: a ``train-partition`` (MAD centroids) or a
    ``train-compression`` run, as ``g(obs) -> region``."""
    run = RunDir.open(run_dir)
    cfg = run.read_config()
    kind = cfg.get("kind")
    if kind == "compression":
        comp = load_compression(run_dir)
        return RegionFunction("compression", comp.n_regions, comp.obs_shape, comp.region, str(run.path), {"dataset": cfg.get("dataset")})
    if kind != "partition":
        raise RunDirError(f"{run.path / 'config.json'}: kind is '{kind}', expected a 'partition' or 'compression' run")
    emb_rec = cfg["embedding"]
    emb = load_embedding(emb_rec["path"])
    if emb.weights_sha256 != emb_rec.get("weights_sha256"):
        raise RunDirError(f"{run.path / 'config.json'}: embedding {emb_rec['path']} changed since the partition was built (weights sha256 differs)")
    cent = run.load_weights("centroids.safetensors")["centroids"].numpy()
    zc = emb.embed(cent)

    def assign(obs: np.ndarray) -> np.ndarray:
        z = emb.embed(obs)
        return nearest_centroid(emb.distance_z(zc[:, None, :], z[None, :, :]))

    return RegionFunction("mad_centroids", len(cent), emb.obs_shape, assign, str(run.path), {"embedding": emb_rec})


# --------------------------------------------------------------------------- agent runs
@dataclass
class AgentRun:
    """A finished ``train-agent`` run: its learning curve (one row per episode) and summary."""

    path: Path
    agent: str
    env_id: str
    seed: int
    steps: int
    curve: dict[str, np.ndarray]  # step, episode, return, length
    summary: dict[str, Any]
    option_graph: dict[str, Any]


def load_agent_run(run_dir: str | os.PathLike) -> AgentRun:
    """Load a finished ``train-agent`` run (curve.csv, option_graph.json, summary.json)."""
    import csv
    import json

    from madrep.schemas import OptionGraph, check

    run, cfg = _open(run_dir, "agent")
    p = run.path / "curve.csv"
    try:
        with open(p, newline="") as f:
            rows = list(csv.DictReader(f))
        curve = {k: np.array([float(r[k]) for r in rows], dtype=np.float64) for k in ("step", "episode", "return", "length")}
        g = run.path / "option_graph.json"
        try:
            graph = json.loads(g.read_text())
        except ValueError as e:
            raise RunDirError(f"{g}: not valid JSON ({type(e).__name__})") from None
        check(OptionGraph, graph, g)
        conf = cfg["config"]
        name = str(conf["agent"]) + ("-co" if conf.get("controllability") and conf["agent"] == "invariant-hrl" else "")
        # ch. 5 labels: HRL-CO, transfer vs from scratch (Figs 5.5, 5.6); hrl-transfer says so in its name
        name += "+transfer" if conf.get("transfer") not in (None, "", "auto") and conf["agent"] != "hrl-transfer" else ""
        return AgentRun(run.path, name, cfg["env_id"], conf["seed"], conf["steps"], curve,
                        run.read_summary(), graph)
    except FileNotFoundError as e:
        raise RunDirError(f"{e.filename}: missing from the agent run") from None
    except (KeyError, ValueError, TypeError) as e:
        raise RunDirError(f"{p}: malformed agent run ({type(e).__name__}: {e})") from None
