"""``madrep train-dynamics``: the latent transition model ρ_ζ(φ(s), a) ≈ φ(s') with φ frozen (§8.1.1, §8.2.3).

The embedding φ is taken from a MAD embedding run and never trained here; every observation of the
dataset is embedded once, then ρ_ζ is fitted on (φ(s_t), a_t, φ(s_{t+1})) of the training episodes
(eq. 8.7). Held-out episodes give the one- and multi-step prediction errors of ``summary.json``.
The run records the embedding run's path and weights sha256, so a planner can refuse a dynamics run
that was trained on another embedding.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import gymnasium as gym
import numpy as np
import torch

from madrep.data.dataset import Dataset
from madrep.errors import BadInput, RunDirError
from madrep.models.dynamics import DynamicsConfig, TransitionModel, transition_loss
from madrep.runs import RunDir, seed_everything, set_threads

KIND = "dynamics"


# ---------------------------------------------------------------------------- the frozen embedding
class Latent:
    """Torch-level access to a MAD embedding run: φ on observations and the head's d on latents.

    Wraps the object of ``madrep.load_embedding``: uses its torch encoder and distance head when it
    exposes them (``net.encoder`` / ``net.head`` of a :class:`madrep.models.MADNet`), otherwise its
    numpy ``embed`` and the L1 distance of eq. 8.1.
    """

    def __init__(self, run_dir: str | os.PathLike, embedding: Any) -> None:
        self.run_dir = Path(run_dir)
        self.embedding = embedding
        net = _find_net(embedding)
        self.encoder = getattr(net, "encoder", None) if net is not None else None
        self.head = getattr(net, "head", None) if net is not None else None
        for m in (self.encoder, self.head):
            if isinstance(m, torch.nn.Module):
                m.eval().requires_grad_(False)
        summary = RunDir(self.run_dir).read_summary()
        self.weights_sha256: dict[str, str] = dict(summary.get("weights_sha256") or {})
        self.config = RunDir(self.run_dir).read_config()

    @property
    def identity(self) -> dict[str, Any]:
        """What a dynamics run records about its embedding: path and weights sha256."""
        return {"path": str(self.run_dir.resolve()), "weights_sha256": self.weights_sha256}

    @torch.no_grad()
    def embed(self, obs: np.ndarray | torch.Tensor, chunk: int = 16384) -> torch.Tensor:
        """φ_θ(s) of a batch of observations as a float32 tensor (N, D), in chunks."""
        n = len(obs)
        out = []
        for i in range(0, max(n, 1), chunk):
            part = obs[i : i + chunk]
            if self.encoder is not None:
                z = self.encoder(torch.as_tensor(np.asarray(part)) if not torch.is_tensor(part) else part)
            else:
                z = torch.as_tensor(np.asarray(self.embedding.embed(np.asarray(part))), dtype=torch.float32)
            out.append(z.float())
        return torch.cat(out) if out else torch.zeros(0)

    def distance(self, zs: torch.Tensor, zg: torch.Tensor) -> torch.Tensor:
        """d(z_s, z_g): the embedding head's directed distance (L1 when the run exposes no head)."""
        if self.head is not None:
            return self.head(zs, zg)
        return (zg - zs).abs().sum(-1)


def _find_net(embedding: Any) -> Any:
    for name in ("net", "model", "module", "mad_net"):
        net = getattr(embedding, name, None)
        if net is not None and hasattr(net, "encoder") and hasattr(net, "head"):
            return net
    if hasattr(embedding, "encoder") and hasattr(embedding, "head"):
        return embedding
    return None


def open_embedding(run_dir: str | os.PathLike) -> Latent:
    """Load a MAD embedding run with torch access for training and planning.

    Uses ``madrep.load_embedding`` and its torch network when it exposes one; otherwise rebuilds the
    :class:`madrep.models.MADNet` from the run's recorded ``arch`` and its sha256-checked weights.
    """
    run = RunDir.open(run_dir, "embedding")
    try:
        import madrep

        embedding = madrep.load_embedding(run_dir)
    except (ImportError, AttributeError):
        embedding = None
    if embedding is None or _find_net(embedding) is None:
        from madrep.models.embedding import build_mad_net

        arch = run.read_config().get("arch")
        if not isinstance(arch, dict):
            raise RunDirError(f"{run.path / 'config.json'}: no 'arch' to rebuild the embedding network from")
        net = build_mad_net(arch)
        run.load_into(net)
        embedding = embedding if embedding is not None else net
        if _find_net(embedding) is None:
            embedding.net = net
    return Latent(run_dir, embedding)


