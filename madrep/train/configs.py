"""The trainers' configs: one dataclass per trainer (``train_embedding``, ``train_dynamics``,
``train_gcsl``, ``train_compression``), each field's default and help written once with
:func:`madrep.config.option`. The command line generates its options from them.

This module imports no torch (``madrep --help`` stays fast); the trainers import their config from here.
"""
from __future__ import annotations

from dataclasses import dataclass
from madrep.config import amp_option, as_widths, check_config, device_option, option, seed_option, threads_option, world_size_option
from madrep.stitch_defaults import (GRAPH_MAX_ENTRIES, STITCH_COST, STITCH_DIRECTIONAL, STITCH_MAX_NODES, STITCH_NODES,
                                    STITCH_RADIUS, STITCH_UNIT_NEIGHBOURS, STITCH_VOXEL)
from madrep.stopping import checkpoint_option

# --encoder: the image networks are madrep.models.encoders.FRAME_ENCODERS (a registry: a new network is one class there);
# auto picks per command (madrep.train._common.resolve_encoder): pca (train-embedding), cnn-thesis (train-compression,
# Table 6.1), cnn-s4 (train-gcsl) for frames, mlp for vectors
FRAMES_AUTO = {"embedding": "pca", "compression": "cnn-thesis", "gcsl": "cnn-s4"}
FRAME_HELP = ("cnn (three 3x3 convolutions, strides 2, 2, 1) | cnn-s4 (the cnn with a 4x4 stride-4 stem, the fastest on a CPU) | "
              "cnn-thesis (Table 6.1: 1x1, 5x5, 3x3 convolutions of stride 1, BatchNorm, SELU) | drq (DrQ's encoder) | "
              "impala (IMPALA's residual encoder)")


def _frame_encoders() -> tuple[str, ...]:
    from madrep.models.encoders import FRAME_ENCODERS

    return tuple(FRAME_ENCODERS)


def _augments() -> tuple[str, ...]:
    from madrep.models.encoders import AUGMENTS

    return tuple(AUGMENTS)


AUGMENT_HELP = ("Frames: none | shift (DrQ's random shift: each frame of a batch moved by up to 4 pixels, edge pixels "
                "repeated, while training only). Vectors: none.")


def _objective_names() -> list[str]:
    from madrep.train.objectives import objective_names

    return objective_names()


def _heads() -> tuple[str, ...]:
    from madrep.models.heads import HEADS

    return HEADS


def _activations() -> tuple[str, ...]:
    from madrep.models.dynamics import ACTIVATIONS

    return tuple(ACTIVATIONS)


def _continuous_losses() -> tuple[str, ...]:
    from madrep.models.policy import CONTINUOUS_LOSSES

    return CONTINUOUS_LOSSES


