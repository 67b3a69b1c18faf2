"""The ``min-time`` objective: MAD of low-dimensional continuous states with discrete actions, from a
step model learned on the dataset and a forward search on it; registered in ``objectives``.

Where the observation is the full state of smooth dynamics (MountainCar: the position moves by
the velocity whatever the action), a stitch between nearby observations teleports further than
one action can go, and time gaps inside one trajectory are far from minimal. Here the dataset
instead teaches a step model x' = x + f(x, a) (an MLP on standardised inputs, in per-coordinate
step units), tabulated on a grid. A breadth-first search with every action on that model
(``madrep.algorithms.min_time.forward_search``) gives, from sampled source observations, the
first time every cell is entered, and the least time over a goal's box is the target; a second
model of the step taken back, searched from the boxes of sampled goal observations, gives the
targets into them. Both are distilled into the embedding with the graph loss. The search only expands cells near the data (``min_time_support``
steps from an observation) and not those nearer a terminal observation than any other, so it stays
in the region the model was fitted on. A search that dies at once (2-8 % of the MountainCar sources:
the model steps out of those cells, next to a terminal state or the left wall) would teach "no path" from
a state that has one; such rows are dropped. Measurements: ``docs/results/goal-reaching.md``.
"""
from __future__ import annotations

from typing import Any, Callable

import numpy as np
import torch

from madrep.agents.common import seeded
from madrep.algorithms.min_time import cell_index, forward_search, grid_points
from madrep.data.neighbours import step_scale
from madrep.errors import BadInput
from madrep.losses import loss_graph

from .objective_base import Objective, PairModel, scale_encoder_output

UNREACHED = np.iinfo(np.uint16).max  # target tables are uint16 steps; this marks "never reached"
MAX_DIM = 4  # the search grid has (cells a side)^d cells
TABLE_POINTS = 1 << 20  # most points the step model is tabulated on (256^2 in 2-D, 101^3 in 3-D)
LIVE_SEARCH = 0.5  # a search that enters fewer than this share of the columns died at its start: its row is dropped


