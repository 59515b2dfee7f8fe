"""Cloud preprocessing for the nodes: frame checks, static transforms, crop, downsample.

No ROS here: the perception node converts messages and calls :class:`CloudProcessor`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from edf_ros.geometry import PointCloud, quaternion_to_matrix

__all__ = ["CloudProcessor", "PerceptionConfig", "PerceptionError", "StaticTransform"]


class PerceptionError(ValueError):
    """A cloud was rejected; the message says why (for the node's warning)."""


@dataclass(frozen=True)
class StaticTransform:
    """A fixed transform applied to clouds that arrive in ``source_frame``."""

    source_frame: str = ""
    """Frame of incoming clouds this transform applies to ('' = none)."""
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Translation of ``source_frame`` in the target frame, metres."""
    rotation_xyzw: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    """Rotation of ``source_frame`` in the target frame, quaternion (x, y, z, w)."""

    def __post_init__(self) -> None:
        if len(self.translation) != 3 or len(self.rotation_xyzw) != 4:
            raise ValueError("translation needs 3 values and rotation_xyzw 4")
        if not np.linalg.norm(self.rotation_xyzw) > 1e-6:
            raise ValueError("rotation_xyzw must be a non-zero quaternion")

    def matrix(self) -> np.ndarray:
        transform = np.eye(4)
        q = torch.tensor(self.rotation_xyzw, dtype=torch.float64)
        transform[:3, :3] = quaternion_to_matrix(q).numpy()
        transform[:3, 3] = self.translation
        return transform


@dataclass(frozen=True)
class PerceptionConfig:
    """How raw scene and grasp clouds become model inputs."""

    planning_frame: str = "world"
    """Frame scene clouds must be in (or be transformed to); poses are published in it."""
    gripper_frame: str = "gripper"
    """Frame grasp clouds must be in (or be transformed to)."""
    scene_transform: StaticTransform = StaticTransform()
    """Static transform for scene clouds arriving in another frame (no tf2 here)."""
    grasp_transform: StaticTransform = StaticTransform()
    """Static transform for grasp clouds arriving in another frame."""
    workspace_min: tuple[float, float, float] = (-0.3, -0.3, -0.01)
    """Lower corner of the scene crop box, planning frame, metres."""
    workspace_max: tuple[float, float, float] = (0.3, 0.3, 0.35)
    """Upper corner of the scene crop box."""
    grasp_box_min: tuple[float, float, float] = (-0.15, -0.15, -0.15)
    """Lower corner of the grasp crop box, gripper frame, metres."""
    grasp_box_max: tuple[float, float, float] = (0.15, 0.15, 0.15)
    """Upper corner of the grasp crop box."""
    scene_voxel_size_m: float = 0.004
    """Scene voxel size, metres: finer than the model's (config/model.yaml), which
    voxelizes the cloud again, on several shifted grids where its ``scene_grids`` > 1."""
    grasp_voxel_size_m: float = 0.014
    """Grasp voxel size, metres: the model's."""
    max_points: int = 3_000_000
    """Raw clouds with more points are refused (protects memory and latency)."""
    min_points: int = 20
    """Clouds with fewer points after cropping and downsampling are refused."""

    def __post_init__(self) -> None:
        for low, high, name in (
            (self.workspace_min, self.workspace_max, "workspace"),
            (self.grasp_box_min, self.grasp_box_max, "grasp_box"),
        ):
            if (
                len(low) != 3
                or len(high) != 3
                or any(a >= b for a, b in zip(low, high, strict=True))
            ):
                raise ValueError(f"{name}_min must be below {name}_max in x, y and z")
        if not (self.scene_voxel_size_m > 0 and self.grasp_voxel_size_m > 0):
            raise ValueError("voxel sizes must be > 0")
        if self.max_points < 1 or self.min_points < 1:
            raise ValueError("max_points and min_points must be >= 1")
        if not self.planning_frame or not self.gripper_frame:
            raise ValueError("planning_frame and gripper_frame must be non-empty")


class CloudProcessor:
    """Turns raw clouds into the processed clouds the model reads."""

    def __init__(self, config: PerceptionConfig) -> None:
        self.config = config

    def _to_frame(self, cloud: PointCloud, frame: str, transform: StaticTransform) -> PointCloud:
        if cloud.frame_id == frame:
            return cloud
        if transform.source_frame and cloud.frame_id == transform.source_frame:
            return cloud.transformed(transform.matrix(), frame)
        known = f" or '{transform.source_frame}'" if transform.source_frame else ""
        raise PerceptionError(f"cloud is in frame '{cloud.frame_id}', expected '{frame}'{known}")

    def _finish(self, cloud, low, high, voxel, what) -> PointCloud:
        if cloud.is_empty:
            raise PerceptionError(f"{what} cloud is empty")
        cropped = cloud.cropped(np.array(low), np.array(high))
        down = cropped.voxel_downsampled(voxel)
        if len(down) < self.config.min_points:
            raise PerceptionError(
                f"{what} cloud has {len(down)} points after cropping to {low}..{high} and "
                f"{voxel} m voxels (minimum {self.config.min_points})"
            )
        return down

    def scene(self, cloud: PointCloud) -> PointCloud:
        """Scene cloud in the planning frame, cropped to the workspace and downsampled."""
        c = self.config
        cloud = self._to_frame(cloud, c.planning_frame, c.scene_transform)
        return self._finish(cloud, c.workspace_min, c.workspace_max, c.scene_voxel_size_m, "scene")

    def grasp(self, cloud: PointCloud) -> PointCloud:
        """Grasp cloud in the gripper frame, cropped around the gripper and downsampled."""
        c = self.config
        cloud = self._to_frame(cloud, c.gripper_frame, c.grasp_transform)
        return self._finish(cloud, c.grasp_box_min, c.grasp_box_max, c.grasp_voxel_size_m, "grasp")
