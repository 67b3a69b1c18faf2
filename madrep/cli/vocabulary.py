"""The command line's vocabulary: one flag per idea, one idea per flag, across every command.

``VOCABULARY`` lists each visible option once: (idea, flag, meaning). ``DEPRECATED`` lists the
spellings that still work for a release, each with the commands that take it: they are hidden from
--help, act as their new spelling and print one line, ``madrep: warning: OLD is deprecated, use NEW``
(declared with ``madrep.config.option(old=..., words=..., old_depth=...)`` and
``madrep.cli._options.deprecated_flags``). ``tests/test_vocabulary.py`` holds every command against
both tables. This module registers no command.
"""
from __future__ import annotations

# (idea, flag, meaning in every command that takes it)
VOCABULARY: tuple[tuple[str, str, str], ...] = (
    # what to read and write
    ("dataset", "--dataset", "a trajectory dataset (Minari id or directory, HDF5 file, OGBench .npz)"),
    ("dataset format", "--format", "minari | hdf5 | npz, by default from the destination's suffix"),
    ("dataset id", "--dataset-id", "the Minari dataset id to record"),
    ("env", "--env", "an environment id (see `madrep envs`)"),
    ("env keyword arguments", "--env-kwargs", "a JSON object of keyword arguments for --env"),
    ("exact-MAD env while training", "--eval-env", "the world whose exact MAD is logged during training"),
    ("its keyword arguments", "--eval-env-kwargs", "a JSON object of keyword arguments for --eval-env"),
    ("embedding run", "--embedding", "a train-embedding run directory"),
    ("dynamics run", "--dynamics", "a train-dynamics run directory"),
    ("GCSL run", "--gcsl", "a train-gcsl run directory"),
    ("GCSL-TVP run", "--gcsl-tvp", "a train-gcsl --tvp run directory"),
    ("shaping report", "--shaping", "the JSON of `eval shaping --report`"),
    ("output", "--out", "where the command writes (a run directory, a dataset)"),
    ("replace", "--overwrite", "replace what is at the destination"),
    ("continue", "--resume", "continue an unfinished run from its checkpoint"),
    ("report", "--report", "also write the figures as flat JSON"),
    ("plots", "--plots", "a directory for PNG plots"),
    ("quiet", "--quiet", "no progress bar"),
    ("grid worlds only", "--discrete", "list only worlds with an exact state graph"),
    # how long, how much, how reproducible
    ("seed", "--seed", "the (first) seed; same seed, same result on CPU"),
    ("number of seeds", "--seeds", "how many seeds, SEED .. SEED + seeds - 1 (a count, not a list)"),
    ("steps", "--steps", "how long: gradient steps of a trainer, environment steps of an agent run"),
    ("episodes", "--episodes", "how many episodes to record or evaluate"),
    ("episode length", "--max-steps", "the episode length limit"),
    ("warm-up", "--warmup-episodes", "episodes an online agent learns before recording"),
    ("vector envs", "--n-envs", "env copies stepped together"),
    ("threads", "--threads", "torch CPU threads"),
    ("device", "--device", "auto | cpu | cuda | cuda:N"),
    ("mixed precision", "--amp", "bfloat16 autocast on CUDA"),
    ("metric rows", "--eval-every", "steps between metric rows"),
    ("checkpoints", "--checkpoint-every", "steps between resumable checkpoints"),
    ("holdout", "--holdout", "the fraction of episodes held out for validation"),
    # networks and optimisation
    ("batch size", "--batch-size", "samples (pairs, transitions) per gradient step"),
    ("hidden layers", "--hidden", "comma-separated hidden-layer widths, e.g. 256,256,256"),
    ("activation", "--activation", "the hidden activation"),
    ("input features", "--input-bins", "radial-basis bins per input coordinate: auto | none | N"),
    ("batch norm", "--batchnorm", "BatchNorm1d on the last hidden layer"),
    ("encoder", "--encoder", "mlp | cnn | auto"),
    ("learning rate", "--lr", "the optimiser's learning rate (auto: the method's own where it has one)"),
    ("weight decay", "--weight-decay", "AdamW weight decay"),
    ("discount", "--gamma", "the discount factor gamma"),
    ("target rate", "--tau", "the target network's update rate"),
    ("replay size", "--buffer-size", "replay capacity in transitions"),
    ("learning starts", "--learning-starts", "env steps before the first update"),
    ("epsilon schedule", "--eps-decay-steps", "steps over which epsilon decays linearly (not a per-step factor)"),
    ("prioritized replay", "--per", "prioritized experience replay"),
    ("exploration noise", "--noise", "gaussian | ou"),
    ("noise scale", "--noise-sigma", "noise scale as a fraction of the action half-range"),
    ("collecting policy", "--policy", "random | ddqn | ddpg | navigate | random-start | ogbench"),
    ("agent options", "--agent-config", "a JSON object of other agent config fields"),
    # MAD embeddings
    ("objective", "--objective", "the training objective (auto picks one from the data)"),
    ("distance head", "--head", "the quasimetric or norm on the embedding (auto: the objective's own)"),
    ("embedding size", "--dim", "the embedding dimension"),
    ("head groups", "--head-groups", "max-mean groups / IQE components (auto: the objective's own)"),
    ("head alpha", "--head-alpha", "alpha of the max-mean reduction"),
    ("stitch voxel", "--stitch-voxel", "stitch: voxel size of the graph's nodes"),
    ("stitch radius", "--stitch-radius", "stitch: reach of a move's end"),
    ("stitch cost", "--stitch-cost", "stitch: edge cost"),
    ("stitch local pairs", "--stitch-local", "stitch: fraction of pairs along a trajectory"),
    ("stitch nodes", "--stitch-max-nodes", "stitch: most graph nodes"),
    ("min-time box", "--min-time-box", "min-time: half-width of a goal's box"),
    ("min-time sources", "--min-time-sources", "min-time: sources and goals searched"),
    ("min-time spread", "--min-time-spread", "min-time: fraction drawn by farthest-point sampling"),
    ("min-time support", "--min-time-support", "min-time: reach of the search around observations"),
    # evaluation
    ("pairs", "--pairs", "how many sampled state pairs"),
    ("where to compare", "--at", "centres | dataset | auto"),
    ("grid sources", "--grid-sources", "--at dataset: source observations"),
    ("grid goals", "--grid-goals", "--at dataset: goal observations"),
    ("reference rows", "--reference", "none | graph"),
    ("goal tasks", "--tasks", "OGBench evaluation tasks, comma-separated"),
    ("running mean", "--window", "episodes in a running mean"),
    ("return threshold", "--return-threshold", "a fraction of the largest return (not a distance)"),
    ("shaping scale", "--scale", "multiplier of the shaping reward F"),
    ("foreign embedding", "--force", "use an embedding trained on another env"),
    # planning (Plan-Dist) and goal-conditioned policies
    ("sequences", "--n-sequences", "N, sampled action sequences per step"),
    ("horizon", "--horizon", "H, steps looked ahead (a plan's length, GCSL's largest relabelling offset)"),
    ("action bins", "--action-bins", "K bins per action dimension (not input features)"),
    ("action search", "--search", "bins | shooting | cem"),
    ("CEM iterations", "--cem-iters", "cross-entropy method iterations"),
    ("CEM elites", "--elites", "sequences kept to refit"),
    ("waypoints", "--waypoints", "K landmarks of a waypoint graph (0: off)"),
    ("waypoint radius", "--waypoint-radius", "the longest learned distance trusted as one edge"),
    ("waypoint data", "--waypoint-data", "the dataset the landmarks come from"),
    ("TVP", "--tvp", "GCSL-TVP: condition on the remaining horizon"),
    ("continuous loss", "--continuous-loss", "mse | gaussian"),
    # partitions and bottlenecks
    ("regions", "--regions", "|Z|, the number of regions"),
    ("restarts", "--restarts", "independent trainings, the lowest loss kept"),
    ("entropy weight", "--w-h", "w_H of loss 6.1"),
    ("state entropy weight", "--w-d", "w_D of loss 6.1"),
    ("distance threshold", "--distance-threshold", "d_t, a learned distance (not a return fraction)"),
    ("memory sizes", "--sizes", "replay-memory sizes in trajectories, comma-separated"),
    ("top states", "--top-k", "how many top states to list"),
    ("ranking", "--ranking", "closeness | betweenness"),
    ("symmetrize", "--symmetrize", "min | none"),
    ("most states", "--max-states", "at most this many dataset states"),
)

