"""Training examples of one stage, and the augmentations that respect the task."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from edf_ros.geometry import PointCloud, voxel_downsample

__all__ = ["StageExample", "augment_cloud"]


@dataclass(frozen=True)
class StageExample:
    """One demonstrated stage.

    Attributes:
        scene: scene cloud in the planning frame (metres).
        pose: (4, 4) demonstrated gripper pose ``T_scene_gripper``.
        grasp: grasp cloud in the gripper frame (place stage), or None (pick).
    """

    scene: PointCloud
    pose: np.ndarray
    grasp: PointCloud | None = None


def augment_cloud(
    cloud: PointCloud,
    voxel_size_m: float,
    rng: np.random.Generator,
    point_jitter_voxels: float,
    colour_jitter: float,
    voxel_resampling: bool,
) -> PointCloud:
    """Voxel-downsample with a randomly shifted grid, then jitter points and colours.

    Every augmentation is a local perturbation of the observation, none a
    global rigid motion: the model is equivariant, so those are free.
    """
    xyz = cloud.xyz
    offset = rng.uniform(0, voxel_size_m, 3) if voxel_resampling else np.zeros(3)
    if voxel_size_m > 0:
        xyz, rgb = voxel_downsample(xyz + offset, cloud.rgb, voxel_size_m)
        xyz = xyz - offset
    else:
        rgb = cloud.rgb
    xyz = xyz + rng.normal(0, point_jitter_voxels * voxel_size_m, xyz.shape)
    rgb = np.clip(rgb + rng.normal(0, colour_jitter, rgb.shape), 0, 1)
    return PointCloud(xyz, rgb, cloud.frame_id)
