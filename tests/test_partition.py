"""MAD centroid partitions (Algorithm 7.1, eq. 7.13) and partition properties (Defs. 2-5)."""
from __future__ import annotations

import json

import numpy as np
import pytest

import madrep.envs as E
from madrep.algorithms.partition import CentroidPartition, ExactMetric, centroid_partition, mad_centroids, nearest_centroid
from madrep.envs.regions import doorway_states, reference_regions, world_graph
from madrep.eval.partition import matched_error, partition_properties
from tests._partition_helpers import four_rooms_dataset, four_rooms_embedding, one_line_error, tmpdir


class MatrixMetric:
    """distance(src, dst) = D[src, dst] for integer 'observations' (B, 1)."""

    def __init__(self, d: np.ndarray) -> None:
        self.d = d

    def distance(self, src, dst):
        return self.d[np.asarray(src)[..., 0], np.asarray(dst)[..., 0]]


def sequential_centroids(d: np.ndarray, order: np.ndarray, t: float) -> list[int]:
    """Algorithm 7.1 written as the thesis loop (reference implementation for the test)."""
    cents: list[int] = []
    for i, s in enumerate(order):
        if not cents or all(d[order[c], s] > t for c in cents):
            cents.append(i)
    return cents


def test_centroids_follow_algorithm_7_1_on_random_asymmetric_metric():
    rng = np.random.default_rng(3)
    n = 60
    d = rng.uniform(0, 10, size=(n, n))
    np.fill_diagonal(d, 0)
    order = rng.permutation(n)
    obs = order[:, None]
    for t in (1.0, 3.0, 6.5):
        got = mad_centroids(MatrixMetric(d), obs, t)
        assert got.tolist() == sequential_centroids(d, order, t)
    assert mad_centroids(MatrixMetric(d), obs, 100.0).tolist() == [0]


def test_nearest_centroid_takes_the_first_of_ties():
    d = np.array([[1.0, 2.0, 0.0], [1.0, 0.5, 0.0], [3.0, 0.5, 4.0]])
    assert nearest_centroid(d).tolist() == [0, 1, 0]


def test_corridor_centroids_every_threshold_plus_one_steps():
    env = E.GridWorld(E.GridSpec(layout=("#########", "#.......#", "#########"), start=(1, 1)), goal=None)
    g = E.grid_state_graph(env)
    part = centroid_partition(ExactMetric(g), g.observations, threshold=2)
    assert g.nearest_index(part.centroids).tolist() == [0, 3, 6]
    labels = part.assign(g.observations)
    assert labels.tolist() == [0, 0, 1, 1, 1, 2, 2]
    props = partition_properties(g, labels)
    assert props["n_regions"] == 3 and props["max_submdp_size"] == 5  # {2, 3, 4} + exits {1, 5}
    assert props["n_exit_states"] == 4 and props["all_strongly_connected"]  # E = {1, 2, 4, 5}
    assert props["n_equivalence_classes"] == 2  # the two ends (2 + 1 exit) vs the middle (3 + 2 exits)


def _brute_force(g, labels):
    src, dst = g.adjacency.nonzero()
    exits = {i: set() for i in set(labels.tolist())}
    for s, e in zip(src.tolist(), dst.tolist()):
        if labels[s] != labels[e]:
            exits[labels[s]].add(e)
    m = max(int((labels == i).sum()) + len(x) for i, x in exits.items())
    return m, set().union(*exits.values())


def test_four_rooms_room_partition_properties_match_brute_force():
    env, g = world_graph("FourRooms-v0", goal=None)
    rooms = reference_regions(env, g)
    props = partition_properties(g, rooms, rooms, doorway_states(env, g))
    m, exits = _brute_force(g, rooms)
    assert props["n_regions"] == 4 and props["max_submdp_size"] == m
    assert props["n_exit_states"] == len(exits) == 8  # both sides of each of the 4 doorways
    assert props["all_strongly_connected"] and props["ari"] == pytest.approx(1.0) and props["nmi"] == pytest.approx(1.0)
    assert props["matched_error"] == 0.0 and props["n_doorway_states"] == 4


def test_disconnected_region_is_not_strongly_connected():
    env, g = world_graph("FourRooms-v0", goal=None)
    rooms = reference_regions(env, g).copy()
    rooms[rooms == 3] = 0  # opposite rooms merged: two pieces with no path inside the region
    props = partition_properties(g, rooms)
    assert props["n_regions"] == 3 and not props["all_strongly_connected"] and props["n_strongly_connected"] == 2