@dataclass
class EmbeddingConfig:
    """Options of ``train_embedding``; the objectives and their losses are in ``objectives.py``.

    Defaults chosen by measurement (the grid-world table is docs/results/embeddings.md): on random-walk
    datasets of EmptyGridWorld, NineRooms0, CorridorMaze, CliffWalking, OneWayMaze and
    KeyDoorGridWorld the default reaches Pearson >= 0.996 and ratio CV <= 0.066 in 3000 steps,
    with and without jitter 0.3; td-regression gets Pearson 0.07-0.999 (CorridorMaze 0.07), the l1
    head 0.70-0.76 on the asymmetric worlds; the max-mean head with alpha 0.75 and one group fit
    best (NineRooms0 ratio CV 0.056 vs 0.064 for l1 and 0.098 for alpha 0.5 with 8 groups).
    """

    objective: str = option("auto", "auto: 'graph' when observations repeat (or noisy ones form separable groups) and cover "
                            "enough of the (state, action) pairs (EmbeddingConfig.graph_min_coverage), else 'td-regression' with raw inputs. "
                            "On continuous states that a stitching graph links (any number of coordinates, or frames), 'stitch'; on the full state of smooth dynamics "
                            "with discrete actions (<= 3 coordinates, e.g. MountainCar), 'min-time'. "
                            "graph: regression to shortest paths over the dataset's observed transitions; stitch: the same "
                            "over a directed graph that links trajectories of continuous states; min-time: the same over searches of a step model "
                            "learned from the data; qrl: quasimetric RL "
                            "(Lagrangian); td-regression (alias thesis-ch8): eqs. 8.2, 8.3 + PER; td-discounted (alias "
                            "thesis-ch7): eqs. 7.9, 7.10; thesis-ch7-wide: td-discounted with the asymmetric Wide Norm "
                            "(eqs. 7.11, 7.12).", choices=lambda: _objective_names())
    head: str = option("", "Distance head: maxmean (asymmetric max-mean quasimetric) | l1 | l2 (symmetric norms) | widenorm "
                       "(asymmetric Wide Norm) | widenorm-sym | iqe (interval quasimetric, Wang & Isola 2022; --head-groups components, "
                       "default 16 coordinates each) | iqe-mono (iqe through a learned increasing map: not a quasimetric; for box-tolerant "
                       "MADs such as MountainCar's). auto: the objective's own (maxmean; l1 for td-regression and "
                       "td-discounted; thesis-ch7-wide always uses widenorm).", words={"auto": ""}, choices=lambda: ("", *_heads()))
    dim: int = option(64, "Embedding dimension (thesis §8.2.2).", minimum=1)
    head_groups: int = option(0, "maxmean head: the embedding is split into this many max-mean groups, summed (auto: the "
                              "objective's own, 2 for graph, 1 otherwise); iqe / iqe-mono heads: their components (auto: dim / 16).",
                              words={"auto": 0}, minimum=1)
    head_alpha: float = option(0.75, "maxmean / Wide Norm / iqe / iqe-mono heads: alpha of the max-mean reduction.", minimum=0.0)
    encoder: str = option("auto", "phi's input layers: mlp (vectors) | pca (frames or wide inputs: fixed top principal "
                          "components of a sample of the observations, then the MLP; its input table is computed once, so it "
                          "trains at the speed of a vector) | " + FRAME_HELP + " | auto: pca for frames, else mlp.",
                          choices=lambda: ("auto", "mlp", "pca", *_frame_encoders()))
    augment: str = option("none", AUGMENT_HELP, choices=lambda: _augments())
    pca_dim: int = option(64, "pca encoder: principal components kept.", minimum=1)
    hidden: tuple[int, ...] = option((128, 128), "Widths of the MLP's hidden layers, comma-separated (images: the CNN's "
                                     "fully-connected width is the last).", old_depth="--layers", minimum=1)
    bins: int = option(-1, "Radial-basis input bins per coordinate (auto: 32 for <= 4-D observations, 8 up to 16-D, none "
                       "above, and none when auto picks td-regression; none: raw inputs only).", flag="--input-bins", old=("--bins",),
                       words={"auto": -1, "none": 0}, minimum=1)
    steps: int = option(0, "Gradient steps (auto: 3000; 6000 for stitch on landmark nodes, above 8 coordinates and for "
                        "frames, whose raw inputs fit slower, from 100000 transitions on; 8000 on datasets of at least 500000 transitions, where 3000 "
                        "left local minima in the learned distance that trap a planner).", words={"auto": 0}, minimum=1)
    batch: int = option(512, "Pairs per gradient step (thesis §8.2.2).", flag="--batch-size", old=("--batch",), minimum=1)
    lr: float = option(0.0, "AdamW learning rate, cosine-decayed to 5 % (auto: the objective's own, 3e-3 for graph / qrl, "
                       "5e-4 for the td objectives as in §8.2.2).", words={"auto": 0.0}, minimum=0.0)
    weight_decay: float = option(1e-4, "AdamW weight decay.", minimum=0.0)
    lr_decay: bool = option(True, "Cosine decay of the learning rate to 5 % over the run.", cli=False)
    gamma: float = option(0.95, "td-discounted: weight gamma^d_TD of eq. 7.9.", minimum=0.0)
    per_alpha: float = option(0.6, "td-regression: PER priority exponent (§8.2.2).", cli=False)
    per_beta: float = option(0.4, "td-regression: PER importance-weight exponent.", cli=False)
    graph_min_repeat: float = option(0.5, "auto / graph: fraction of observations that must repeat exactly to be graph nodes.", cli=False)
    graph_min_coverage: float = option(0.9, "auto: below this (state, action) coverage, td-regression with raw inputs.", cli=False)
    graph_max_entries: int = option(GRAPH_MAX_ENTRIES, "graph: most shortest-path distances kept (BFS from sampled sources beyond).", cli=False)
    graph_power: float = option(1.0, "graph: loss (d - t)^2 / t^power.", cli=False)
    qrl_eps: float = option(0.05, "qrl: tolerance eps of the one-step constraint.", cli=False)
    qrl_beta: float = option(0.1, "qrl: softplus sharpness beta.", cli=False)
    qrl_lagrange_lr: float = option(1e-2, "qrl: learning rate of the Lagrange multiplier.", cli=False)
    qrl_tie: float = option(0.0, "qrl: std of a local tie perturbation, in per-coordinate steps (0: off; 0.25 measured no gain).", cli=False)
    stitch_voxel: float = option(STITCH_VOXEL, "stitch: voxel size of the graph's nodes, in steps (per-coordinate RMS displacement of one transition).", minimum=0.0)
    stitch_radius: float = option(STITCH_RADIUS, "stitch: an observation within this fraction of a move's length of its start also reaches its end.", minimum=0.0)
    stitch_cost: str = option(STITCH_COST, "stitch: edge cost, length (the move's length in steps) or hops (1 per edge).", choices=("length", "hops"))
    stitch_local: float = option(0.5, "stitch: fraction of pairs taken along the source observation's own trajectory.", minimum=0.0)
    stitch_nodes: str = option(STITCH_NODES, "stitch: graph nodes, voxel (a grid in step units) | landmarks (observations drawn "
                               "uniformly, each observation joining its nearest) | auto: voxel up to 8 coordinates, landmarks above "
                               "(views of a state, frames).", choices=("auto", "voxel", "landmarks"))
    stitch_unit_neighbours: int = option(STITCH_UNIT_NEIGHBOURS, "stitch, landmark nodes: an edge's length is measured in a local unit, the square "
                                         "root of the fast step near it relative to the median, averaged over this many nearest nodes "
                                         "(a view stretches some regions more than others; 0: one unit for the whole graph).", minimum=0)
    stitch_directional: bool = option(STITCH_DIRECTIONAL, "stitch, landmark nodes: measure each edge in the fast step along its own direction "
                                      "(the steps near it that point its way) instead of one local unit per node: a view that stretches "
                                      "one direction more than another (PointMaze_Large's 29-D lift: 0.051 ratio CV against 0.080), but it also "
                                      "measures an actor that moves faster one way (OGBench's pointmaze navigate data: 0.144 against 0.116).",
                                      flag="--stitch-directional/--no-stitch-directional")
    stitch_max_nodes: int = option(STITCH_MAX_NODES, "stitch: most graph nodes: the voxel grows by 1.25x until there are no more (measured: 4000 beats 8000 and 400k on random-action point-maze data, ties on navigate data).", minimum=1)
    stitch_min_steps: int = option(5000, "auto: stitch only on datasets of at least this many transitions (FetchReachXYZ, 100 random episodes = 4508 steps: td-regression 0.977 vs stitch 0.684 against the gripper distance).", minimum=0, cli=False)
    stitch_max_drift: float = option(0.7, "auto: stitch only when the observation predicts less than this fraction of the one-step move (R^2; MountainCar 0.84-0.95, point mazes <= 0.5).", minimum=0.0, cli=False)
    stitch_min_core: float = option(0.5, "auto: stitch only when the graph's largest strongly connected component holds this fraction of the observations.", minimum=0.0, cli=False)
    min_time_box: float = option(1.0, "min-time: half-width of a goal's box, in steps (per-coordinate RMS displacement of one transition).", minimum=0.1)
    min_time_sources: int = option(1024, "min-time: source observations searched forward from, and as many goals searched backward from. Each uint16 target table keeps at most 16M entries: on large datasets the targets go to a random subset of 16M / sources observations.", minimum=1)
    min_time_spread: float = option(0.0, "min-time: fraction (0-1) of the sources and goals drawn by farthest-point sampling over the "
                                    "observations (in steps), the rest at random: covers the state space's sparse corners (MountainCar, 0.5: "
                                    "with --head iqe-mono --dim 256 --hidden 256,256 better on both datasets; with --head iqe random starts better, "
                                    "DDQN data worse).", minimum=0.0, maximum=1.0)
    min_time_power: float = option(0.5, "min-time: loss (d - t)^2 / t^power (0.5: long times weigh more than with the graph objective's 1; "
                                   "MountainCar DDQN data 0.941 against 0.903 with --head iqe --dim 256 --hidden 256,256).", minimum=0.0, cli=False)
    min_time_support: float = option(3.0, "min-time: the search expands only cells within this many steps of an observation.", minimum=0.0)
    min_time_refine: float = option(4.0, "min-time: cells of the search are the box half-width / this a side.", minimum=1.0, cli=False)
    min_time_max_cells: int = option(400_000, "min-time: most cells of the search grid (cells grow until there are no more).", minimum=1, cli=False)
    min_time_table: int = option(256, "min-time: the step model is tabulated on this many points a side (fewer above 2-D: at most 2^20 points).", minimum=2, cli=False)
    min_time_model_steps: int = option(3000, "min-time: gradient steps of the step model.", minimum=1, cli=False)
    min_time_max_dim: int = option(3, "auto: min-time only for observations of at most this many coordinates.", minimum=1, cli=False)
    eval_env: str | None = option(None, "Env id with exact MAD (e.g. madrep/NineRooms0-v0): log pearson, spearman, ratio_cv, "
                                  "mse to metrics.csv during training. Default: none.", cli=False)
    eval_env_kwargs: dict | None = option(None, "Keyword arguments of --eval-env.", cli=False)
    eval_every: int = option(250, "Steps between metric rows in metrics.csv.", minimum=1)
    checkpoint_every: float = checkpoint_option()
    seed: int = seed_option("Seed of initialisation and pair sampling; same seed, same weights.")
    threads: int = threads_option()
    device: str = device_option()
    amp: bool = amp_option()
    world_size: int = world_size_option()

    def validate(self) -> None:
        check_config(self)

    def __post_init__(self) -> None:
        self.hidden = as_widths(self.hidden)


