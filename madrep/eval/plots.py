"""PNG plots (matplotlib, Agg backend): a MAD embedding against exact MAD, region maps of partitions.

Every plot is drawn through :func:`pyplot` and written by :func:`save_png` (beside, then renamed).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from madrep.atomic import atomic_path


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only; never a window): the one plotting preamble.

    A notebook's inline backend is left as it is (madrep closes the figures it saves, so none is shown
    twice): forcing Agg there would stop the notebook's own figures from showing."""
    import matplotlib

    if "inline" not in str(dict.__getitem__(matplotlib.rcParams, "backend")).lower():  # raw value: resolves nothing
        matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def save_png(fig: Any, dest: str | Path, dpi: int = 110) -> Path:
    """Write a matplotlib figure as PNG beside ``dest``, rename it into place, close the figure."""
    dest = Path(dest)
    with atomic_path(dest) as tmp:
        fig.savefig(tmp, dpi=dpi, bbox_inches="tight", format="png")
    pyplot().close(fig)
    return dest


def scatter_plot(dest: Path, pred: np.ndarray, true: np.ndarray, title: str = "", max_points: int = 20000, seed: int = 0) -> Path:
    """Predicted vs exact MAD over ordered pairs with 0 < true < inf, with the identity line."""
    plt = pyplot()
    m = np.isfinite(true) & (true > 0)
    p, t = pred[m], true[m]
    if len(t) > max_points:
        k = np.random.default_rng(seed).choice(len(t), max_points, replace=False)
        p, t = p[k], t[k]
    fig, ax = plt.subplots(figsize=(5, 5))
    jitter = np.random.default_rng(seed).uniform(-0.2, 0.2, len(t))
    ax.scatter(t + jitter, p, s=2, alpha=0.25, color="tab:blue", rasterized=True)
    hi = float(max(t.max(), p.max())) if len(t) else 1.0
    ax.plot([0, hi], [0, hi], "k--", lw=1, label="prediction = MAD")
    ax.set_xlabel("exact MAD d(s, g)")
    ax.set_ylabel("predicted d(phi(s), phi(g))")
    ax.set_title(title or "predicted vs exact MAD")
    ax.legend(loc="upper left")
    return save_png(fig, dest)


def _grid_image(states: np.ndarray, values: np.ndarray, inv: int) -> np.ndarray:
    w, h = int(states[:, 0].max()) + 1, int(states[:, 1].max()) + 1
    img = np.full((h, w), np.nan)
    m = states[:, 2] == inv if states.shape[1] > 2 else np.ones(len(states), bool)
    img[states[m, 1], states[m, 0]] = values[m]
    return img


def heatmap_plot(dest: Path, states: np.ndarray, pred: np.ndarray, true: np.ndarray, ref: int, title: str = "") -> Path:
    """Exact and predicted distance from state ``ref`` to every state, drawn on the grid (one row per inventory)."""
    plt = pyplot()
    invs = np.unique(states[:, 2]) if states.shape[1] > 2 else np.array([0])
    fig, axes = plt.subplots(len(invs), 2, figsize=(8, 3.6 * len(invs)), squeeze=False)
    t = np.where(np.isfinite(true[ref]), true[ref], np.nan)
    vmax = np.nanmax(t) if np.isfinite(t).any() else 1.0
    for r, inv in enumerate(invs):
        for c, (vals, name) in enumerate(((t, "exact MAD"), (pred[ref], "predicted"))):
            ax = axes[r, c]
            im = ax.imshow(_grid_image(states, vals, inv), cmap="viridis", vmin=0, vmax=vmax, origin="upper")
            if states[ref, 2] == inv:
                ax.plot(states[ref, 0], states[ref, 1], "r*", ms=12)
            ax.set_title(f"{name} from {tuple(int(v) for v in states[ref])}" + (f", inventory {inv}" if len(invs) > 1 else ""))
            ax.set_xticks([]), ax.set_yticks([])
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title)
    return save_png(fig, dest)


def projection_plot(dest: Path, states: np.ndarray, z: np.ndarray, true: np.ndarray, ref: int, title: str = "") -> Path:
    """2-D PCA projection of phi over every state (thesis Fig. 7.1), coloured by exact MAD from ``ref``."""
    from sklearn.decomposition import PCA

    plt = pyplot()
    xy = PCA(n_components=2, random_state=0).fit_transform(z.astype(np.float64)) if z.shape[1] >= 2 else np.c_[z, np.zeros(len(z))]
    fig, ax = plt.subplots(figsize=(5.5, 5))
    color = np.where(np.isfinite(true[ref]), true[ref], np.nan)
    invs = np.unique(states[:, 2]) if states.shape[1] > 2 else np.array([0])
    markers = "os^Dv"
    sc = None
    for k, inv in enumerate(invs):
        m = states[:, 2] == inv if states.shape[1] > 2 else np.ones(len(states), bool)
        sc = ax.scatter(xy[m, 0], xy[m, 1], c=color[m], cmap="viridis", s=18, marker=markers[k % len(markers)],
                        label=f"inventory {inv}" if len(invs) > 1 else None, edgecolors="none")
    if sc is not None:
        fig.colorbar(sc, ax=ax, label=f"exact MAD from {tuple(int(v) for v in states[ref])}")
    if len(invs) > 1:
        ax.legend()
    ax.set_xlabel("PC 1")
    ax.set_ylabel("PC 2")
    ax.set_title(title or "embedding, 2-D PCA")
    return save_png(fig, dest)


