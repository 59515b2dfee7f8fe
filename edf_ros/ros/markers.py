"""Gripper-shaped RViz markers for candidate poses, coloured by energy (green = best)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from edf_ros.ros.conversions import transform_to_pose_msg
from edf_ros.visualization import GRIPPER_SEGMENTS_M, energy_badness

__all__ = ["candidate_markers"]


def candidate_markers(
    poses: np.ndarray, energies: np.ndarray, header: Header, namespace: str
) -> MarkerArray:
    """One LINE_LIST gripper per pose (best first), replacing the namespace's old markers."""
    markers = MarkerArray()
    markers.markers.append(Marker(header=header, ns=namespace, action=Marker.DELETEALL))
    points = [Point(x=a, y=b, z=c) for a, b, c in GRIPPER_SEGMENTS_M.reshape(-1, 3).tolist()]
    for index, (pose, badness) in enumerate(zip(poses, energy_badness(energies), strict=True)):
        marker = Marker(header=header, ns=namespace, id=index, type=Marker.LINE_LIST)
        marker.action = Marker.ADD
        marker.pose = transform_to_pose_msg(pose)
        marker.scale.x = 0.004 if index else 0.008
        marker.color = ColorRGBA(r=badness, g=1.0 - badness, b=0.1, a=1.0 if index == 0 else 0.6)
        marker.points = points
        markers.markers.append(marker)
    return markers