def fit_step_model(x: np.ndarray, a: np.ndarray, dx: np.ndarray, n_actions: int, steps: int, seed: int,
                   hidden: int = 128, batch: int = 1024) -> Callable[[np.ndarray, int], np.ndarray]:
    """MLP (x, one-hot a) -> dx, on standardised inputs and outputs (Adam, cosine-decayed lr 1e-3);
    returns ``predict(states, action) -> dx`` on numpy arrays."""
    g = torch.Generator().manual_seed(int(seed))
    mu, sd = x.mean(0), x.std(0) + 1e-9
    dmu, dsd = dx.mean(0), dx.std(0) + 1e-9
    d = x.shape[1]
    net = step_net(d, n_actions, hidden, seed)
    X = torch.cat([torch.as_tensor((x - mu) / sd, dtype=torch.float32),
                   torch.nn.functional.one_hot(torch.as_tensor(a, dtype=torch.int64), n_actions).float()], 1)
    Y = torch.as_tensor((dx - dmu) / dsd, dtype=torch.float32)
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    for _ in range(steps):
        i = torch.randint(len(X), (batch,), generator=g)
        loss = ((net(X[i]) - Y[i]) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()

    @torch.no_grad()
    def predict(states: np.ndarray, act: int) -> np.ndarray:
        inp = torch.cat([torch.as_tensor((states - mu) / sd, dtype=torch.float32),
                         torch.nn.functional.one_hot(torch.full((len(states),), act), n_actions).float()], 1)
        return net(inp).numpy().astype(np.float64) * dsd + dmu

    return predict


def step_net(d: int, n_actions: int, hidden: int, seed: int) -> torch.nn.Sequential:
    """The step model's MLP, built under ``torch.manual_seed(seed)`` with the global generator left as it was."""
    with seeded(seed):
        return torch.nn.Sequential(torch.nn.Linear(d + n_actions, hidden), torch.nn.ReLU(), torch.nn.Linear(hidden, hidden),
                                   torch.nn.ReLU(), torch.nn.Linear(hidden, d))


def spread_sample(x: np.ndarray, k: int, rng: np.random.Generator, spread: float) -> np.ndarray:
    """k distinct sorted row indices of x: round(spread * k) farthest-point samples (Euclidean in x), the rest at random."""
    from madrep.algorithms.waypoints import farthest_points

    n_far = int(round(spread * k))
    far = farthest_points(torch.as_tensor(x, dtype=torch.float32), n_far, seed=int(rng.integers(1 << 31))).numpy() if n_far else np.zeros(0, np.int64)
    rest = np.setdiff1d(np.arange(len(x)), far)
    return np.sort(np.concatenate([far, rng.choice(rest, k - len(far), replace=False)]))


class TabulatedStep:
    """x -> x + f(x, a) with f read bilinearly (multilinearly) from the model's values on a grid."""

    def __init__(self, model: Callable[[np.ndarray, int], np.ndarray], n_actions: int, low: np.ndarray, high: np.ndarray,
                 n: int) -> None:
        n = min(n, int(TABLE_POINTS ** (1.0 / len(low))))  # at most TABLE_POINTS grid points
        self.low, self.n = low, n
        self.h = (high - low) / (n - 1)
        axes = [np.linspace(low[k], high[k], n) for k in range(len(low))]
        pts = grid_points(axes)
        self.table = np.stack([model(pts, act) for act in range(n_actions)])  # (A, n^d, d)

    def __call__(self, x: np.ndarray, a: np.ndarray) -> np.ndarray:
        d = x.shape[1]
        f = np.clip((x - self.low) / self.h, 0, self.n - 1 - 1e-9)
        i0, w1 = np.floor(f).astype(np.int64), f - np.floor(f)
        out = np.zeros_like(x)
        for corner in np.ndindex(*(2,) * d):
            c = np.array(corner)
            idx = (i0 + c) @ (self.n ** np.arange(d - 1, -1, -1))
            out += self.table[a, idx] * np.prod(np.where(c == 1, w1, 1 - w1), axis=1, keepdims=True)
        return x + out


def live_rows(table: np.ndarray) -> np.ndarray:
    """Rows of a (searches, columns) target table whose search entered at least ``LIVE_SEARCH`` of the columns."""
    return (np.asarray(table) < UNREACHED).mean(1) >= LIVE_SEARCH


class MinTime(Objective):
    """Regression to minimum-time distances of a learned step model (module docstring).

    L = E_(k,j)[(d(s_k, s_j) - t_kj)^2 / t_kj^p] (+ max(0, d_far - d)^2 / d_far where no path),
    t_kj = least steps from source observation s_k until the model's search enters the box of
    half-width ``min_time_box`` steps around s_j, p = ``min_time_power`` (0.5). Head: max-mean (the
    dynamics are one-way). ``--head iqe --dim 256 --hidden 256,256`` fits these targets better (MountainCar
    DDQN data 0.948 vs 0.883 over 400 x 400 observations) but about 7x slower; ``--head iqe-mono --dim 256 --hidden 256,256 --min-time-spread 0.5`` fits
    them better still, and with ``--steps 4500`` clear 0.95 on both MountainCar datasets (DDQN 0.960 / 0.960,
    random starts 0.954 / 0.952, with ``distance_cap``); the default head on the DDQN data and its planning: ``docs/results/goal-reaching.md``.
    """

    name = "min-time"
    default_head = "maxmean"

    def setup(self, net: Any) -> dict[str, Any]:
        c, ds = self.config, self.dataset
        if not ds.discrete_actions or ds.actions.ndim != 1:
            raise BadInput(f"{ds.source or 'dataset'}: --objective min-time needs one discrete action per step "
                           f"(this dataset's actions are {ds.actions.dtype} of shape {ds.actions.shape[1:]})")
        if int(np.prod(ds.obs_shape)) > MAX_DIM:
            raise BadInput(f"{ds.source or 'dataset'}: --objective min-time searches a grid over the observation: at most "
                           f"{MAX_DIM} coordinates, this one has {int(np.prod(ds.obs_shape))}")
        obs = ds.observations.reshape(len(ds.observations), -1).astype(np.float64)
        so = ds.step_obs_index()
        x = (obs - obs.min(0)) / step_scale(ds)  # per-coordinate steps
        n_actions = int(ds.actions.max()) + 1
        act = ds.actions.reshape(-1)
        # the searched grid: the data's box padded beyond the support, cells of box / refine
        pad = c.min_time_support + 1.0
        low, high = -pad * np.ones(x.shape[1]), x.max(0) + pad
        cell = np.full(x.shape[1], c.min_time_box / c.min_time_refine)
        while np.prod(np.ceil((high - low) / cell)) > c.min_time_max_cells:
            cell = cell * 1.25
        shape = tuple(int(v) for v in np.ceil((high - low) / cell))
        alive = self._alive(x, so, ds.terminations, low, cell, shape)
        # two uint16 tables (sources x columns): on large datasets the columns are a random subset of the observations
        k = min(c.min_time_sources, len(obs))
        n_cols = min(len(obs), max(1, c.graph_max_entries // k))
        self.columns = np.arange(len(obs)) if n_cols == len(obs) else np.sort(self.rng.choice(len(obs), n_cols, replace=False))
        self.obs_cell = cell_index(x[self.columns], low, cell, np.asarray(shape))
        width = int(round(2 * c.min_time_box / cell[0])) | 1  # odd window covering the goal box
        # forward: from sources s_k, the first time the search enters the box of every column observation
        fwd = TabulatedStep(fit_step_model(x[so], act, x[so + 1] - x[so], n_actions, c.min_time_model_steps, c.seed),
                            n_actions, low, high, c.min_time_table)
        self.sources = spread_sample(x, k, self.rng, c.min_time_spread)
        self.forward = self._search(x[self.sources], None, fwd, n_actions, low, cell, shape, alive, width)
        # backward (a model of the step taken back): from the box of goals g_k, the first time every observation is met
        bwd = TabulatedStep(fit_step_model(x[so + 1], act, x[so] - x[so + 1], n_actions, c.min_time_model_steps, c.seed + 1),
                            n_actions, low, high, c.min_time_table)
        self.goals = spread_sample(x, k, self.rng, c.min_time_spread)
        box = self._box_starts(x[self.goals], low, cell, width)
        self.backward = self._search(*box, bwd, n_actions, low, cell, shape, alive, 1)
        live_f, live_b = live_rows(self.forward), live_rows(self.backward)
        if not live_f.any() or not live_b.any():
            raise BadInput(f"{ds.source or 'dataset'}: --objective min-time: every search from the sampled "
                           f"{'sources' if not live_f.any() else 'goals'} left the searched cells at once "
                           f"(the step model does not stay near the data; try a larger --min-time-support)")
        self.sources, self.forward = self.sources[live_f], self.forward[live_f]
        self.goals, self.backward = self.goals[live_b], self.backward[live_b]
        reach = np.concatenate([self.forward[self.forward < UNREACHED], self.backward[self.backward < UNREACHED]])
        top = float(reach.max()) if len(reach) else 1.0
        self.target_scale = max(top / 100.0, 1e-6)
        self.d_far = (top + 1.0) / self.target_scale
        return {"min_time": {"cells": list(shape), "cell_steps": cell.tolist(), "alive_fraction": float(alive.mean()),
                             "sources": int(live_f.sum()), "goals": int(live_b.sum()), "dead_sources": int((~live_f).sum()),
                             "dead_goals": int((~live_b).sum()), "columns": int(n_cols), "largest": top,
                             "reachable_fraction": float(np.mean(self.forward < UNREACHED))}, "target_scale": self.target_scale}

    def _search(self, starts: np.ndarray, search: np.ndarray | None, step: "TabulatedStep", n_actions: int, low: np.ndarray,
                cell: np.ndarray, shape: tuple[int, ...], alive: np.ndarray, width: int, chunk: int = 64) -> np.ndarray:
        """(searches, columns) uint16 first times (UNREACHED: never), least over a ``width``-cell window."""
        from scipy.ndimage import minimum_filter

        sid = np.arange(len(starts)) if search is None else search
        n = int(sid.max()) + 1
        out = np.empty((n, len(self.obs_cell)), np.uint16)
        for c0 in range(0, n, chunk):
            m = (sid >= c0) & (sid < c0 + chunk)
            depth, _ = forward_search(starts[m], step, n_actions, low, cell, shape, expandable=lambda s, cc: alive[cc],
                                      search=sid[m] - c0)
            t = np.where(depth < 0, np.inf, depth.astype(np.float32))
            if width > 1:
                t = minimum_filter(t.reshape(len(t), *shape), size=(1,) + (width,) * len(shape), mode="constant", cval=np.inf)
            t = t.reshape(len(t), -1)[:, self.obs_cell]
            out[c0:c0 + len(t)] = np.where(np.isfinite(t), np.minimum(t, UNREACHED - 1), UNREACHED)
        return out

    @staticmethod
    def _box_starts(goals: np.ndarray, low: np.ndarray, cell: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Start states of the backward searches: the centres of the width^d cells around each goal's cell."""
        d = goals.shape[1]
        offs = grid_points([np.arange(width) - width // 2] * d)
        centre = (np.floor((goals - low) / cell) + 0.5) * cell + low
        starts = (centre[:, None, :] + offs[None] * cell).reshape(-1, d)
        return starts, np.repeat(np.arange(len(goals)), len(offs))

    def _alive(self, x: np.ndarray, so: np.ndarray, terminations: np.ndarray, low: np.ndarray, cell: np.ndarray,
               shape: tuple[int, ...]) -> np.ndarray:
        """Cells the search expands: centre within ``min_time_support`` steps of an observation, and not
        nearer a terminal observation than any other."""
        from scipy.spatial import cKDTree

        axes = [low[k] + (np.arange(shape[k]) + 0.5) * cell[k] for k in range(len(shape))]
        centres = grid_points(axes)
        terminal = np.zeros(len(x), bool)
        terminal[so[terminations] + 1] = True
        near, _ = cKDTree(x[~terminal]).query(centres, distance_upper_bound=self.config.min_time_support)
        alive = np.isfinite(near)
        if terminal.any():
            nt, _ = cKDTree(x[terminal]).query(centres)
            alive &= ~(nt < near)
        return alive

    def loss(self, model: PairModel, batch: int, step: int) -> tuple[torch.Tensor, dict[str, float]]:
        """Half the pairs from a source s_k (forward targets), half to a goal g_k (backward targets)."""
        h = batch // 2
        kf, kb = self.rng.integers(len(self.sources), size=h), self.rng.integers(len(self.goals), size=batch - h)
        j = self.rng.integers(len(self.obs_cell), size=batch)
        t = np.concatenate([self.forward[kf, j[:h]], self.backward[kb, j[h:]]]).astype(np.float32)
        t = model.tensor(np.where(t < UNREACHED, t / self.target_scale, np.inf))  # on the training device
        j = self.columns[j]
        i = np.concatenate([self.sources[kf], j[h:]])
        g = np.concatenate([j[:h], self.goals[kb]])
        return loss_graph(model.dist(i, g), t, self.d_far, self.config.min_time_power), {}

    def finalize(self, net: Any) -> None:
        scale_encoder_output(net, self.target_scale)

    def distance_cap(self) -> float:
        """d_far in steps: one more than the longest target (MountainCar DDQN data, 400 x 400 pairs: seed 1
        at 3750 steps 0.934 -> 0.958, three sources near the goal had been put 200+ steps from everything)."""
        return self.d_far * self.target_scale
