"""Training EDF stage models from demonstrations (contrastive default, paper's MCMC option)."""

from edf_ros.training.config import NegativeConfig, Restarts, TrainConfig
from edf_ros.training.data import StageExample, augment_cloud
from edf_ros.training.selection import demo_fit_cm, train_best_of
from edf_ros.training.trainer import (
    deterministic_algorithms,
    far_negatives,
    near_negatives,
    plot_curve,
    train_stage,
)

__all__ = [
    "NegativeConfig",
    "Restarts",
    "StageExample",
    "TrainConfig",
    "augment_cloud",
    "demo_fit_cm",
    "deterministic_algorithms",
    "far_negatives",
    "near_negatives",
    "plot_curve",
    "train_best_of",
    "train_stage",
]
