"""Trainers that write run directories (madrep.runs)."""
from .embedding import EmbeddingConfig, train_embedding

__all__ = ["EmbeddingConfig", "train_embedding"]
