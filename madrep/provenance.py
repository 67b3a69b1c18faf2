"""What a run records about the process that made it, and how a process is made reproducible: seeds,
threads, package versions, the command line (``config.json`` of every run directory, :mod:`madrep.runs`)."""
from __future__ import annotations

import importlib.metadata
import platform
import random
import shlex
import sys
from pathlib import Path

import numpy as np

_PACKAGES = ("madrep", "torch", "numpy", "gymnasium", "minari", "h5py", "scipy", "scikit-learn", "safetensors")


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy and torch (CPU determinism); return a numpy Generator for the caller."""
    random.seed(seed)
    np.random.seed(seed % (2**32))
    try:
        import torch

        torch.manual_seed(seed)
    except ImportError:  # pragma: no cover
        pass
    return np.random.default_rng(seed)


def set_threads(n: int | None) -> None:
    """Set torch's intra-op threads and numpy's BLAS threads (1 is fastest for small MLPs on a 2-core
    machine: a (200, 64) @ (64, 64) float32 matmul took 16 ms with OpenBLAS's 2 threads on the loaded
    machine, 0.09 ms with 1)."""
    import torch

    if n:
        torch.set_num_threads(int(n))
        try:
            from threadpoolctl import threadpool_limits

            threadpool_limits(int(n))
        except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
            pass


def package_versions() -> dict[str, str]:
    """Versions of Python and the packages a run's results depend on."""
    out = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def command_line() -> str:
    """The command line that started this process, shell-quoted."""
    return " ".join(shlex.quote(a) for a in [Path(sys.argv[0]).name, *sys.argv[1:]])
