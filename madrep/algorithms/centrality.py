"""MAD centrality of states (thesis §7.3, eq. 7.15) and betweenness from a matrix of MAD distances.

centrality(s) = (sum_{s'} d_MAD(s, s'))^-1 over the states of a world (or the distinct
observations of a dataset), from a batched matrix of learned distances.

Directed and unreachable distances. d_MAD is directed (a key, once picked up, cannot be put
back: d_MAD(has-key, no-key) = inf) and a learned estimate is asymmetric too. By default the
matrix is symmetrised with the minimum, d(s, s') := min(d(s, s'), d(s', s)), "how far apart are
s and s' in either direction", which is finite whenever one is reachable from the other; pairs
that stay unreachable (inf) are ignored, and a state that reaches only r of the n - 1 others is
scaled down by r / (n - 1) (the Wasserman-Faust correction networkx uses):

    centrality(s) = (r / (n - 1)) * r / sum_{s' reachable} d(s, s')

With every pair finite this is (n - 1) times eq. 7.15: the same ranking.

Rankings. ``closeness`` (the default) is eq. 7.15: it needs nothing but the learned distance and
is what the thesis uses (Fig. 7.2: highest around the key of KeyDoorGridWorld, which joins the
no-key and has-key halves). ``betweenness`` is the fraction of (sampled) pairs (a, b) with s on a
shortest path, d(a, s) + d(s, b) <= d(a, b) + tol, computed from the same matrix; it singles out
doorways in the four-room task, where closeness peaks in the middle of the map instead.
"""
from __future__ import annotations

import numpy as np

from madrep.errors import BadInput

RANKINGS = ("closeness", "betweenness")
SYMMETRIZE = ("min", "none")


def symmetrize(d: np.ndarray, how: str = "min") -> np.ndarray:
    """min(d(s, s'), d(s', s)) for ``how="min"``; the directed matrix (outgoing) for ``"none"``."""
    if how == "min":
        return np.minimum(d, d.T)
    if how == "none":
        return d
    raise BadInput(f"--symmetrize must be one of {', '.join(SYMMETRIZE)}, got {how!r}")


def centrality(d: np.ndarray) -> np.ndarray:
    """Eq. 7.15 per row of D[s, s'] (self and unreachable pairs ignored, Wasserman-Faust scaled)."""
    d = np.asarray(d, dtype=np.float64)
    n = len(d)
    ok = np.isfinite(d) & ~np.eye(n, dtype=bool)
    total = np.where(ok, d, 0.0).sum(1)
    r = ok.sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = np.where(total > 0, (r / max(n - 1, 1)) * r / total, 0.0)
    return c


def mad_betweenness(d: np.ndarray, rng: np.random.Generator, n_pairs: int = 20000, tol: float = 0.5, chunk: int = 2048) -> np.ndarray:
    """Fraction of sampled pairs (a, b), a != b with finite d(a, b), that s lies on a shortest path of.

    s is on a shortest a -> b path iff d(a, s) + d(s, b) <= d(a, b) + tol (a, b themselves excluded);
    ``tol`` = 0.5 step absorbs the error of a learned distance.
    """
    d = np.asarray(d, dtype=np.float64)
    n = len(d)
    a, b = rng.integers(n, size=n_pairs), rng.integers(n, size=n_pairs)
    keep = (a != b) & np.isfinite(d[a, b])
    a, b = a[keep], b[keep]
    count = np.zeros(n)
    for k in range(0, len(a), chunk):
        aa, bb = a[k : k + chunk], b[k : k + chunk]
        on = d[aa, :] + d[:, bb].T <= d[aa, bb][:, None] + tol  # (P, n)
        on[np.arange(len(aa)), aa] = False
        on[np.arange(len(aa)), bb] = False
        count += on.sum(0)
    return count / max(len(a), 1)


def rank_scores(d: np.ndarray, ranking: str, rng: np.random.Generator, n_pairs: int) -> np.ndarray:
    if ranking == "closeness":
        return centrality(d)
    if ranking == "betweenness":
        return mad_betweenness(d, rng, n_pairs)
    raise BadInput(f"--ranking must be one of {', '.join(RANKINGS)}, got {ranking!r}")
