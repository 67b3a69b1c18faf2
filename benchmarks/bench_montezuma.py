"""Agent steps per second of madrep/MontezumaRoom1-v0 (frame skip 4) against ALE itself.

Usage: python benchmarks/bench_montezuma.py [--steps N] [--repeats R]

Uniformly random actions (the 18), a reset whenever an episode ends (life lost, key, 500 steps).
Rows: ALEInterface alone (4 ``act`` calls and one ``getRAM`` per step, restoring the start state
on a lost life: the floor any wrapper pays), the env unwrapped (what ``train-agent`` steps), the
env through ``madrep.envs.make`` (gymnasium's checker wrappers), and gymnasium's
``ALE/MontezumaRevenge-v5`` with frameskip 4, no sticky actions and RAM observations (the
alternative the env was not built on). Median of ``--repeats`` runs.
"""
from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np


def rate(step, reset, actions: np.ndarray) -> float:
    reset()
    t0 = time.perf_counter()
    for a in actions:
        if step(int(a)):
            reset()
    return len(actions) / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    import ale_py
    from ale_py import Action, ALEInterface, LoggerMode, roms

    import madrep.envs as E

    acts = np.random.default_rng(0).integers(0, 18, args.steps)
    ALEInterface.setLoggerMode(LoggerMode.Error)
    ale = ALEInterface()
    ale.setFloat("repeat_action_probability", 0.0)
    ale.loadROM(roms.get_rom_path("montezuma_revenge"))
    start, ram, ale_actions = ale.cloneState(), np.zeros(128, np.uint8), [Action(a) for a in range(18)]

    def ale_step(a: int) -> bool:
        for _ in range(4):
            ale.act(ale_actions[a])
        ale.getRAM(ram)
        return ram[58] < 5

    def gym_step(env):
        def f(a: int) -> bool:
            _, _, term, trunc, _ = env.step(a)
            return term or trunc
        return f

    wrapped = E.make("madrep/MontezumaRoom1-v0")
    raw = wrapped.unwrapped
    gym.register_envs(ale_py)
    v5 = gym.make("ALE/MontezumaRevenge-v5", frameskip=4, repeat_action_probability=0.0, obs_type="ram", full_action_space=True)
    cases = [("ALEInterface, 4 act + getRAM", ale_step, lambda: ale.restoreState(start)),
             ("MontezumaRoom1-v0 (unwrapped)", gym_step(raw), lambda: raw.reset(seed=0)),
             ("MontezumaRoom1-v0 (madrep.envs.make)", gym_step(wrapped), lambda: wrapped.reset(seed=0)),
             ("ALE/MontezumaRevenge-v5 (ram, frameskip 4)", gym_step(v5), lambda: v5.reset(seed=0))]
    print(f"{'stepping':44s} {'agent steps/s':>14s} {'frames/s':>10s}")
    for name, step, reset in cases:
        r = float(np.median([rate(step, reset, acts) for _ in range(args.repeats)]))
        print(f"{name:44s} {r:14.0f} {4 * r:10.0f}")


if __name__ == "__main__":
    main()
