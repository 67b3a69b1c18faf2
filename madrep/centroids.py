"""g(s, C) of eq. 7.13, the nearest of a set of centroids: shared by Algorithm 7.1's partitions
(:mod:`madrep.algorithms.partition`) and the saved-partition runtime (:func:`madrep.load.load_partition`).

numpy only.
"""
from __future__ import annotations

import numpy as np


def nearest_centroid(d_cs: np.ndarray) -> np.ndarray:
    """g(s, C) of eq. 7.13 from D[c, s] = d_MAD(c, s): the first centroid of minimum distance."""
    return np.argmin(d_cs, axis=0).astype(np.int64)
