"""Options of ``madrep eval mad`` (:func:`madrep.eval.mad.evaluate_mad`), shared by its discrete and continuous
protocols (:mod:`madrep.eval.mad_continuous`)."""
from __future__ import annotations

from dataclasses import dataclass

from madrep.config import device_option, force_option, option


@dataclass
class MadEvalConfig:
    """Options of ``evaluate_mad``: the held-out pairs for the upper bound, and the continuous protocols."""

    pairs: int = option(20000, "Held-out trajectory pairs checked against the upper bound d_MAD <= d_TD.", minimum=1)
    seed: int = option(12345, "Seed of the held-out rollout and of the pair sample.")
    at: str = option("auto", "Continuous worlds: where to compare. centres: every ordered pair of free-cell centres "
                     "(Steccanella et al. 2025; point mazes and the one-way world); dataset: a grid of --grid-sources x "
                     "--grid-goals observations of --dataset (MountainCar's only protocol). auto: centres where the world has cells.",
                     choices=("auto", "centres", "dataset"))
    grid_sources: int = option(400, "--at dataset: source observations of the grid (drawn with --seed).", minimum=2)
    grid_goals: int = option(400, "--at dataset: goal observations of the grid (with 50, a MountainCar Pearson over 400 x 50 "
                             "pairs varies by a standard deviation of 0.01-0.02 between draws).", minimum=2)
    reference: str = option("none", "Continuous worlds: graph adds reference_* rows, the shortest paths of the stitching "
                            "graph of --dataset (the training data; the run's stitch options) read directly, no network. "
                            "Euclidean_* rows (the floor: Euclidean distance in steps of --dataset) are always shown.",
                            choices=("none", "graph"))
    device: str = device_option()
    force: bool = force_option()
    holdout_episodes: int = option(100, "Episodes of the fresh random-walk rollout when no --dataset is given.", cli=False, minimum=1)
