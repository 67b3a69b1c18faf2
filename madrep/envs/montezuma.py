"""Montezuma's Revenge, first room (thesis §5.3, Figs 5.2 b and 5.5): pick up the key, observed through RAM.

``madrep/MontezumaRoom1-v0`` runs the Atari 2600 ROM that ships with ``ale-py`` on ALE's own
``ALEInterface`` (no gymnasium ALE wrapper: one Python loop of ``act`` calls per agent step is as
fast as ALE's internal frame skip, and sticky actions stay under the env's own seeded generator).
``ale_py`` is imported only when the env is made, never by ``import madrep``.

RAM bytes read (ALE's 128-byte RAM; index = Atari address − 0x80). Each was checked on scripted
action sequences (``tests/test_montezuma.py``), not taken on trust:

=========  ==================================================================================
RAM[3]     room number: 1 is the first room (the start); 0 / 2 lie behind its left / right doors
RAM[42]    player x, left to right, 1..152 seen: 77 at the start; walking moves it 1 per frame
           (4 per agent step at frame skip 4)
RAM[43]    player y, *bottom to top*, 148..252 seen in the room: 235 on the start platform,
           192 on the conveyor and on the two lower ledges, 148 on the floor; climbing down a
           ladder lowers it 4 per agent step, a jump raises it (at most +17)
RAM[58]    lives left: 5 at the start (ALE's ``lives()`` is RAM[58] + 1); it drops by one on
           the frame a fatal fall lands (walking right off the start platform) and on the
           agent step the rolling skull is touched (walking left along the floor into it)
RAM[65]    inventory bit mask: 0 at the start, 0x02 once the room's key is picked up (ALE's
           score +100 on the same frame; RAM[66], the room's object mask, goes 15 → 14). Using
           the key on a door clears the bit again (0x20 is another item, from later rooms)
=========  ==================================================================================

Observation: float32 (x, y, has_key) with has_key = RAM[65] & 0x02 != 0, clipped to the Box
x ∈ [0, 160], y ∈ [128, 256], has_key ∈ {0, 1} (the ranges every room of the game stays in).
The thesis observes (x, y) (Table 5.1); with the default ``stop_at_key`` has_key is 1 only on the
last observation of an episode. ``info["state"]`` is the int64 vector (x, y, has_key) the madrep
agents read, plus ``info["lives"]`` and ``info["room"]``.

Actions: ``actions="full"`` (default) is ALE's action set for this game, all 18 (NOOP, FIRE, UP,
RIGHT, LEFT, DOWN, the diagonals, and each with FIRE; FIRE jumps); ``"reduced"`` is the usual 8:
NOOP, FIRE, UP, RIGHT, LEFT, DOWN, RIGHT+FIRE, LEFT+FIRE (each listed with its ALE action id in
``MontezumaRoom1.ACTION_IDS``).

Dynamics: every action is repeated for ``frame_skip`` = 4 frames (the usual ALE setting, Machado
et al. 2018) with no sticky actions by default, so the env is deterministic; ``sticky`` = p repeats
the previous frame's action instead with probability p on each frame (ALE v5 uses 0.25), drawn
from the env's generator seeded by ``reset(seed=...)``. ALE's reset already hands over a game in
play (the first RIGHT moves x from 77 to 81); every reset restores one saved start state, then
takes a seeded number of NOOP agent steps in [0, ``noop_max``] (default 0: one fixed start).

Episode: reward 1 and ``terminated`` when the key is picked up (``stop_at_key=False`` keeps
going; the reward stays 1 for the key and 0 otherwise); ``terminated`` with reward 0 when a life
is lost (the usual single-life ALE practice for exploration, as in Go-Explore's and SIL's first
room experiments: a dead agent cannot undo its fall) or the player leaves room 1 (through a door,
which needs the key); ``truncated`` after ``max_steps`` = 500 agent steps (2000 frames; the thesis
gives its Key-door-treasure budget, 300 steps, but none for Montezuma; the scripted route in the
tests takes 162).

Regions: ``room_labels`` is the thesis' oracle grid compression of the location,
⌊x / cell⌋, ⌊y / cell⌋ (``cell`` = 16 by default) as one integer id, so
``train-agent --agent hrl --partition known`` runs on this env.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from madrep.errors import BadInput

RAM_ROOM, RAM_X, RAM_Y, RAM_LIVES, RAM_INVENTORY = 3, 42, 43, 58, 65
KEY_BIT = 0x02
START_ROOM = 1
OBS_LOW = np.array([0.0, 128.0, 0.0], dtype=np.float32)
OBS_HIGH = np.array([160.0, 256.0, 1.0], dtype=np.float32)
FULL_ACTIONS = tuple(range(18))  # ALE's Action enum: NOOP, FIRE, UP, RIGHT, LEFT, DOWN, UPRIGHT, ..., DOWNLEFTFIRE
REDUCED_ACTIONS = (0, 1, 2, 3, 4, 5, 11, 12)  # NOOP, FIRE, UP, RIGHT, LEFT, DOWN, RIGHTFIRE, LEFTFIRE


@dataclass(frozen=True)
class RoomSpec:
    """What ``region_function(\"known\", env)`` looks for: the env has known regions (grid cells)."""

    regions: str = "cells"
    cell: int = 16
    description: str = "Montezuma's Revenge, first room: pick up the key (ale-py, RAM (x, y, has_key), frame skip 4)"


def read_ram_state(ram: np.ndarray) -> np.ndarray:
    """(x, y, has_key) as int64 from ALE's 128-byte RAM (module docstring: RAM[42], RAM[43], RAM[65] & 0x02)."""
    return np.array([ram[RAM_X], ram[RAM_Y], int(ram[RAM_INVENTORY] & KEY_BIT != 0)], dtype=np.int64)


class MontezumaRoom1(gym.Env):
    """The first room of Montezuma's Revenge, task: pick up the key (module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 15}
    DESCRIPTION = RoomSpec.description
    ACTION_IDS = {"full": FULL_ACTIONS, "reduced": REDUCED_ACTIONS}

    def __init__(self, max_steps: int = 500, frame_skip: int = 4, sticky: float = 0.0, noop_max: int = 0,
                 stop_at_key: bool = True, actions: str = "full", cell: int = 16, render_mode: str | None = None) -> None:
        if actions not in self.ACTION_IDS:
            raise BadInput(f"MontezumaRoom1 actions: {actions!r} is not one of full, reduced")
        for name, v, lo in (("max_steps", max_steps, 1), ("frame_skip", frame_skip, 1), ("noop_max", noop_max, 0), ("cell", cell, 1)):
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise BadInput(f"MontezumaRoom1 {name}: {v!r} must be an integer >= {lo}")
        if not 0.0 <= float(sticky) < 1.0:
            raise BadInput(f"MontezumaRoom1 sticky: {sticky!r} must be in [0, 1)")
        if render_mode not in (None, "rgb_array"):
            raise BadInput(f"MontezumaRoom1 render_mode: {render_mode!r} is not one of None, rgb_array")
        try:
            from ale_py import Action, ALEInterface, LoggerMode, roms
        except ImportError:  # pragma: no cover - ale-py is a dependency
            raise BadInput("madrep/MontezumaRoom1-v0 needs ale-py (pip install ale-py==0.12.1)") from None
        ALEInterface.setLoggerMode(LoggerMode.Error)
        self.ale = ALEInterface()
        self.ale.setInt("random_seed", 0)
        self.ale.setFloat("repeat_action_probability", 0.0)  # sticky actions are ours, under the env's seed
        self.ale.loadROM(roms.get_rom_path("montezuma_revenge"))
        self._start = self.ale.cloneState()
        self._actions = [Action(a) for a in self.ACTION_IDS[actions]]
        self._noop = Action(0)
        self.max_steps, self.frame_skip, self.sticky, self.noop_max = int(max_steps), int(frame_skip), float(sticky), int(noop_max)
        self.stop_at_key, self.action_set, self.render_mode = bool(stop_at_key), actions, render_mode
        self.grid_spec = RoomSpec(cell=int(cell))
        self.action_space = spaces.Discrete(len(self._actions))
        self.observation_space = spaces.Box(OBS_LOW, OBS_HIGH, dtype=np.float32)
        self._ram = np.zeros(128, dtype=np.uint8)
        self._state = np.zeros(3, dtype=np.int64)
        self._last = self._noop
        self._t, self._lives = 0, 0

    # ------------------------------------------------------------------ RAM
    def _read(self) -> np.ndarray:
        self.ale.getRAM(self._ram)
        self._state = read_ram_state(self._ram)
        return self._state

    def _obs(self) -> np.ndarray:
        return np.clip(self._state.astype(np.float32), OBS_LOW, OBS_HIGH)

    def _info(self) -> dict[str, Any]:
        return {"state": self._state.copy(), "lives": int(self._ram[RAM_LIVES]), "room": int(self._ram[RAM_ROOM])}

    # ------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self.ale.restoreState(self._start)
        self._last = self._noop
        n = int(self.np_random.integers(self.noop_max + 1)) if self.noop_max else 0
        for _ in range(n * self.frame_skip):
            self.ale.act(self._noop)
        self._read()
        self._t, self._lives = 0, int(self._ram[RAM_LIVES])
        return self._obs(), self._info()

    def step(self, action: int):
        i = int(action)
        if not 0 <= i < len(self._actions) or i != action:
            raise BadInput(f"MontezumaRoom1 action: {action!r} is not in {self.action_space}")
        a = self._actions[i]
        had_key = bool(self._state[2])
        for _ in range(self.frame_skip):
            frame_a = self._last if self.sticky and self.np_random.random() < self.sticky else a
            self.ale.act(frame_a)
            self._last = frame_a
        self._read()
        self._t += 1
        got_key = bool(self._state[2]) and not had_key
        died = int(self._ram[RAM_LIVES]) < self._lives or self.ale.game_over()
        left = int(self._ram[RAM_ROOM]) != START_ROOM
        terminated = died or left or (got_key and self.stop_at_key)
        truncated = not terminated and self._t >= self.max_steps
        return self._obs(), (1.0 if got_key else 0.0), terminated, truncated, self._info()

    def snapshot(self) -> tuple:
        """The emulator and episode state (ALE state, step count, lives, last action for sticky actions), for
        :meth:`restore`: replaying from one point, e.g. every phase of the skull (``benchmarks/montezuma_skull.py``)."""
        return self.ale.cloneState(), self._t, self._lives, self._last

    def restore(self, snap: tuple) -> np.ndarray:
        """Go back to a :meth:`snapshot` of this env; returns the observation there."""
        state, self._t, self._lives, self._last = snap
        self.ale.restoreState(state)
        self._read()
        return self._obs()

    def render(self):
        return self.ale.getScreenRGB() if self.render_mode == "rgb_array" else None

    # ------------------------------------------------------------------ what the agents use
    def room_labels(self, states: np.ndarray) -> np.ndarray:
        """Grid-cell region of each state (…, k >= 2): ⌊x / cell⌋ + (⌊256 / cell⌋ + 1) ⌊y / cell⌋ (Fig. 5.2 b), int64."""
        s = np.asarray(states, dtype=np.int64)
        d = self.grid_spec.cell
        return s[..., 0] // d + (256 // d + 1) * (s[..., 1] // d)

    def encode(self, states: np.ndarray) -> np.ndarray:
        """Integer id x + 256 (y + 256 has_key) of each state (…, 3), for tabular agents."""
        s = np.asarray(states, dtype=np.int64)
        return s[..., 0] + 256 * (s[..., 1] + 256 * s[..., 2])

    @property
    def n_codes(self) -> int:
        """Size of the integer state-id space of :meth:`encode`."""
        return 256 * 256 * 2

    def goal_state(self) -> None:
        """No single goal state (the key can be reached at several positions): no shortest path."""
        return None

    def describe(self) -> list[tuple[str, str]]:
        """Rows for ``madrep envs madrep/MontezumaRoom1-v0``."""
        return [("max_steps", str(self.max_steps)), ("frame_skip", str(self.frame_skip)), ("sticky", str(self.sticky)),
                ("noop_max", str(self.noop_max)), ("actions", f"{self.action_set} ({self.action_space.n})"),
                ("stop_at_key", str(self.stop_at_key)), ("cell", str(self.grid_spec.cell)),
                ("ram", "room 3, x 42, y 43, lives 58, inventory 65 (key bit 0x02)")]
