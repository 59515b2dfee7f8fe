"""geometry_msgs <-> core transform conversions. Transforms are (4, 4) numpy arrays."""

from __future__ import annotations

import numpy as np
import torch
from geometry_msgs.msg import Pose, PoseStamped
from std_msgs.msg import Header

from edf_ros.geometry import matrix_to_quaternion, quaternion_to_matrix

__all__ = ["pose_msg_to_transform", "transform_to_pose_msg", "transforms_to_pose_stamped"]


def transform_to_pose_msg(transform: np.ndarray) -> Pose:
    """Pose of a (4, 4) rigid transform; the quaternion has ``w >= 0``."""
    transform = np.asarray(transform, dtype=np.float64)
    x, y, z, w = matrix_to_quaternion(torch.from_numpy(transform[:3, :3])).tolist()
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in transform[:3, 3])
    pose.orientation.x, pose.orientation.y = x, y
    pose.orientation.z, pose.orientation.w = z, w
    return pose


def pose_msg_to_transform(pose: Pose) -> np.ndarray:
    """(4, 4) transform of a Pose; the quaternion is normalized, a zero one is an error."""
    q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
    norm = np.linalg.norm(q)
    if not np.isfinite(q).all() or norm < 1e-6:
        raise ValueError(f"pose orientation {q.tolist()} is not a valid quaternion")
    position = np.array([pose.position.x, pose.position.y, pose.position.z])
    if not np.isfinite(position).all():
        raise ValueError(f"pose position {position.tolist()} is not finite")
    transform = np.eye(4)
    transform[:3, :3] = quaternion_to_matrix(torch.from_numpy(q / norm)).numpy()
    transform[:3, 3] = position
    return transform


def transforms_to_pose_stamped(transforms: np.ndarray, header: Header) -> list[PoseStamped]:
    """PoseStamped messages, one per (4, 4) transform in ``transforms (K, 4, 4)``."""
    return [PoseStamped(header=header, pose=transform_to_pose_msg(t)) for t in transforms]
