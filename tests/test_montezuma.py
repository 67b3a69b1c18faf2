"""madrep/MontezumaRoom1-v0: the RAM reader on scripted ALE frames, termination rules, determinism, bad input."""
from __future__ import annotations

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import madrep.envs as E
from madrep.envs.montezuma import REDUCED_ACTIONS, read_ram_state
from madrep.errors import BadInput

pytest.importorskip("ale_py")

ENV = "madrep/MontezumaRoom1-v0"
NOOP, FIRE, UP, RIGHT, LEFT, DOWN, RIGHTFIRE, LEFTFIRE = 0, 1, 2, 3, 4, 5, 11, 12
# A route from the start to the key (ALE action ids, run-length coded), found once by a Go-Explore-style
# search over (room, x // 8, y // 8, inventory) cells: jump from the start platform onto the rope, jump
# to the lower right ledge, down the right ladder, left along the floor jumping the skull, up the left
# ladder, left to the wall, jump for the key. 162 agent steps.
KEY_ROUTE = [(RIGHTFIRE, 1), (LEFTFIRE, 2), (FIRE, 2), (UP, 9), (RIGHTFIRE, 7), (NOOP, 15), (FIRE, 6), (DOWN, 9), (FIRE, 9),
             (LEFTFIRE, 8), (DOWN, 3), (LEFTFIRE, 9), (RIGHT, 7), (LEFTFIRE, 15), (NOOP, 4), (LEFT, 17), (UP, 9), (RIGHT, 3),
             (LEFT, 25), (FIRE, 2)]


def route() -> list[int]:
    return [a for a, n in KEY_ROUTE for _ in range(n)]


def play(env, actions):
    out = []
    for a in actions:
        obs, r, term, trunc, info = env.step(a)
        out.append((obs, r, term, trunc, info))
        if term or trunc:
            break
    return out


@pytest.fixture(scope="module")
def env():
    e = E.make(ENV).unwrapped
    yield e
    e.close()


def test_import_does_not_import_ale_py():
    code = "import sys, madrep, madrep.envs, madrep.train.agent; print(int('ale_py' in sys.modules))"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "0"


def test_ram_reader_on_hand_made_ram():
    ram = np.zeros(128, dtype=np.uint8)
    ram[[42, 43, 65]] = [10, 200, 0x22]
    assert read_ram_state(ram).tolist() == [10, 200, 1]  # key bit 0x02
    ram[65] = 0x20  # another item, not the key
    assert read_ram_state(ram).tolist() == [10, 200, 0] and read_ram_state(ram).dtype == np.int64


def test_start_frame(env):
    obs, info = env.reset(seed=0)
    assert info["state"].tolist() == [77, 235, 0] and info["state"].dtype == np.int64  # start platform, no key
    assert (info["lives"], info["room"]) == (5, 1) and env.ale.lives() == 6  # ALE's lives() is RAM[58] + 1
    assert obs.dtype == np.float32 and obs.tolist() == [77.0, 235.0, 0.0] and env.observation_space.contains(obs)
    assert env.action_space.n == 18 and env.max_steps == 500 and env.frame_skip == 4


def test_walking_right_moves_x_then_the_fall_costs_a_life(env):
    env.reset(seed=0)
    steps = play(env, [RIGHT] * 12)
    xs = [int(s[4]["state"][0]) for s in steps]
    ys = [int(s[4]["state"][1]) for s in steps]
    assert xs[:3] == [81, 85, 89] and ys[:3] == [235] * 3  # 1 px per frame, 4 per agent step
    assert ys[3:8] == [227, 219, 211, 203, 195]  # off the platform's edge: y falls (y counts upwards)
    obs, r, term, trunc, info = steps[-1]
    assert len(steps) == 9 and term and not trunc and r == 0.0 and info["lives"] == 4 and info["state"][1] == 192


def test_walking_into_the_skull_costs_a_life(env):
    env.reset(seed=0)
    play(env, route()[:60])  # the key route as far as the floor below the right ladder
    steps = play(env, [LEFT] * 20)
    obs, r, term, trunc, info = steps[-1]
    assert [int(s[4]["state"][1]) for s in steps] == [148] * len(steps)  # on the floor all along
    assert len(steps) == 11 and term and r == 0.0 and info["lives"] == 4 and info["state"][0] == 92


def test_middle_ladder_lowers_y(env):
    env.reset(seed=0)
    steps = play(env, [DOWN] * 9)
    st = np.array([s[4]["state"] for s in steps])
    assert st[:7, 0].tolist() == [77] * 7 and st[:7, 1].tolist() == [223, 219, 215, 211, 207, 203, 199]
    assert st[7:, 1].tolist() == [192, 192] and st[8, 0] < st[7, 0] < 77  # the conveyor carries it left
    assert not any(s[2] for s in steps) and all(s[4]["state"][2] == 0 for s in steps)


