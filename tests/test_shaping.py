"""Reward shaping (eqs. 8.5, 8.6) and the chapter-8 comparison table: the shaping term's formula and
telescoping, its sign along a path to the goal, and `madrep eval shaping` / `madrep eval compare` end to end."""
import json

import numpy as np
import pytest

from _goal_helpers import build
from madrep.cli import main
from madrep.eval.shaping import curve_on_grid, make_shaping, shaping_reward
from madrep.load import load_embedding


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    return build(tmp_path_factory.getbasetemp() / "goal_runs")


def test_shaping_formula_and_telescoping():
    d = np.array([5.0, 4.0, 4.0, 2.0, 0.0])  # d(φ(s_t), φ(g)) along a trajectory
    gamma = 0.9
    F = shaping_reward(d[:-1], d[1:], gamma)
    assert np.allclose(F, [-0.9 * 4 + 5, -0.9 * 4 + 4, -0.9 * 2 + 4, 0 + 2])
    # potential-based: Σ γ^t F_t = Φ(s_0)·1 − γ^T Φ(s_T) with Φ = −d, whatever the path (Ng et al. 1999)
    disc = gamma ** np.arange(len(F))
    assert np.isclose((disc * F).sum(), d[0] - gamma ** len(F) * d[-1])


def test_learned_shaping_rewards_moving_towards_the_goal(runs):
    emb = load_embedding(runs["emb"])
    goal = np.array([8.0, 8.0], np.float32)
    shaping = make_shaping(emb, goal, gamma=0.99)
    path = np.array([[1, 1], [2, 1], [3, 1], [3, 2], [4, 2], [4, 3], [5, 3], [6, 4]], np.float32)
    towards = shaping(path[:-1], path[1:])
    away = shaping(path[1:], path[:-1])
    assert (towards > away).all() and towards.mean() > 0.5 and away.mean() < -0.5, (towards, away)


def test_curve_on_grid_is_a_moving_average():
    ends = np.array([10, 20, 35, 50])
    rets = np.array([1.0, 3.0, 5.0, 7.0])
    c = curve_on_grid(ends, rets, np.array([5, 10, 36, 60]), window=2)
    assert np.isnan(c[0]) and c[1] == 1.0 and c[2] == 4.0 and c[3] == 6.0


def test_cli_shaping_and_compare_end_to_end(runs, tmp_path, capsys):
    rep = tmp_path / "shaping.json"
    rc = main(["eval", "shaping", "--embedding", str(runs["emb"]), "--env", "MountainCarGoal-v0", "--seeds", "2",
               "--steps", "600", "--report", str(rep), "--plots", str(tmp_path / "plots"), "-q"])
    assert rc == 0
    out = capsys.readouterr().out
    assert "DDQN-PR" in out and "DDQN " in out
    r = json.loads(rep.read_text())
    assert r["seeds"] == 2 and set(r["curves"]) == {"DDQN", "DDQN-PR"} and len(r["curves"]["DDQN"]) == 2
    assert all(-200.0 <= r[k] <= 0.0 for k in ("ddqn_final_return_mean", "ddqn_pr_final_return_mean"))  # MountainCar returns
    assert (tmp_path / "plots" / "shaping_curves.png").stat().st_size > 1000

    cmp_rep = tmp_path / "compare.json"
    rc = main(["eval", "compare", "--env", "madrep/GridWorld40-v0", "--dataset", str(runs["data.hdf5"]),
               "--embedding", str(runs["emb"]), "--dynamics", str(runs["dyn"]), "--gcsl", str(runs["gcsl"]),
               "--gcsl-tvp", str(runs["gcsl_tvp"]), "--shaping", str(rep), "--episodes", "2", "--n-sequences", "32",
               "--horizon", "3", "--report", str(cmp_rep), "--plots", str(tmp_path / "cmp"), "-q"])
    assert rc == 0
    table = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in table[1:]] == ["Plan-Dist", "GCSL", "GCSL-TVP", "shortest", "DDQN", "DDQN-PR", "dataset"]
    c = json.loads(cmp_rep.read_text())
    assert c["plan_dist_n_episodes"] == c["gcsl_n_episodes"] == 2
    assert c["dataset_mean_return"] == pytest.approx(-c["dataset_mean_path_length"])  # -1 per step, 0 at the goal
    assert all(k == k.lower() and " " not in k and "-" not in k for k in c), sorted(c)  # snake_case keys
    assert 0.0 <= c["shortest_path_success_rate"] <= 1.0 and c["ddqn_pr_mean_return"] <= 0.0
    assert (tmp_path / "cmp" / "compare.png").stat().st_size > 1000
    rc = main(["eval", "compare", "--env", "madrep/GridWorld40-v0", "--embedding", str(runs["emb"])])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--dynamics" in err


def test_shortest_path_row_is_the_ceiling_on_grid_goals():
    """On the open 40x40 grid the MAD is the cell L1 distance; goals farther than the 50-step limit
    cannot be reached by any policy."""
    from madrep.eval.compare import shortest_path_row
    from madrep.envs.world import resolve_world

    row = shortest_path_row("madrep/GridWorld40-v0", 100, 0)
    env = resolve_world("madrep/GridWorld40-v0").goal_env()
    l1 = []
    for i in range(100):
        _, info = env.reset(seed=i)
        l1.append(np.abs(np.asarray(info["state"])[:2] - np.asarray(env.unwrapped.goal)).sum())
    l1 = np.array(l1, dtype=float)
    assert row["success_rate"] == pytest.approx(np.mean(l1 <= 50)) and 0.9 < row["success_rate"] < 1.0
    assert row["mean_path_length"] == pytest.approx(np.minimum(l1, 50).mean())
    assert row["mean_final_distance"] == pytest.approx(np.maximum(l1 - 50, 0).mean())
    assert shortest_path_row("MountainCar-v0", 3, 0) is None