@dataclass
class DynamicsConfig:
    """Latent transition model, phi_theta frozen (eqs. 8.4, 8.7). Loss over a batch B of (s, a, s'):

        L(B) = 1/|B| sum_{(s,a,s') in B} ||rho_zeta(phi_theta(s), a) - phi_theta(s')||^2        (eq. 8.7)

    AdamW, batch 512, lr 5e-4, 10k steps as in the thesis (§8.2.3).
    """

    embedding: str = option("", "MAD embedding run directory (train-embedding); phi stays frozen.", flag="--embedding")
    hidden: tuple[int, ...] = option((64, 64), "Widths of the residual MLP's hidden layers, comma-separated (64,64: Plan-Dist 1.8x "
                                     "faster than 128,128, same success on GridWorld40).", old_depth="--layers", minimum=1)
    activation: str = option("relu", "Hidden activation, relu or silu (relu: 4x cheaper per planning step on CPU).", choices=_activations)
    batch_size: int = option(512, "Transitions per step.", minimum=1)
    lr: float = option(5e-4, "AdamW learning rate.", minimum=0.0)
    weight_decay: float = option(1e-2, "AdamW decoupled weight decay.", minimum=0.0)
    steps: int = option(10_000, "Gradient steps (thesis §8.2.3).", minimum=1)
    holdout: float = option(0.1, "Fraction of episodes held out for the multi-step prediction errors.", minimum=0.0, below=1.0)
    eval_horizons: tuple[int, ...] = option((1, 5, 10), "Multi-step prediction errors reported.", cli=False)
    log_every: int = option(250, "Steps between metric rows.", cli=False, minimum=1)
    checkpoint_every: float = checkpoint_option()
    seed: int = seed_option()
    threads: int = threads_option()
    device: str = device_option()
    amp: bool = amp_option()
    world_size: int = world_size_option()

    def __post_init__(self) -> None:
        self.hidden = as_widths(self.hidden)


