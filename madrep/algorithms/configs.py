"""The planner's config (torch-free, so that ``madrep --help`` stays fast)."""
from __future__ import annotations

from dataclasses import dataclass

from madrep.config import option


@dataclass
class PlanDistConfig:
    """Plan-Dist (Algorithm 8.1). For sampled sequences a_{0:H-1} ~ U(A^H), n = 1..N:

        z_0 = phi_theta(s),  z_{t+1} = rho_zeta(z_t, a_t),  r(a_{0:H-1}) = -sum_{t=0}^{H} d(z_t, z_goal)
        act a*_0 of argmax_n r,  replan at every step.

    Box actions are searched by ``search``: ``bins`` draws a_t i.i.d. from the K^d grid of bin
    centres (the thesis' set-up; rollouts that share a prefix share its latents); ``shooting`` draws
    a_t i.i.d. uniform in the box; ``cem`` (cross-entropy method) draws N sequences from a Gaussian per
    step (mean 0, std half the box at first, clipped to the box), keeps the ``elites`` best and refits
    mean and std to them, ``cem_iters`` times, and acts on the first action of the best sequence seen.

    With ``waypoints`` K > 0 the planner aims at a subgoal instead of z_goal: the next landmark on the
    shortest path through a graph of K dataset landmarks whose edges are learned distances <= r
    (``waypoint_radius``), or g itself once d(s, g) <= r (``madrep.algorithms.waypoints``).
    """

    n_sequences: int = option(1024, "N, sampled action sequences per step.", minimum=1)
    horizon: int = option(10, "H, length of each sequence.", minimum=1)
    bins: int = option(5, "Box actions, --search bins: K bins per dimension.", flag="--action-bins", old=("--bins",), minimum=2)
    search: str = option("bins", "Box actions: bins (i.i.d. over K^d bin centres, prefix-shared rollouts) | shooting "
                         "(i.i.d. uniform in the box) | cem (cross-entropy method, --cem-iters refits to the --elites best).",
                         choices=("bins", "shooting", "cem"))
    cem_iters: int = option(3, "--search cem: iterations (each scores N sequences).", minimum=1)
    elites: int = option(32, "--search cem: sequences kept to refit the sampling distribution.", minimum=2)
    waypoints: int = option(0, "K landmarks of a waypoint graph (0: off, plan straight at the goal). The planner aims at the "
                            "next landmark on the graph's shortest path to the goal, whose edges are learned distances <= "
                            "--waypoint-radius: this escapes dead ends where the long learned distance dips.", minimum=0)
    waypoint_radius: float = option(15.0, "--waypoints: r, the longest learned distance trusted as one edge (and the distance at "
                                    "which the planner aims at the goal itself).", minimum=1e-6)
    waypoint_data: str = option("", "--waypoints: dataset the landmarks are drawn from (default: the embedding run's own dataset); not empty, and of the same env_id as that one where both record it.")
