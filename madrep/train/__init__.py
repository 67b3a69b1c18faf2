"""Trainers that write run directories (madrep.runs); their configs are in ``configs.py`` (torch-free)."""
from .configs import CompressionConfig, DynamicsConfig, EmbeddingConfig, GCSLConfig

__all__ = ["EmbeddingConfig", "DynamicsConfig", "GCSLConfig", "CompressionConfig", "train_embedding"]


def __getattr__(name: str):
    # the trainers import torch: loaded on first use, so that `madrep --help` stays fast
    if name == "train_embedding":
        from .mad_embedding import train_embedding

        return train_embedding
    raise AttributeError(name)
