"""Stage 1, the offline data: the D4RL-style container, regenerated datasets, loaders for real D4RL /
Minari files, behaviour policies, D4RL score normalisation, and the one observation normaliser.

    from cgm_lite.data import load_dataset
    ds = load_dataset("hopper-medium-replay")
"""
from cgm_lite.data.regenerated import NAMES, load_dataset

__all__ = ["NAMES", "load_dataset"]
