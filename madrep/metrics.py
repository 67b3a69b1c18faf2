"""Quality of a learned distance against exact MAD (the metrics of Steccanella et al. 2025).

numpy only: the trainers log these during training and the evaluators report them.
"""
from __future__ import annotations

import numpy as np


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation (numpy; scipy.stats takes seconds to import)."""
    a, b = a - a.mean(), b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else float("nan")


def average_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n with ties given their average rank (as scipy.stats.rankdata)."""
    _, inv, counts = np.unique(x, return_inverse=True, return_counts=True)
    ends = np.cumsum(counts)
    return ((ends - counts + 1 + ends) / 2.0)[inv]


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman rank correlation with average ranks for ties."""
    return pearson(average_ranks(a), average_ranks(b))


def mad_metrics(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """Compare predicted and exact MAD over ordered pairs with 0 < true < inf.

    pearson, spearman, ratio_cv = std/mean of pred/true, mse, mean/max absolute error, n_pairs.
    """
    pred, true = np.asarray(pred, np.float64).ravel(), np.asarray(true, np.float64).ravel()
    m = np.isfinite(true) & (true > 0)
    p, t = pred[m], true[m]
    if len(t) < 2:
        return {"pearson": float("nan"), "spearman": float("nan"), "ratio_cv": float("nan"), "mse": float("nan"),
                "mean_abs_error": float("nan"), "max_abs_error": float("nan"), "n_pairs": int(len(t))}
    r = p / t
    err = p - t
    const = np.ptp(p) == 0
    return {
        "pearson": float("nan") if const else pearson(p, t),
        "spearman": float("nan") if const else spearman(p, t),
        "ratio_cv": float(r.std() / r.mean()) if r.mean() != 0 else float("inf"),
        "mse": float(np.mean(err**2)),
        "mean_abs_error": float(np.mean(np.abs(err))),
        "max_abs_error": float(np.max(np.abs(err))),
        "n_pairs": int(len(t)),
    }


def ratio_cv_parts(pred: np.ndarray, true: np.ndarray) -> dict[str, float]:
    """The ratio CV of :func:`mad_metrics` split by the true distance (integer truths, such as cell counts).

    ``ratio_cv_trend``: the CV of the mean ratio pred/true at each true distance, taken over the pairs (how far the
    scale drifts from near pairs to far ones: an offset, or paths that cut corners the truth cannot); and
    ``ratio_cv_within``: the CV that remains around those means. By the law of total variance
    trend² + within² = ratio_cv².
    """
    pred, true = np.asarray(pred, np.float64).ravel(), np.asarray(true, np.float64).ravel()
    m = np.isfinite(true) & (true > 0) & np.isfinite(pred)
    if m.sum() < 2:
        return {"ratio_cv_trend": float("nan"), "ratio_cv_within": float("nan")}
    r, t = pred[m] / true[m], np.rint(true[m]).astype(np.int64)
    r = r / r.mean()
    means = (np.bincount(t, weights=r) / np.maximum(np.bincount(t), 1))[t]
    return {"ratio_cv_trend": float(means.std()), "ratio_cv_within": float((r - means).std())}


def asymmetry(d: np.ndarray, mask: np.ndarray | None = None) -> float:
    """mean |d(a, b) - d(b, a)| / mean d over ordered pairs (a != b) where ``mask`` holds both ways."""
    d = np.asarray(d, np.float64)
    m = ~np.eye(len(d), dtype=bool) if mask is None else mask & mask.T & ~np.eye(len(d), dtype=bool)
    m &= np.isfinite(d) & np.isfinite(d.T)
    if not m.any():
        return float("nan")
    mean = d[m].mean()
    return float(np.abs(d - d.T)[m].mean() / mean) if mean > 0 else 0.0


def antisymmetric_pearson(pred: np.ndarray, true: np.ndarray) -> float:
    """Pearson of d(a, b) - d(b, a) predicted against true over pairs a < b finite both ways in the truth
    (how well the one-way part is kept: 1 exact, 0 for any symmetric distance; NaN for a symmetric truth)."""
    pred, true = np.asarray(pred, np.float64), np.asarray(true, np.float64)
    iu = np.triu_indices(len(true), 1)
    m = np.isfinite(true[iu]) & np.isfinite(true.T[iu]) & np.isfinite(pred[iu]) & np.isfinite(pred.T[iu])
    tp, pp = (true - true.T)[iu][m], (pred - pred.T)[iu][m]
    if len(tp) < 2 or np.ptp(tp) == 0:
        return float("nan")
    return pearson(pp, tp) if np.ptp(pp) > 0 else 0.0


def best_symmetric(true: np.ndarray) -> np.ndarray:
    """(d + d^T) / 2: the symmetric distance of highest Pearson with an asymmetric truth d (the least-squares
    projection on symmetric matrices; a symmetric S sees only d's symmetric part: cov(S, d) = cov(S, (d + d^T) / 2))."""
    true = np.asarray(true, np.float64)
    return (true + true.T) / 2.0
