"""Training EDF stage models from demonstrations (contrastive default, paper's MCMC option)."""

from edf_ros.training.config import NegativeConfig, TrainConfig
from edf_ros.training.data import StageExample, augment_cloud
from edf_ros.training.trainer import far_negatives, near_negatives, plot_curve, train_stage

__all__ = [
    "NegativeConfig",
    "StageExample",
    "TrainConfig",
    "augment_cloud",
    "far_negatives",
    "near_negatives",
    "plot_curve",
    "train_stage",
]
