"""Online agents (DDQN + PER, DDPG), replay memories and the learning loop (loaded on first use: torch)."""
from __future__ import annotations

import importlib

_HOME = {"DDPGAgent": "ddpg", "DDPGConfig": "ddpg", "DDQNAgent": "ddqn", "DDQNConfig": "ddqn", "learn_episodes": "loop",
         "make_buffer": "loop", "PrioritizedReplayBuffer": "replay", "ReplayBuffer": "replay", "SumTree": "replay"}
__all__ = list(_HOME)


def __getattr__(name: str):
    if name in _HOME:
        return getattr(importlib.import_module(f"madrep.agents.{_HOME[name]}"), name)
    raise AttributeError(name)
