"""MountainCar-v0's ground truth for ``madrep eval mad``: minimum-time MAD by an exact forward search on
the true dynamics (``madrep.envs.mountaincar_truth``), on (src, goal) grids of states. Which truth an
env id has is :func:`madrep.envs.world.resolve_world`'s to say.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from madrep.errors import BadInput


class MountainCarTruth:
    """Minimum-time MAD of MountainCar-v0 for (src, goal) grids of states (no cell centres)."""

    observations = None

    def __init__(self, refine: tuple[float, ...] = (6.0, 9.0), tol: float = 0.02) -> None:
        self.refine, self.tol = tuple(refine), float(tol)
        self.info: dict[str, Any] = {}

    def matrix(self, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
        from madrep.envs.mountaincar_truth import HIGH, LOW, converged_truth

        for name, a in (("source", src), ("goal", dst)):  # a goal outside the box has no cell for the search to enter
            a = np.asarray(a, np.float64).reshape(len(a), -1)
            bad = np.ones(len(a), bool) if a.shape[1] != 2 else np.any((a < LOW - 1e-6) | (a > HIGH + 1e-6), axis=1)
            if bad.any():
                raise BadInput(f"MountainCar-v0: {name} observation {np.round(a[bad][0], 4).tolist()} is not a (position, velocity) "
                               "in [-1.2, 0.6] x [-0.07, 0.07]: is --dataset a MountainCar dataset?")
        d, self.info = converged_truth(src, dst, refine=self.refine, tol=self.tol)
        return d


def mountaincar_truth(kw: dict[str, Any]) -> MountainCarTruth:
    """MountainCar-v0's truth with ``--env-kwargs`` ``truth_refine`` / ``truth_tol``; BadInput for bad values."""
    try:
        refine = tuple(float(g) for g in kw.get("truth_refine", (6.0, 9.0)))
        tol = float(kw.get("truth_tol", 0.02))
    except (TypeError, ValueError):
        raise BadInput(f"--env-kwargs: truth_refine must be a list of numbers and truth_tol a number, got {kw!r}") from None
    if not refine or min(refine) < 1 or not 0 < tol < 0.5:
        raise BadInput(f"--env-kwargs: truth_refine needs numbers >= 1 and truth_tol one in (0, 0.5), got {kw!r}")
    return MountainCarTruth(refine=refine, tol=tol)