# ---------------------------------------------------------------------------- actions
@dataclass
class ActionSpec:
    """The action space a model was trained for: ``n`` discrete actions, or a box [low, high]."""

    discrete: bool
    n: int = 0
    low: list[float] | None = None
    high: list[float] | None = None

    @property
    def dim(self) -> int:
        """Width of the encoded action (one-hot size, or the box dimension)."""
        return self.n if self.discrete else len(self.low or [])

    def to_dict(self) -> dict[str, Any]:
        return {"discrete": self.discrete, "n": self.n, "low": self.low, "high": self.high}

    @staticmethod
    def from_dict(d: dict[str, Any]) -> "ActionSpec":
        return ActionSpec(bool(d["discrete"]), int(d.get("n") or 0), d.get("low"), d.get("high"))

    def check_env(self, space: gym.Space, where: str) -> None:
        """BadInput unless ``space`` is the action space this spec describes."""
        if self.discrete:
            if not isinstance(space, gym.spaces.Discrete) or int(space.n) < self.n:
                raise BadInput(f"{where}: trained for Discrete({self.n}) actions, the env has {space}")
        elif not isinstance(space, gym.spaces.Box) or int(np.prod(space.shape)) != len(self.low or []):
            raise BadInput(f"{where}: trained for {len(self.low or [])}-d box actions, the env has {space}")


def action_spec(dataset: Dataset) -> ActionSpec:
    """The dataset's action space: from its metadata when recorded, else inferred from the actions."""
    from madrep.data.spaces import deserialize

    try:
        space = deserialize(dataset.metadata.get("action_space"))
    except Exception:  # unreadable metadata: fall back on the arrays
        space = None
    if dataset.discrete_actions:
        if dataset.actions.ndim != 1:
            raise BadInput(f"{dataset.source or 'dataset'}: actions: multi-discrete actions are not supported")
        n = int(space.n) if isinstance(space, gym.spaces.Discrete) else int(dataset.actions.max()) + 1
        return ActionSpec(True, n=max(n, int(dataset.actions.max()) + 1))
    a = dataset.actions.reshape(len(dataset.actions), -1).astype(np.float64)
    lo, hi = a.min(axis=0), a.max(axis=0)
    if isinstance(space, gym.spaces.Box) and np.isfinite(space.low).all() and np.isfinite(space.high).all():
        lo, hi = np.asarray(space.low, np.float64).ravel(), np.asarray(space.high, np.float64).ravel()
    hi = np.where(hi > lo, hi, lo + 1.0)
    return ActionSpec(False, low=lo.tolist(), high=hi.tolist())


def action_tensor(dataset: Dataset) -> torch.Tensor:
    """All actions as a tensor: int64 (N,) for discrete, float32 (N, d) for boxes."""
    if dataset.discrete_actions:
        return torch.as_tensor(dataset.actions.astype(np.int64))
    return torch.as_tensor(dataset.actions.reshape(len(dataset.actions), -1).astype(np.float32))


