"""Experiments that train and evaluate in one go (they sit above train/ and eval/): Fig. 6.3."""

# defaults of the Fig. 6.3 compression curve (madrep.experiments.compression_curve), here so that the CLI
# can show them without importing torch
EPISODE_STEPS = 100  # length of every random trajectory of the replay memory (§6.2.1)
SIZES = (50, 100, 200, 500, 1000)  # replay-memory sizes, in trajectories
SEEDS = 3