def test_keydoor0_has_key_partition_exits_and_directed_connectivity():
    env, g = world_graph("KeyDoor0-v0")
    ref = reference_regions(env, g)
    props = partition_properties(g, ref, ref)
    assert props["n_regions"] == 2 and props["n_states"] == 199
    # the only transition between regions is picking up the key: E = {(5, 5, has_key)}
    assert props["n_exit_states"] == 1 and props["max_submdp_size"] == 100
    assert props["all_strongly_connected"] and props["ari"] == pytest.approx(1.0)


def test_two_identical_rooms_are_equivalent_subMDPs():
    env = E.GridWorld(E.GridSpec(layout=("########", "#......#", "#......#", "########"), start=(1, 1)), goal=None)
    g = E.grid_state_graph(env)
    left = (g.states[:, 0] <= 3).astype(np.int64)
    props = partition_properties(g, left)
    assert props["n_regions"] == 2 and props["n_equivalence_classes"] == 1  # mirror images
    assert props["n_exit_states"] == 4 and props["max_submdp_size"] == 8  # 6 internal + 2 exits each
    stripes = (g.states[:, 0] % 2).astype(np.int64)  # alternate columns: no move stays inside a region
    props = partition_properties(g, stripes)
    assert props["n_exit_states"] == 12 and not props["all_strongly_connected"]


def test_matched_error_counts_misassigned_states():
    ref = np.array([0, 0, 0, 1, 1, 1, 2, 2])
    lab = np.array([5, 5, 7, 7, 7, 7, 9, 9])  # one state of room 0 in region 7
    assert matched_error(ref, lab) == pytest.approx(1 / 8)
    assert matched_error(ref, ref + 3) == 0.0


def test_eval_partition_from_learned_embedding_cli(capsys):
    from madrep.cli import main

    emb, data = str(four_rooms_embedding()), str(four_rooms_dataset())
    rep = tmpdir() / "part.json"
    plots = tmpdir() / "part-plots"
    png = plots / "regions.png"
    rc = main(["eval", "partition", "--embedding", emb, "--dataset", data, "--distance-threshold", "4", "--env", "madrep/FourRooms-v0",
               "--env-kwargs", json.dumps({"goal": None}), "--report", str(rep), "--plots", str(plots)])
    out = capsys.readouterr().out
    assert rc == 0 and "max_submdp_size" in out
    r = json.loads(rep.read_text())
    assert r["kind"] == "CentroidPartition" and 4 <= r["n_regions"] <= 30
    assert r["n_regions"] == r["n_regions_model"] and r["max_submdp_size"] <= 40
    assert r["dataset_regions_used"] == r["n_regions"] and png.stat().st_size > 1000
    # the learned partition agrees with the exact-MAD one built on the same states
    env, g = world_graph("FourRooms-v0", goal=None)
    exact = centroid_partition(ExactMetric(g), g.observations, 4)
    assert abs(exact.n_regions - r["n_regions"]) <= 4


def test_eval_partition_bad_input(capsys):
    emb, data = str(four_rooms_embedding()), str(four_rooms_dataset())
    one_line_error(capsys, ["eval", "partition", "--env", "madrep/FourRooms-v0"])
    one_line_error(capsys, ["eval", "partition", "--embedding", emb, "--dataset", data])
    one_line_error(capsys, ["eval", "partition", "--embedding", emb, "--dataset", data, "--distance-threshold", "-1"])
    # embedding trained on (x, y) observations, dataset with (x, y, has_key)
    from madrep.collect.grid_walks import grid_random_walks
    from madrep.data import write_dataset

    kd = write_dataset(grid_random_walks(E.make("KeyDoor0-v0").unwrapped, 5, seed=0), tmpdir() / "kd.hdf5", format="hdf5")
    line = one_line_error(capsys, ["eval", "partition", "--embedding", emb, "--dataset", str(kd), "--distance-threshold", "3"])
    assert "shape" in line
    line = one_line_error(capsys, ["eval", "partition", "--embedding", emb, "--dataset", data, "--distance-threshold", "3", "--env", "madrep/KeyDoor0-v0"])
    assert "shape" in line


def test_centroid_partition_assign_is_eq_7_13():
    env, g = world_graph("FourRooms-v0", goal=None)
    metric = ExactMetric(g)
    part = CentroidPartition(metric, g.observations[[0, 50, 103]], 3.0)
    d = g.distances[[0, 50, 103]]
    assert (part.assign(g.observations) == np.argmin(d, axis=0)).all()


@pytest.mark.parametrize("argv", [["train-compression"], ["eval", "partition"], ["eval", "bottleneck"], ["eval", "compression-curve"]])
def test_help_explains_every_option(capsys, argv):
    from madrep.cli import main

    assert main([*argv, "--help"]) == 0
    out = capsys.readouterr().out
    assert "default" in out.lower()
    # --seed only where the command draws random numbers (eval partition draws none)
    assert ("--seed" in out) == (argv != ["eval", "partition"])
