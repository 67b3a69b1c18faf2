"""Run under ``torchrun --nproc-per-node 2`` by tests/test_scale.py: DATA OUT_ROOT.

one: 1 step (compared with a single-process emulation of the averaged gradient); full: 20 steps;
split: stopped at step 10 and resumed to 20 (must equal full); half: stopped at step 10 and left
for the test to resume with one process."""
import sys
from dataclasses import replace
from pathlib import Path

import torch

from madrep.data import load_dataset
from madrep.train import EmbeddingConfig, train_embedding

torch.set_num_threads(1)
data, root = load_dataset(sys.argv[1]), Path(sys.argv[2])
cfg = EmbeddingConfig(steps=20, batch=64, dim=8, hidden=(16, 16), eval_every=10, checkpoint_every=10, seed=3, device="cpu")
train_embedding(data, root / "one", replace(cfg, steps=1, eval_every=1), progress=False)
train_embedding(data, root / "full", cfg, progress=False)
train_embedding(data, root / "split", cfg, progress=False, stop_at_step=10)
train_embedding(data, root / "split", cfg, progress=False, resume=True)
train_embedding(data, root / "half", cfg, progress=False, stop_at_step=10)