# (old spelling, new spelling, commands that take it): hidden, working, one warning line each
DEPRECATED: tuple[tuple[str, str, tuple[str, ...]], ...] = (
    ("--batch 64", "--batch-size 64", ("train-embedding", "train-compression", "eval compression-curve")),
    ("--hidden 32 --layers 3", "--hidden 32,32,32", ("train-embedding", "train-dynamics", "train-compression")),
    ("--layers 3", "--hidden {w},{w},{w}", ("train-embedding", "train-dynamics", "train-compression")),
    ("--hidden 32", "--hidden 32,32", ("train-embedding", "train-dynamics", "train-compression")),
    ("--bins 8", "--input-bins 8", ("train-embedding", "train-compression")),
    ("--bins -1", "--input-bins auto", ("train-embedding", "train-compression")),
    ("--input-bins -1", "--input-bins auto", ("train-embedding", "train-compression")),
    ("--input-bins 0", "--input-bins none", ("train-embedding", "train-compression")),
    ("--bins 3", "--action-bins 3", ("eval plan-dist", "eval compare")),
    ("--threshold 2.5", "--distance-threshold 2.5", ("train-partition", "eval partition")),
    ("-t 2.5", "--distance-threshold 2.5", ("train-partition", "eval partition")),
    ("--threshold 0.5", "--return-threshold 0.5", ("eval agents",)),
    ("--lr 0", "--lr auto", ("train-embedding",)),
    ("--head ''", "--head auto", ("train-embedding",)),
    ("--head-groups 0", "--head-groups auto", ("train-embedding",)),
    ("--episode-steps 50", "--max-steps 50", ("eval compression-curve",)),
)

# Flags that look alike but name different ideas (a test fails on any other look-alike pair).
DISTINCT: tuple[tuple[str, str], ...] = (
    ("--seed", "--seeds"),  # the first seed against how many seeds
    ("--env", "--eval-env"),  # the command's world against the world logged while training
    ("--env-kwargs", "--eval-env-kwargs"),
)


def flags() -> set[str]:
    """Every flag of the vocabulary."""
    return {flag for _, flag, _ in VOCABULARY}
