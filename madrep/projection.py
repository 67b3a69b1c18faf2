"""Products of many observations with one matrix: frames of a fixed scene through their sparse differences.

Numpy and scipy only, so that the data layer (stitching graphs' coordinates) and the models (the ``pca``
encoder's table) share it.
"""
from __future__ import annotations

import numpy as np

SPARSE_MAX_DENSITY = 0.1  # project_rows: a chunk of frames differing from its first in at most this share goes sparse


def project_rows(x: np.ndarray, mat: np.ndarray, chunk_bytes: int = 32 << 20) -> np.ndarray:
    """x @ mat as float32 (N, k) for rows x (N, ...) flattened to mat's D coordinates, ``chunk_bytes`` of floats at a time.

    Frames (uint8) of a small object on a fixed background differ from each other in a few pixels, so each chunk is
    projected as x_0 @ mat + (x - x_0) @ mat with the difference from its first row taken as a sparse matrix when at
    most ``SPARSE_MAX_DENSITY`` of it is nonzero (the PointMaze views: 1.2 %, three times faster than the dense
    product: benchmarks/bench_projection.py); otherwise, and for other dtypes, the dense product. Equal to it up to
    float rounding."""
    from scipy.sparse import csr_matrix

    flat = x.reshape(len(x), -1)
    mat = np.asarray(mat, np.float32)
    out = np.empty((len(flat), mat.shape[1]), np.float32)
    rows = max(1, chunk_bytes // (4 * max(flat.shape[1], 1)))
    for lo in range(0, len(flat), rows):
        a = np.asarray(flat[lo : lo + rows])
        if a.dtype == np.uint8 and len(a) > 1:
            idx = np.flatnonzero(a != a[0])
            if len(idx) <= SPARSE_MAX_DENSITY * a.size:
                r, c = np.divmod(idx, a.shape[1])
                v = a.reshape(-1)[idx].astype(np.float32) - a[0, c]
                indptr = np.zeros(len(a) + 1, np.int64)
                np.cumsum(np.bincount(r, minlength=len(a)), out=indptr[1:])
                out[lo : lo + len(a)] = csr_matrix((v, c, indptr), shape=a.shape) @ mat + a[0].astype(np.float32) @ mat
                continue
        out[lo : lo + len(a)] = a.astype(np.float32) @ mat
    return out
