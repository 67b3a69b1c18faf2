"""Trainers that write run directories (madrep.runs)."""
from .mad_embedding import EmbeddingConfig, train_embedding

__all__ = ["EmbeddingConfig", "train_embedding"]