@dataclass
class GCSLConfig:
    """Offline GCSL (Ghosh et al. 2020) with hindsight relabelling of sub-trajectories (eq. 2.39):

        max_theta  E_{e, t, k} [ log pi_theta(a_t | s_t, g = s_{t+k} [, h = k]) ],   1 <= k <= min(H, T_e - t)

    with (e, t) uniform over the dataset's steps and k uniform, all inside episode e. Discrete actions:
    cross-entropy. Box actions: Gaussian NLL (``continuous_loss="gaussian"``) or its fixed-variance form,
    the squared error ||mu_theta(s, g[, h]) - a_t||^2 (``"mse"``). GCSL-TVP (``tvp``) also feeds h / H.

    With ``embedding`` (a MAD run, distance d), each sample's log-likelihood is weighted by its MAD
    advantage, goal-conditioned advantage-weighted regression (AWR, Peng et al. 2019) with V(s, g) = -d(s, g):

        w = min(exp(beta * A), w_max),   A = d(s_t, g) - d(s_{t+1}, g) - 1

    so that the steps that bring g one action closer count most and those that move away from it
    hardly count: the policy is extracted from the learned distance, not copied from the data.
    """

    horizon: int | None = option(None, "Largest relabelling offset k (and TVP horizon H). Default: the longest episode.", minimum=1)
    tvp: bool = option(False, "GCSL-TVP: condition on the remaining horizon h (default: plain GCSL).")
    hidden: tuple[int, ...] = option((256, 256), "Hidden layer widths, comma-separated.", minimum=1)
    encoder: str = option("auto", "The observation's and the goal's input layers: mlp (the standardised observation, flat) | "
                          + FRAME_HELP + " | auto: cnn-s4 for frames, else mlp.", choices=lambda: ("auto", "mlp", *_frame_encoders()))
    augment: str = option("none", AUGMENT_HELP, choices=lambda: _augments())
    batch_size: int = option(512, "Relabelled samples per step.", minimum=1)
    lr: float = option(5e-4, "AdamW learning rate.", minimum=0.0)
    weight_decay: float = option(0.0, "AdamW weight decay.", minimum=0.0)
    steps: int = option(10_000, "Gradient steps.", minimum=1)
    continuous_loss: str = option("mse", "Box actions: mse or gaussian (NLL with learned sigma).", choices=_continuous_losses)
    embedding: str = option("", "MAD embedding run directory: weight each sample by its MAD advantage exp(beta A), "
                            "A = d(s, g) - d(s', g) - 1 (goal-conditioned AWR). Default: none, plain GCSL.", flag="--embedding")
    advantage_beta: float = option(1.0, "beta of the MAD-advantage weights exp(beta A) (with --embedding).", minimum=0.0)
    advantage_max_weight: float = option(100.0, "Largest MAD-advantage weight (with --embedding).", minimum=1.0)
    holdout: float = option(0.1, "Fraction of episodes held out for the validation loss.", minimum=0.0, below=1.0)
    log_every: int = option(250, "Steps between metric rows.", cli=False, minimum=1)
    checkpoint_every: float = checkpoint_option()
    seed: int = seed_option()
    threads: int = threads_option()
    device: str = device_option()
    amp: bool = amp_option()
    world_size: int = world_size_option()