def test_scripted_route_picks_up_the_key(env):
    env.reset(seed=0)
    steps = play(env, route())
    rewards = [s[1] for s in steps]
    assert len(steps) == 162 and rewards[-1] == 1.0 and sum(rewards) == 1.0
    obs, _, term, trunc, info = steps[-1]
    assert term and not trunc and info["state"].tolist() == [9, 203, 1] and info["lives"] == 5
    assert int(env.ale.getRAM()[65]) == 0x02 and obs.tolist() == [9.0, 203.0, 1.0]
    assert all(s[4]["state"][2] == 0 for s in steps[:-1])


def test_snapshot_and_restore_replay_the_route(env):
    env.reset(seed=0)
    acts = route()
    here = play(env, acts[:80])[-1][0]
    snap = env.snapshot()
    first = play(env, acts[80:])
    assert env.restore(snap).tolist() == here.tolist() and here[1] < 200  # back on the floor, not at the start
    again = play(env, acts[80:])
    assert len(first) == len(again) == 82 and again[-1][1] == 1.0 and again[-1][2]  # the key, at the same step
    assert [s[4]["state"].tolist() for s in again] == [s[4]["state"].tolist() for s in first]
    short = E.make(ENV, max_steps=90).unwrapped  # the step count comes back too: the time limit falls where it did
    short.reset(seed=0)
    play(short, acts[:80])
    snap = short.snapshot()
    assert len(play(short, acts[80:])) == 10
    short.restore(snap)
    again = play(short, acts[80:])
    assert len(again) == 10 and again[-1][3] and not again[-1][2]
    short.close()


def test_reduced_actions_and_continuing_after_the_key():
    env = E.make(ENV, actions="reduced", stop_at_key=False, max_steps=170).unwrapped
    ids = {a: i for i, a in enumerate(REDUCED_ACTIONS)}
    assert env.action_space.n == 8
    env.reset(seed=0)
    steps = play(env, [ids[a] for a in route()] + [ids[NOOP]] * 20)
    assert [i for i, s in enumerate(steps) if s[1]] == [161]  # the key, once
    assert len(steps) == 170 and steps[-1][3] and not steps[-1][2] and steps[-1][4]["state"][2] == 1  # time limit


def test_reset_is_deterministic_for_a_seed():
    a = E.make(ENV, sticky=0.25, noop_max=30).unwrapped
    b = E.make(ENV, sticky=0.25, noop_max=30).unwrapped
    acts = np.random.default_rng(0).integers(0, 18, 300)

    def trajectory(env, seed):
        _, info = env.reset(seed=seed)
        out = [info["state"]]
        for x in acts:
            _, _, term, trunc, info = env.step(int(x))
            out.append(info["state"])
            if term or trunc:
                _, info = env.reset()
                out.append(info["state"])
        return np.array(out)

    t1, t2 = trajectory(a, 3), trajectory(b, 3)
    np.testing.assert_array_equal(t1, t2)
    np.testing.assert_array_equal(trajectory(a, 3), t1)  # again after a used episode
    assert not np.array_equal(trajectory(a, 4), t1)  # another seed: other no-ops and sticky frames


def test_observations_stay_in_the_space_and_check_env(env):
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(400):
        obs, r, term, trunc, info = env.step(int(rng.integers(18)))
        assert env.observation_space.contains(obs) and r in (0.0, 1.0)
        if term or trunc:
            obs, _ = env.reset()


@pytest.mark.parametrize("kwargs, match", [
    ({"nope": 1}, r"^bad keyword argument for env 'madrep/MontezumaRoom1-v0': .*nope"),
    ({"actions": "all"}, r"^MontezumaRoom1 actions: 'all' is not one of full, reduced$"),
    ({"sticky": 1.0}, r"^MontezumaRoom1 sticky: 1.0 must be in \[0, 1\)$"),
    ({"frame_skip": 0}, r"^MontezumaRoom1 frame_skip: 0 must be an integer >= 1$"),
])
def test_bad_kwargs_are_one_line(kwargs, match):
    with pytest.raises(BadInput, match=match) as e:
        E.make(ENV, **kwargs)
    assert "\n" not in str(e.value)


def test_listed_and_known_regions(env):
    assert ENV in dict(E.list_envs()) and E.provides_state(ENV) and not E.is_discrete_world(ENV)
    assert env.room_labels(np.array([[77, 235, 0], [9, 203, 1]])).tolist() == [4 + 17 * 14, 0 + 17 * 12]  # ⌊x/16⌋ + 17 ⌊y/16⌋


def test_train_agent_runs_on_montezuma(tmp_path):
    from madrep.agents.configs import AgentConfig
    from madrep.train.agent import train_agent

    run = train_agent(ENV, tmp_path / "q", AgentConfig(agent="q", steps=600, seed=0), env_kwargs={"max_steps": 50})
    summary = json.loads((run / "summary.json").read_text())
    assert summary["episodes"] >= 1 and summary["shortest_path_length"] is None and summary["total_env_steps"] == 600
