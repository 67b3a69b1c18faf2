"""madrep: offline representation learning for hierarchical RL from trajectory datasets.

Minimum Action Distance (MAD) embeddings, latent planning (Plan-Dist), compression functions,
MAD centroid partitions and bottleneck detection, after the thesis *Representation Learning for
Hierarchical Reinforcement Learning*.
"""
from __future__ import annotations

__version__ = "0.1.0"

_LOADERS = ("load_embedding", "load_dynamics", "load_gcsl", "load_compression", "load_partition")
__all__ = ["__version__", *_LOADERS]


def __getattr__(name: str):
    # Loaders are imported lazily so that `import madrep` stays light (no torch until needed).
    if name in _LOADERS:
        import madrep.load

        return getattr(madrep.load, name)
    raise AttributeError(name)
