"""What every trainer shares: the divergence check."""
from __future__ import annotations

import torch

from madrep.errors import BadInput


def check_loss(loss: torch.Tensor, step: int) -> None:
    """Refuse a run whose loss is NaN or infinite (it is not saved): BadInput naming the step."""
    if not torch.isfinite(loss):
        raise BadInput(f"training diverged: loss is {loss.item()} at step {step} (try a smaller --lr)")
