"""madrep: offline representation learning for hierarchical RL from trajectory datasets.

Minimum Action Distance (MAD) embeddings, latent planning (Plan-Dist), compression functions,
MAD centroid partitions and bottleneck detection, after the thesis *Representation Learning for
Hierarchical Reinforcement Learning*.
"""
from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__", "load_embedding"]


def __getattr__(name: str):
    # Loaders are imported lazily so that `import madrep` stays light (no torch until needed).
    if name == "load_embedding":
        from madrep.embedding import load_embedding

        return load_embedding
    raise AttributeError(name)
