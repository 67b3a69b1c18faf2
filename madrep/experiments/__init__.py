"""Experiments that train and evaluate in one go (they sit above train/ and eval/): Fig. 6.3."""
