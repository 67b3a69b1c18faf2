"""How often a position-only policy gets past Montezuma's rolling skull, by the skull's phase (README, Fig. 5.5).

The workers of invariant-hrl observe (x, y, has_key); the skull on the floor of the first room rolls back and forth
with a period of 100 agent steps whatever the player does (RAM[47]). From the bottom of the right ladder (the
scripted key route of tests/test_montezuma.py to its step 48, then DOWN to the floor) the player waits w = 0..99
NOOPs, one per phase, then walks LEFT and jumps (LEFT+FIRE) once when x first drops to <= X. Prints, per jump
point X, the phases after which the player is past the skull (x < 60 on the floor) alive, and how many phases at
least one jump point passes. About 70 s on one core.

    python benchmarks/montezuma_skull.py
"""
from __future__ import annotations

import sys
from pathlib import Path

import gymnasium as gym
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import madrep.envs  # noqa: E402,F401  (registers madrep/MontezumaRoom1-v0)
from test_montezuma import ENV, route  # noqa: E402

NOOP, LEFT, DOWN, LEFTFIRE = 0, 4, 5, 12  # ALE action ids
PERIOD = 100  # agent steps of the skull's back-and-forth (RAM[47] 57 -> 22 -> 72 -> ...)


def main() -> None:
    env = gym.make(ENV).unwrapped
    ids = list(env.ACTION_IDS["full"])
    env.reset(seed=0)
    for a in route()[:48]:
        _, _, _, _, info = env.step(ids.index(a))
    while info["state"][1] > 148:
        _, _, _, _, info = env.step(ids.index(DOWN))
    start = env.snapshot()
    print("on the floor at (x, y) =", tuple(info["state"][:2].tolist()), "after", start[1], "agent steps")

    def passes(wait: int, jump_x: int) -> bool:
        obs = env.restore(start)
        for _ in range(wait):
            obs, _, term, _, _ = env.step(ids.index(NOOP))
            if term:
                return False
        jumped = False
        for _ in range(60):
            a = LEFTFIRE if obs[0] <= jump_x and not jumped else LEFT
            jumped |= a == LEFTFIRE
            obs, _, term, _, _ = env.step(ids.index(a))
            if term:
                return False
            if obs[0] < 60 and obs[1] <= 150:
                return True
        return False

    table = {x: np.array([passes(w, x) for w in range(PERIOD)]) for x in range(76, 125, 4)}
    for x, ok in table.items():
        print(f"jump at x <= {x:3d}: past the skull after {ok.sum():2d} of {PERIOD} phases")
    best = max(int(ok.sum()) for ok in table.values())
    union = int(np.any(np.stack(list(table.values())), axis=0).sum())
    print(f"best single jump point: {best} of {PERIOD} phases; at least one of them: {union} of {PERIOD}")


if __name__ == "__main__":
    main()
