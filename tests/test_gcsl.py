"""GCSL / GCSL-TVP (eq. 2.39): hindsight relabelling stays inside episodes with 1 <= k <= min(H, T - t),
trained policies beat random on a small grid, box actions learn (mse and gaussian), and the CLI runs."""
import json

import numpy as np
import pytest

from _goal_helpers import build, random_actor, small_grid
from madrep.cli import main
from madrep.data import load_dataset
from madrep.eval.rollouts import goal_metrics, run_goal_episodes
from madrep.load import load_gcsl
from madrep.train.gcsl import GCSLConfig, HindsightSampler, train_gcsl
from test_dynamics import _point_dataset


@pytest.fixture(scope="session")
def runs(tmp_path_factory):
    return build(tmp_path_factory.getbasetemp() / "goal_runs")


def test_hindsight_relabelling_stays_in_episode(runs):
    ds = load_dataset(runs["data.hdf5"])
    H = 7
    s_i, a_i, g_i, k = HindsightSampler(ds, np.arange(ds.n_steps), H, np.random.default_rng(0)).sample(20000)
    ep_obs, ep_step = ds.obs_episode(), ds.step_episode()
    assert (ep_obs[s_i] == ep_step[a_i]).all() and (ep_obs[g_i] == ep_obs[s_i]).all()
    assert (g_i - s_i == k).all() and k.min() == 1 and k.max() == H
    t = a_i - ds.step_offsets[ep_step[a_i]]
    assert (k <= ds.episode_lengths[ep_step[a_i]] - t).all()
    assert (s_i == a_i + ep_step[a_i]).all()  # s_t is the observation before a_t
    # k is uniform on its range: for steps with >= H steps left every k in 1..H is about equally likely
    far = ds.episode_lengths[ep_step[a_i]] - t >= H
    counts = np.bincount(k[far], minlength=H + 1)[1:]
    assert counts.min() > 0.8 * counts.mean()


def test_gcsl_and_tvp_beat_random_on_small_grid(runs):
    rand = goal_metrics(run_goal_episodes(small_grid, random_actor(1), 24, seed=200))
    for name in ("gcsl", "gcsl_tvp"):
        run = load_gcsl(runs[name])
        m = goal_metrics(run_goal_episodes(small_grid, run.act, 24, seed=200))
        assert m["success_rate"] >= rand["success_rate"] + 0.3, (name, m, rand)
        assert run.tvp == (name == "gcsl_tvp")
        s = json.loads((runs[name] / "summary.json").read_text())
        assert s["val_accuracy"] > 0.4  # 4 actions: chance is 0.25


@pytest.mark.parametrize("loss", ["mse", "gaussian"])
def test_box_actions_learn(tmp_path, loss):
    ds = _point_dataset()
    cfg = GCSLConfig(hidden=(64, 64), steps=150, batch_size=256, lr=3e-3, horizon=1, continuous_loss=loss, log_every=10)
    s = train_gcsl(ds, tmp_path / loss, cfg, progress=False).read_summary()
    rows = [float(r["val_loss"]) for r in __import__("madrep.runs", fromlist=["RunDir"]).RunDir(tmp_path / loss).read_metrics()]
    assert s["val_loss"] < rows[0] - 0.2 * abs(rows[0])
    # with k = 1 the goal determines the action (s' = s + a away from the walls): check it is recovered
    run = load_gcsl(tmp_path / loss)
    s0 = np.array([[4.0, 4.0]] * 3, np.float32)
    a = np.array([[0.5, -0.5], [-0.8, 0.2], [0.0, 0.9]], np.float32)
    pred = run.act(s0, s0 + a)
    assert np.abs(pred - a).mean() < 0.2, pred


