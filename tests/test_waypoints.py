"""Plan-Dist's waypoint graph (madrep.algorithms.waypoints): short learned edges route around a wall that the
long learned distance cuts straight through."""
from __future__ import annotations

import numpy as np
import pytest
import torch

from madrep.algorithms.waypoints import WaypointGraph, farthest_points
from madrep.errors import BadInput


class Euclid:
    """A stand-in embedding: phi = identity, d = Euclidean distance (it ignores walls, as a bad long-range MAD does)."""

    obs_shape = (2,)

    def embed_t(self, obs):
        return torch.as_tensor(np.asarray(obs, np.float32))

    def distance_t(self, zs, zg):
        return (zs - zg).norm(dim=-1)


def u_corridor(step: float = 0.5) -> np.ndarray:
    """Points along a U: up the left arm x = 0, across y = 10, down the right arm x = 4 (a wall between the arms)."""
    left = [(0.0, y) for y in np.arange(0, 10, step)]
    top = [(x, 10.0) for x in np.arange(0, 4 + 1e-9, step)]
    right = [(4.0, y) for y in np.arange(10 - step, -1e-9, -step)]
    return np.array(left + top + right, np.float32)


def test_farthest_points_spread_over_a_line():
    z = torch.linspace(0, 1, 101)[:, None]
    idx = farthest_points(z, 3, seed=0)
    assert {0.0, 1.0} <= set(z[idx, 0].tolist())  # from any first point, the two ends come next
    idx = farthest_points(z, 11, seed=1)
    cover = (z[:, 0, None] - z[idx, 0][None]).abs().min(1).values.max()
    assert len(set(idx.tolist())) == 11 and cover <= 0.1 + 1e-6  # within 2x the best covering radius (0.05)


def test_graph_distance_follows_the_corridor_not_the_shortcut():
    pts = u_corridor()
    g = WaypointGraph(Euclid(), torch.as_tensor(pts), radius=1.0)  # the arms are 4 apart: no edge across the wall
    start, goal = torch.tensor([[0.0, 0.0]]), torch.tensor([[4.0, 0.0]])
    D, nxt, _ = g.to_goal(goal[0])
    # the left arm's foot is 10 + 4 + 10 = 24 along the U from the goal (less 2 (1 - 1/sqrt 2) where an edge of
    # length sqrt(0.5) cuts each corner); the straight line says 4
    assert D[0] == pytest.approx(24.0 - 2 * (1 - 0.5 ** 0.5), abs=1e-4)
    assert (nxt[:20] != -1).all() and nxt[-1] == -1  # every left-arm landmark has a next hop; the last one's is g
    sub, w = g.subgoal_index(start, goal)
    # the subgoal is up the left arm, the farthest landmark within r = 1 on the path: (0, 1), not toward the goal
    assert w[0] >= 0 and sub[0].tolist() == pytest.approx([0.0, 1.0])
    # near the goal (d <= r) the planner aims at the goal itself
    sub2, w2 = g.subgoal_index(torch.tensor([[4.0, 0.6]]), goal)
    assert w2[0] == -1 and sub2[0].tolist() == [4.0, 0.0]


def test_no_landmark_in_reach_aims_at_the_goal_and_bad_k_is_refused():
    g = WaypointGraph(Euclid(), torch.as_tensor(u_corridor()), radius=1.0)
    sub, w = g.subgoal_index(torch.tensor([[20.0, 20.0]]), torch.tensor([[4.0, 0.0]]))
    assert w[0] == -1 and sub[0].tolist() == [4.0, 0.0]
    with pytest.raises(BadInput, match="--waypoints 1"):
        WaypointGraph.from_observations(Euclid(), u_corridor(), 1, 1.0)


def test_landmarks_from_observations_keep_their_points():
    obs = u_corridor(0.1)
    g = WaypointGraph.from_observations(Euclid(), obs, 40, 1.5, seed=3)
    assert g.points.shape == (40, 2) and torch.allclose(g.landmarks, torch.as_tensor(g.points))
    # farthest-point landmarks along the 24-long U: neighbours within ~24/40, so the graph is connected
    D, _, _ = g.to_goal(torch.tensor([4.0, 0.0]))
    assert np.isfinite(D).all()