def split_episodes(n_episodes: int, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Episode ids for training and held-out evaluation (at least one of each when there are two episodes)."""
    perm = rng.permutation(n_episodes)
    n_hold = int(round(holdout * n_episodes))
    if holdout > 0 and n_episodes >= 2:
        n_hold = min(max(n_hold, 1), n_episodes - 1)
    else:
        n_hold = 0
    return np.sort(perm[n_hold:]), np.sort(perm[:n_hold])


def episode_steps(dataset: Dataset, episodes: np.ndarray) -> np.ndarray:
    """Step indices of the given episodes (vectorised)."""
    mask = np.zeros(dataset.n_episodes, dtype=bool)
    mask[episodes] = True
    return np.nonzero(mask[dataset.step_episode()])[0]


# ---------------------------------------------------------------------------- errors
@torch.no_grad()
def multistep_errors(model: TransitionModel, latent: Latent, Z: torch.Tensor, A: torch.Tensor, dataset: Dataset,
                     steps: np.ndarray, horizons: tuple[int, ...]) -> dict[str, float]:
    """k-step latent prediction errors along held-out trajectories, for every k in ``horizons``.

    From every step s_t with t + k <= T_e, unroll ρ_ζ with the recorded actions a_t..a_{t+k−1} and
    compare with φ(s_{t+k}): ``mse_k`` (squared L2, the units of eq. 8.7), ``dist_k`` (the head's
    d(ẑ, z), in estimated actions) and ``copy_mse_k`` (error of predicting no change, for scale).
    """
    out: dict[str, float] = {}
    if len(steps) == 0:
        return out
    ep = dataset.step_episode()[steps]
    t = steps - dataset.step_offsets[ep]
    remaining = dataset.episode_lengths[ep] - t  # steps left in the episode from s_t
    obs_i = torch.as_tensor(steps + ep)
    for k in horizons:
        ok = remaining >= k
        if not ok.any():
            continue
        s_i = torch.as_tensor(steps[ok])
        o_i = obs_i[torch.as_tensor(ok)]
        z = Z[o_i]
        for j in range(k):
            z = model(z, A[s_i + j])
        target = Z[o_i + k]
        out[f"mse_{k}"] = float((z - target).square().sum(-1).mean())
        out[f"dist_{k}"] = float(latent.distance(z, target).mean())
        out[f"copy_mse_{k}"] = float((Z[o_i] - target).square().sum(-1).mean())
    return out


# ---------------------------------------------------------------------------- training
def train_dynamics(dataset: Dataset, embedding_run: str | os.PathLike, out: str | os.PathLike,
                   config: DynamicsConfig | None = None, *, seed: int = 0, threads: int | None = 1,
                   overwrite: bool = False, progress: bool = True,
                   log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit ρ_ζ on a dataset over a frozen embedding (eq. 8.7); write the run directory; return its summary."""
    cfg = config or DynamicsConfig()
    if cfg.steps < 1 or cfg.batch_size < 1:
        raise BadInput(f"steps and batch_size must be >= 1 (got {cfg.steps}, {cfg.batch_size})")
    if dataset.n_steps == 0:
        raise BadInput(f"{dataset.source or 'dataset'}: has no transitions")
    set_threads(threads)
    latent = open_embedding(embedding_run)
    spec = action_spec(dataset)
    rng = seed_everything(seed)
    Z = latent.embed(dataset.observations)
    A = action_tensor(dataset)
    if Z.dim() != 2 or len(Z) != len(dataset.observations):
        raise RunDirError(f"{embedding_run}: embedding returned shape {tuple(Z.shape)} for {len(dataset.observations)} observations")
    train_eps, hold_eps = split_episodes(dataset.n_episodes, cfg.holdout, rng)
    train_steps, hold_steps = episode_steps(dataset, train_eps), episode_steps(dataset, hold_eps)
    obs_idx = torch.as_tensor(dataset.step_obs_index())
    z_train = Z[obs_idx[torch.as_tensor(train_steps)]]
    model = TransitionModel(
        Z.shape[1], spec.dim, spec.discrete, cfg.hidden, cfg.layers, cfg.activation,
        z_mean=z_train.mean(0), z_std=z_train.std(0).clamp_min(1e-3),
        a_low=None if spec.discrete else torch.tensor(spec.low), a_high=None if spec.discrete else torch.tensor(spec.high),
    )
    run = RunDir.create(out, kind=KIND, config={**cfg.to_dict(), "threads": threads}, dataset=dataset, seed=seed,
                        overwrite=overwrite, extra={"embedding": latent.identity, "action_spec": spec.to_dict(),
                                                    "latent_dim": int(Z.shape[1]), "obs_shape": list(dataset.obs_shape),
                                                    "arch": {"hidden": cfg.hidden, "layers": cfg.layers,
                                                             "activation": cfg.activation}})
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    train_steps_t = torch.as_tensor(train_steps)
    gen = torch.Generator().manual_seed(int(seed))
    from tqdm import tqdm

    bar = tqdm(range(1, cfg.steps + 1), desc="train-dynamics", disable=not progress, leave=False)
    for step in bar:
        i = train_steps_t[torch.randint(len(train_steps_t), (cfg.batch_size,), generator=gen)]
        o = obs_idx[i]
        loss = transition_loss(model(Z[o], A[i]), Z[o + 1])
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if step % cfg.log_every == 0 or step == cfg.steps:
            model.eval()
            val = multistep_errors(model, latent, Z, A, dataset, hold_steps, (1,))
            model.train()
            run.log_metrics({"step": step, "loss": loss.item(), "val_mse_1": val.get("mse_1", float("nan"))})
            bar.set_postfix(loss=f"{loss.item():.4g}")
    model.eval()
    errors = multistep_errors(model, latent, Z, A, dataset, hold_steps if len(hold_steps) else train_steps, tuple(cfg.eval_horizons))
    sha = run.save_weights(model.state_dict())
    summary = {
        "train_loss": loss.item(),
        **{f"val_{k}": v for k, v in errors.items()},
        "n_train_transitions": int(len(train_steps)),
        "n_heldout_transitions": int(len(hold_steps)),
        "heldout_is_train": bool(len(hold_steps) == 0),
        "latent_dim": int(Z.shape[1]),
    }
    run.write_summary(summary, weights={"model.safetensors": sha})
    if log is not None:
        log(format_dynamics_summary(summary, cfg.eval_horizons))
    return summary


def format_dynamics_summary(summary: dict[str, Any], horizons: tuple[int, ...]) -> str:
    """Aligned table of the k-step latent prediction errors."""
    rows = [("k", "mse", "copy_mse", "dist")]
    for k in horizons:
        if f"val_mse_{k}" in summary:
            rows.append((str(k), f"{summary[f'val_mse_{k}']:.4g}", f"{summary[f'val_copy_mse_{k}']:.4g}", f"{summary[f'val_dist_{k}']:.4g}"))
    w = [max(len(r[c]) for r in rows) for c in range(4)]
    lines = ["  ".join(v.rjust(w[c]) for c, v in enumerate(r)) for r in rows]
    where = "train transitions (no held-out episodes)" if summary.get("heldout_is_train") else f"{summary['n_heldout_transitions']} held-out transitions"
    return f"latent prediction error on {where} (train loss {summary['train_loss']:.4g}):\n" + "\n".join(lines)


# ---------------------------------------------------------------------------- loading
@dataclass
class DynamicsRun:
    """A loaded dynamics run: the model ρ_ζ, its action space and the embedding it was trained on."""

    path: Path
    model: TransitionModel
    action_spec: ActionSpec
    embedding: dict[str, Any]
    obs_shape: tuple[int, ...]
    config: dict[str, Any]

    def check_embedding(self, latent: Latent) -> None:
        """RunDirError unless ``latent`` is the embedding this model was trained on (weights sha256)."""
        if self.embedding.get("weights_sha256") != latent.weights_sha256:
            raise RunDirError(f"{self.path / 'config.json'}: dynamics was trained on embedding {self.embedding.get('path')}"
                              f" (weights sha256 differs from {latent.run_dir})")

    @torch.no_grad()
    def predict(self, z: torch.Tensor, a: torch.Tensor) -> torch.Tensor:
        """ρ_ζ(z, a)."""
        return self.model(z, a)


def load_dynamics(run_dir: str | os.PathLike) -> DynamicsRun:
    """Load a finished ``train-dynamics`` run (weights checked against their sha256; no code executed)."""
    run = RunDir.open(run_dir, KIND)
    cfg = run.read_config()
    try:
        spec = ActionSpec.from_dict(cfg["action_spec"])
        arch = cfg["arch"]
        model = TransitionModel(int(cfg["latent_dim"]), spec.dim, spec.discrete, int(arch["hidden"]), int(arch["layers"]),
                                str(arch.get("activation", "silu")))  # runs before the option were SiLU
    except (KeyError, TypeError, ValueError) as e:
        raise RunDirError(f"{run.path / 'config.json'}: malformed dynamics config ({e})") from None
    run.load_into(model)
    model.eval().requires_grad_(False)
    return DynamicsRun(run.path, model, spec, dict(cfg.get("embedding") or {}), tuple(cfg.get("obs_shape") or ()), cfg)