@dataclass
class CompressionConfig:
    """Hyper-parameters of the compression function (Table 6.1; defaults chosen on NineRooms0).

    Loss 6.1 over a batch D of m transitions chi = (s_t, s_{t+1}) drawn uniformly from the dataset:

        L(D)   = L_Z(D) + w_H * L_H(D) + w_D * L_D(D)
        L_Z(D) = -(1/m) sum_chi sum_z f(z|s_t) log f(z|s_{t+1})      cross-entropy of consecutive states
        L_H(D) = sum_z F(z|D) log F(z|D),   F(z|D) = (1/m) sum_chi f(z|s_t)   (-entropy of the mean)
        L_D(D) = -(1/m) sum_chi sum_z f(z|s_t) log f(z|s_t)          mean per-state entropy

    The thesis writes L_Z as a sum over D; we average it so that w_H and w_D do not change meaning
    with the batch size (a sum equals the mean with w_H, w_D divided by m). The thesis uses
    w_H, w_D = 0.2, 0.1 with batch 32 and 4000 iterations on the grid worlds (2, 0.1 on MountainCar).

    w_H trades equally likely regions against few region changes, and no single value serves
    every world (1000 random trajectories, measured, see benchmarks/partition_acceptance.sh):
    NineRooms0 (9 equal rooms) needs w_H ~ 2 (ARI 0.96; w_H = 0.2 or 0.5 uses only 5 regions),
    KeyDoor0 (has-key states are 22 % of the data) needs w_H <= 0.2 (ARI 1.0 with the has-key
    split; w_H >= 1 cuts the no-key room in two instead). The default is 2.0; pass
    ``--w-h 0.2`` for KeyDoor0. BatchNorm1d (Table 6.1) keeps f from collapsing to one region
    when w_H is small.

    Training sometimes settles in a local optimum (two rooms merged, one split: 1 of 3 seeds at
    200 and at 500 NineRooms0 trajectories, measured); ``restarts`` independent runs are compared
    by loss 6.1 over every transition of the memory, which ranks those optima last, and the lowest
    is kept (no labels involved).
    """

    n_regions: int = option(9, "Number of regions |Z| (9 for NineRooms0, 2 for KeyDoor0 as in §6.2.1).", flag=("--regions", "-k"), minimum=2)
    encoder: str = option("auto", "f_psi's input layers: mlp (vectors) | " + FRAME_HELP + " | auto: cnn-thesis for frames, else mlp.",
                          choices=lambda: ("auto", "mlp", *_frame_encoders()))
    augment: str = option("none", AUGMENT_HELP, choices=lambda: _augments())
    steps: int = option(3000, "Iterations per restart.", minimum=1)
    batch: int = option(32, "Transitions per iteration, m = |D|, drawn uniformly from the whole dataset (Table 6.1).",
                        flag="--batch-size", old=("--batch",), minimum=1)
    lr: float = option(1e-3, "AdamW learning rate.", minimum=1e-12)
    weight_decay: float = option(1e-2, "AdamW weight decay.", minimum=0.0)
    w_h: float = option(2.0, "Weight w_H of L_H = -entropy of the mean region distribution (2.0: equal-sized regions, NineRooms0; "
                        "use 0.2, the Table 6.1 value, where regions are unequal, e.g. KeyDoor0's has-key split).", minimum=0.0)
    w_d: float = option(0.1, "Weight w_D of L_D = mean per-state entropy (Table 6.1).", minimum=0.0)
    hidden: tuple[int, ...] = option((128, 128), "Widths of the MLP's hidden layers, comma-separated.", old_depth="--layers", minimum=1)
    bins: int = option(-1, "Radial-basis bins per input coordinate for the MLP (auto: by observation size; none: raw inputs).",
                       flag="--input-bins", old=("--bins",), words={"auto": -1, "none": 0}, minimum=1)
    batchnorm: bool = option(True, "BatchNorm1d on the MLP's last hidden layer (Table 6.1; the CNN always has it).", flag="--batchnorm/--no-batchnorm")
    restarts: int = option(3, "Independent trainings (seeds seed, seed + 1, ...); the one with the lowest loss 6.1 over the whole dataset is kept (escapes merged-room local optima).", minimum=1)
    seed: int = seed_option()
    threads: int = threads_option()
    device: str = device_option()
    log_every: int = option(100, "Iterations between metric rows.", cli=False, minimum=1)
    checkpoint_every: float = checkpoint_option()

    def __post_init__(self) -> None:
        self.hidden = as_widths(self.hidden)


@dataclass
class PartitionConfig:
    """MAD centroid partition (thesis §7.2, Algorithm 7.1; g(s, C) of eq. 7.13).

    The distinct observations of the dataset, in trajectory order, are scanned once: s becomes a
    centroid iff d_MAD(c, s) > d_t for every centroid c chosen before it, with d_MAD the learned
    distance of ``embedding``. g(s, C) = the first c in C with minimal d_MAD(c, s).
    """

    embedding: str = option("", "A finished train-embedding run whose learned d_MAD places the centroids (required).")
    threshold: float = option(4.0, "Distance threshold d_t of Algorithm 7.1: a state farther than d_t from every centroid becomes one.",
                              flag="--distance-threshold", old=("--threshold", "-t"), minimum=0.0)
    seed: int = seed_option("Seed (recorded; the scan is deterministic).")
    checkpoint_every: float = checkpoint_option()
