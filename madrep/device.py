"""Where the networks run: ``--device auto|cpu|cuda[:N]`` resolved once, batches moved there.

Samplers stay numpy index arithmetic on the CPU; only the gathered batch is moved, from pinned
memory when the device is CUDA (so the copy can overlap the previous step). Weights are always
saved from CPU copies (``state_dict_cpu``), so a run trained on a GPU loads anywhere.
"""
from __future__ import annotations

import contextlib
import re
import warnings
from typing import Any

import numpy as np
import torch

from madrep.errors import BadInput

_SPEC = re.compile(r"^(auto|cpu|cuda(?::(\d+))?)$")


def resolve_device(spec: str | torch.device | None, *, local_rank: int | None = None) -> torch.device:
    """torch.device of a ``--device`` value; BadInput (one line) for an unknown one or a missing GPU.

    ``auto``: CUDA when present, else CPU. Under torchrun, ``auto`` / ``cuda`` mean ``cuda:LOCAL_RANK``.
    """
    if isinstance(spec, torch.device):
        return spec
    text = str(spec if spec is not None else "auto").strip().lower()
    m = _SPEC.match(text)
    if m is None:
        raise BadInput(f"--device: unknown device {spec!r} (choose auto, cpu, cuda or cuda:N)")
    if text == "cpu" or (text == "auto" and not torch.cuda.is_available()):
        return torch.device("cpu")
    if not torch.cuda.is_available():
        built = torch.version.cuda or "none"
        raise BadInput(f"--device {text}: no CUDA device is available (torch {torch.__version__}, CUDA build {built}); "
                       "use --device cpu or auto")
    index = int(m.group(2)) if m.group(2) is not None else (local_rank or 0)
    count = torch.cuda.device_count()
    if index >= count:
        raise BadInput(f"--device {text}: only {count} CUDA device(s) here (cuda:0..cuda:{count - 1})")
    return torch.device("cuda", index)


def check_amp(amp: bool, device: torch.device) -> None:
    """--amp is CUDA-only: BadInput on the CPU."""
    if amp and device.type != "cuda":
        raise BadInput(f"--amp: automatic mixed precision needs a CUDA device, got {device} (drop --amp)")


def autocast(device: torch.device, amp: bool) -> contextlib.AbstractContextManager:
    """bfloat16 autocast on CUDA when ``amp``; a no-op otherwise."""
    if amp and device.type == "cuda":
        return torch.autocast("cuda", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def as_tensor(a: np.ndarray | torch.Tensor, device: torch.device, dtype: torch.dtype | None = None) -> torch.Tensor:
    """A gathered numpy batch as a tensor on ``device``: pinned then copied asynchronously on CUDA.

    Read-only arrays (memory-mapped datasets) are wrapped without a copy on the CPU; torch's
    warning about non-writable arrays does not apply (nothing writes to the batch).
    """
    if not torch.is_tensor(a):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="The given NumPy array is not writable")
            a = torch.as_tensor(np.asarray(a))
    if dtype is not None and a.dtype != dtype:
        a = a.to(dtype)
    if device.type == "cuda" and a.device.type == "cpu":
        return a.pin_memory().to(device, non_blocking=True)
    return a.to(device)


def state_dict_cpu(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """The module's state as CPU tensors (weights saved device-free)."""
    return {k: v.detach().cpu() for k, v in module.state_dict().items()}


def cpu_state(state: Any) -> Any:
    """A (nested) state dict with every tensor on the CPU (checkpoints load on any device)."""
    if torch.is_tensor(state):
        return state.detach().cpu()
    if isinstance(state, dict):
        return {k: cpu_state(v) for k, v in state.items()}
    if isinstance(state, (list, tuple)):
        return type(state)(cpu_state(v) for v in state)
    return state


def describe(device: torch.device) -> str:
    """``cpu`` or ``cuda:0 (NVIDIA H100 80GB HBM3)`` for the run records."""
    if device.type == "cuda":
        return f"{device} ({torch.cuda.get_device_name(device)})"
    return str(device)
