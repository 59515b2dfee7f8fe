"""SE(3) sampling of poses from an energy: MH, Langevin, refinement, mode merging."""

from edf_ros.sampling.config import SamplerConfig
from edf_ros.sampling.sampler import (
    EnergyFn,
    SampleResult,
    body_gradients,
    merge_poses,
    pose_box,
    quaternion_rate_matrix,
    sample_poses,
)

__all__ = [
    "EnergyFn",
    "SampleResult",
    "SamplerConfig",
    "body_gradients",
    "merge_poses",
    "pose_box",
    "quaternion_rate_matrix",
    "sample_poses",
]
