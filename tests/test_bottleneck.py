"""Bottleneck states by MAD centrality (eq. 7.15), betweenness from distances, the eval bottleneck CLI."""
from __future__ import annotations

import json

import networkx as nx
import numpy as np
import pytest
from scipy.stats import spearmanr

from madrep.algorithms.centrality import centrality, mad_betweenness, symmetrize
from madrep.algorithms.partition import ExactMetric
from madrep.envs.regions import world_graph
from madrep.eval.bottleneck import overlap_at_k, top_k
from tests._partition_helpers import four_rooms_dataset, four_rooms_embedding, one_line_error, tmpdir


def test_centrality_is_eq_7_15_on_a_path():
    n = 7
    d = np.abs(np.arange(n)[:, None] - np.arange(n)[None, :]).astype(float)
    c = centrality(d)
    assert c == pytest.approx((n - 1) / d.sum(1))  # (n - 1) * eq. 7.15
    assert top_k(c, 1).tolist() == [3]
    assert c[0] == pytest.approx(c[-1]) and c[3] > c[2] > c[1] > c[0]


def test_unreachable_pairs_and_symmetrised_min():
    d = np.array([[0.0, 1.0, 2.0], [np.inf, 0.0, 1.0], [np.inf, np.inf, 0.0]])  # one-way chain 0 -> 1 -> 2
    s = symmetrize(d, "min")
    assert np.isfinite(s).all() and (s == s.T).all() and s[2, 0] == 2.0
    c = centrality(d)  # directed: state 2 reaches nobody -> 0; state 1 reaches one of two -> scaled by 1/2
    assert c[2] == 0.0 and c[1] == pytest.approx(0.5 * 1 / 1.0) and c[0] == pytest.approx(2 / 3)
    assert top_k(centrality(s), 1).tolist() == [1]


def test_betweenness_from_exact_mad_matches_networkx_on_four_rooms():
    env, g = world_graph("FourRooms-v0", goal=None)
    b = mad_betweenness(g.distances, np.random.default_rng(0), n_pairs=20000)
    ref = nx.betweenness_centrality(nx.from_scipy_sparse_array(g.adjacency, create_using=nx.DiGraph))
    ref = np.array([ref[i] for i in range(g.n_states)])
    assert spearmanr(b, ref).statistic > 0.85
    from madrep.envs.regions import doorway_states

    doors = g.states[doorway_states(env, g), :2]
    to_door = np.abs(g.states[:, None, :2] - doors[None]).sum(-1).min(1)
    assert len(doors) == 4 and (to_door[top_k(b, 3)] <= 1).all()  # betweenness singles out the doorways' sides
    assert to_door[top_k(b, 6)].mean() < 0.5 * to_door.mean()
    assert overlap_at_k(b, ref, 10) >= 0.6


def test_keydoorgridworld_exact_closeness_peaks_around_the_key():
    env, g = world_graph("KeyDoorGridWorld-v0")
    c = centrality(symmetrize(g.distances, "min"))
    top = g.states[top_k(c, 10)]
    key = np.array(env.items[0])
    d_top = np.abs(top[:, :2] - key).sum(1).mean()
    d_all = np.abs(g.states[:, :2] - key).sum(1).mean()
    assert d_top < 0.5 * d_all


def test_eval_bottleneck_cli_learned_vs_exact(capsys):
    from madrep.cli import main

    emb = str(four_rooms_embedding())
    rep, plots = tmpdir() / "bn.json", tmpdir() / "bn-plots"
    png = plots / "bottleneck.png"
    rc = main(["eval", "bottleneck", "--embedding", emb, "--env", "madrep/FourRooms-v0", "--env-kwargs", '{"goal": null}',
               "--top-k", "10", "--report", str(rep), "--plots", str(plots)])
    out = capsys.readouterr().out
    assert rc == 0 and "spearman_vs_exact_closeness" in out and "rank" in out
    r = json.loads(rep.read_text())
    assert r["ranking"] == "closeness" and r["n_states"] == 104
    assert r["spearman_vs_exact_closeness"] >= 0.9
    assert len(r["top_states"]) == 10 and png.stat().st_size > 1000
    # from a dataset alone: distinct observations scored with the learned distance
    rep2 = tmpdir() / "bn-ds.json"
    rc = main(["eval", "bottleneck", "--embedding", emb, "--dataset", str(four_rooms_dataset()), "--ranking", "betweenness",
               "--pairs", "3000", "--report", str(rep2)])
    assert rc == 0
    r2 = json.loads(rep2.read_text())
    assert r2["n_states"] == 104 and r2["ranking"] == "betweenness" and len(r2["top_scores"]) == 10


def test_eval_bottleneck_bad_input(capsys):
    from madrep.envs.grid_walks import grid_random_walks
    from madrep.data import write_dataset
    import madrep.envs as E

    emb = str(four_rooms_embedding())
    one_line_error(capsys, ["eval", "bottleneck", "--embedding", emb])  # neither --env nor --dataset
    one_line_error(capsys, ["eval", "bottleneck", "--embedding", emb, "--env", "madrep/FourRooms-v0", "--ranking", "pagerank"])
    one_line_error(capsys, ["eval", "bottleneck", "--embedding", str(tmpdir() / "missing-run"), "--env", "madrep/FourRooms-v0"])
    line = one_line_error(capsys, ["eval", "bottleneck", "--embedding", emb, "--env", "madrep/KeyDoorGridWorld-v0"])
    assert "shape" in line
    ds = grid_random_walks(E.make("FourRooms-v0").unwrapped, 3, seed=0)
    ds.observations[:] = ds.observations[0]
    one = write_dataset(ds, tmpdir() / "one-state.hdf5", format="hdf5")
    line = one_line_error(capsys, ["eval", "bottleneck", "--embedding", emb, "--dataset", str(one)])
    assert "single distinct state" in line


def test_exact_metric_pairwise_matches_graph():
    env, g = world_graph("FourRooms-v0", goal=None)
    m = ExactMetric(g)
    assert np.array_equal(m.pairwise(g.observations[:5], g.observations), g.distances[:5])