def test_cli_train_and_eval(runs, tmp_path, capsys):
    out = tmp_path / "tvp"
    rc = main(["train-gcsl", str(runs["data.hdf5"]), "--out", str(out), "--tvp", "--steps", "20", "--hidden", "32,", "-q"])
    assert rc == 0 and "GCSL-TVP" in capsys.readouterr().out
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["tvp"] and cfg["config"]["horizon"] == 24
    rep = tmp_path / "r.json"
    rc = main(["eval", "gcsl", str(runs["gcsl_tvp"]), "--env", "madrep/GridWorld40-v0", "--episodes", "2", "--report", str(rep), "-q"])
    assert rc == 0 and "GCSL-TVP" in capsys.readouterr().out
    r = json.loads(rep.read_text())
    assert r["method"] == "gcsl-tvp" and r["n_episodes"] == 2 and 0.0 <= r["success_rate"] <= 1.0
    rc = main(["train-gcsl", str(runs["data.hdf5"]), "--out", str(tmp_path / "x"), "--continuous-loss", "huber"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--continuous-loss" in err
    rc = main(["eval", "gcsl", str(runs["dyn"]), "--env", "madrep/GridWorld40-v0"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "'gcsl' run" in err


class _LineEmbedding:
    """A 1-D embedding whose distance is |z_g - z_s| (the MAD of a chain): hand-computable advantages."""

    obs_shape = (1,)
    path = "line"

    def embed(self, obs):
        return np.asarray(obs, np.float32).reshape(-1, 1)

    def distance_z(self, zs, zg):
        return np.abs(np.asarray(zg, np.float64) - np.asarray(zs, np.float64)).sum(-1)


def test_mad_advantage_weights_by_hand():
    """w = min(exp(beta A), w_max), A = d(s_t, g) - d(s_{t+1}, g) - 1: a step toward g has A = 0, one away A = -2."""
    from madrep.data.dataset import Dataset
    from madrep.train.gcsl import MadAdvantage

    obs = np.array([[0.0], [1.0], [2.0], [1.0]], np.float32)  # one episode: right, right, left
    ds = Dataset.from_episodes([{"observations": obs, "actions": np.array([1, 1, 0]), "rewards": np.zeros(3),
                                 "terminations": np.zeros(3, bool), "truncations": np.array([False, False, True])}])
    w = MadAdvantage(_LineEmbedding(), ds, beta=0.5, max_weight=100.0)
    np.testing.assert_allclose(w.advantage(np.array([0, 1, 2]), np.array([3, 3, 3])), [0.0, -2.0, 0.0])  # goal obs 3 is x = 1
    np.testing.assert_allclose(w(np.array([0, 1, 2]), np.array([2, 2, 0])), [1.0, 1.0, 1.0])  # each toward its goal
    np.testing.assert_allclose(w(np.array([2]), np.array([2])), [np.exp(-1.0)], rtol=1e-6)  # from the goal, away: A = -2
    big = MadAdvantage(_LineEmbedding(), ds, beta=10.0, max_weight=3.0)
    big.advantage = lambda s, g: np.array([1.0, -1.0])
    np.testing.assert_allclose(big(None, None), [3.0, np.exp(-10.0)], rtol=1e-5)  # clipped at w_max


def test_weighted_gcsl_loss_by_hand():
    import torch

    from madrep.models.policy import GCSLPolicy, gcsl_loss

    pol = GCSLPolicy(1, 1, False, (4,), False, 5, a_low=torch.tensor([-1.0]), a_high=torch.tensor([1.0]))
    out, a = torch.tensor([[0.0], [1.0]]), torch.tensor([[0.0], [0.0]])  # squared errors 0 and 1 (half-range 1)
    assert float(gcsl_loss(pol, out, a)) == pytest.approx(0.5)
    assert float(gcsl_loss(pol, out, a, weights=torch.tensor([2.0, 0.5]))) == pytest.approx(0.25)


def test_mad_advantage_gcsl_reaches_goals(runs, tmp_path):
    """GCSL weighted by the MAD advantages of the session's embedding: beats random by as much as plain GCSL."""
    ds = load_dataset(runs["data.hdf5"])
    cfg = GCSLConfig(hidden=(64, 64), steps=250, batch_size=256, lr=2e-3, log_every=250, seed=0, embedding=str(runs["emb"]),
                     advantage_beta=1.0)
    train_gcsl(ds, tmp_path / "adv", cfg, progress=False)
    config = json.loads((tmp_path / "adv" / "config.json").read_text())
    assert config["embedding"]["weights_sha256"] and config["config"]["embedding"] == str(runs["emb"])
    rand = goal_metrics(run_goal_episodes(small_grid, random_actor(1), 24, seed=200))
    m = goal_metrics(run_goal_episodes(small_grid, load_gcsl(tmp_path / "adv").act, 24, seed=200))
    assert m["success_rate"] >= rand["success_rate"] + 0.3, (m, rand)