def mad_plots(out_dir: Path, graph: Any, pred: np.ndarray, z: np.ndarray, title: str = "") -> list[Path]:
    """scatter.png, heatmap.png (from the first state) and projection.png in ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    states = np.asarray(graph.states)
    true = np.asarray(graph.distances)
    reach = np.isfinite(true).sum(1)
    ref = int(np.argmax(reach))  # a state from which most states are reachable
    return [
        scatter_plot(out_dir / "scatter.png", pred, true, title),
        heatmap_plot(out_dir / "heatmap.png", states, pred, true, ref, title),
        projection_plot(out_dir / "projection.png", states, z.reshape(len(states), -1), true, ref, title),
    ]


def plot_region_map(env: Any, graph: Any, values: np.ndarray, path: str | os.PathLike, *, title: str = "",
                    categorical: bool = True, marks: np.ndarray | None = None, cmap: str | None = None) -> Path:
    """Values per state drawn on the grid, one panel per inventory value (Fig. 6.1, 6.2, 7.2).

    ``marks`` (state indices) are drawn as white crosses (centroids, top-k states).
    """
    plt = pyplot()


    inv = graph.states[:, 2]
    layers = np.unique(inv)
    fig, axes = plt.subplots(1, len(layers), figsize=(4.2 * len(layers), 4.2), squeeze=False)
    n_colors = int(values.max()) + 1 if categorical and len(values) else 0
    cm = plt.get_cmap(cmap or ("tab20" if n_colors > 10 else "tab10") if categorical else (cmap or "viridis"))
    for ax, k in zip(axes[0], layers):
        img = np.full((env.height, env.width), np.nan)
        sel = inv == k
        img[graph.states[sel, 1], graph.states[sel, 0]] = np.mod(values[sel], 20) if categorical else values[sel]
        vmax = (20 if n_colors > 10 else 10) - 0.5 if categorical else np.nanmax(values)
        im = ax.imshow(np.ma.masked_invalid(img), cmap=cm, vmin=-0.5 if categorical else np.nanmin(values), vmax=vmax,
                       interpolation="nearest")
        walls = np.where(env.wall, 1.0, np.nan)
        ax.imshow(np.ma.masked_invalid(walls), cmap="Greys", vmin=0, vmax=1.5, interpolation="nearest")
        if marks is not None and len(marks):
            mk = marks[inv[marks] == k]
            ax.scatter(graph.states[mk, 0], graph.states[mk, 1], marker="x", c="white", s=40, linewidths=2)
        for (ix, iy), kind in zip(env.items, env.item_kinds):
            ax.text(ix, iy, kind, ha="center", va="center", color="black", fontsize=9, weight="bold")
        if len(layers) > 1:
            ax.set_title(f"inventory = {int(k)}", fontsize=9)
        ax.set_xticks([])
        ax.set_yticks([])
        if not categorical:
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path = save_png(fig, path)
    return path


def plot_region_plane(partition: Any, observations: np.ndarray, path: str | os.PathLike, *, title: str = "",
                      resolution: int = 200, axes: tuple[str, str] = ("position", "velocity")) -> Path:
    """Regions of 2-D vector observations over the box the data spans, data points on top (Fig. 6.7)."""
    plt = pyplot()


    obs = np.asarray(observations, dtype=np.float32)
    lo, hi = obs.min(0), obs.max(0)
    gx, gy = np.meshgrid(np.linspace(lo[0], hi[0], resolution), np.linspace(lo[1], hi[1], resolution))
    grid = np.stack([gx.ravel(), gy.ravel()], 1).astype(obs.dtype)
    z = partition.assign(grid).reshape(resolution, resolution)
    k = max(int(partition.n_regions), int(z.max()) + 1)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.imshow(z, origin="lower", extent=(lo[0], hi[0], lo[1], hi[1]), aspect="auto", cmap="tab20" if k > 10 else "tab10",
              vmin=-0.5, vmax=(20 if k > 10 else 10) - 0.5, interpolation="nearest")
    sub = obs[np.linspace(0, len(obs) - 1, min(len(obs), 3000)).astype(int)]
    ax.scatter(sub[:, 0], sub[:, 1], s=1, c="black", alpha=0.3)
    ax.set_xlabel(axes[0])
    ax.set_ylabel(axes[1])
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = save_png(fig, path)
    return path
