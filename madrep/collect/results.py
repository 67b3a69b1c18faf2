"""What every collector returns and where it writes: :class:`CollectResult`, the destination of ``--out``,
and the fixed-length datasets of the scripted continuous-state collectors."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from madrep.data.dataset import Dataset


@dataclass
class CollectResult:
    path: Path
    summary: dict[str, Any]


def destination(out: str | Path, format: str) -> Path:
    """Where ``write_dataset`` will put ``out`` (a Minari id resolves under the Minari root)."""
    from madrep.data.readers import looks_like_id, minari_root

    if format == "minari" and looks_like_id(out) and not Path(out).exists():
        return minari_root() / str(out)
    return Path(out).expanduser()


def fixed_length_dataset(obs_all: np.ndarray, act_all: np.ndarray, metadata: dict) -> Dataset:
    """A Dataset of E episodes of T steps from (E, T + 1, d) observations and (E, T, k) actions: no
    reward, no termination, each episode truncated at its last step."""
    episodes, steps = act_all.shape[:2]
    n = episodes * steps
    return Dataset(
        observations=obs_all.reshape(n + episodes, -1), actions=act_all.reshape(n, -1), rewards=np.zeros(n, np.float32),
        terminations=np.zeros(n, bool), truncations=np.tile(np.arange(steps) == steps - 1, episodes),
        step_offsets=np.arange(episodes + 1, dtype=np.int64) * steps, metadata=metadata,
    )
