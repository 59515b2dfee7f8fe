"""Gripper-shaped RViz markers for candidate poses, coloured by energy (green = best)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from edf_ros.ros.conversions import transform_to_pose_msg

__all__ = ["candidate_markers"]

# Gripper frame (edf_ros.sim.gripper): origin between the fingertips, +z approach,
# fingers at y = +/- opening / 2 reaching back along -z to the palm.
_OPENING_M, _FINGER_M, _STEM_M = 0.08, 0.05, 0.04
_SEGMENTS = [
    ((0, -_OPENING_M / 2, 0), (0, -_OPENING_M / 2, -_FINGER_M)),
    ((0, _OPENING_M / 2, 0), (0, _OPENING_M / 2, -_FINGER_M)),
    ((0, -_OPENING_M / 2, -_FINGER_M), (0, _OPENING_M / 2, -_FINGER_M)),
    ((0, 0, -_FINGER_M), (0, 0, -_FINGER_M - _STEM_M)),
]


def candidate_markers(
    poses: np.ndarray, energies: np.ndarray, header: Header, namespace: str
) -> MarkerArray:
    """One LINE_LIST gripper per pose (best first), replacing the namespace's old markers."""
    markers = MarkerArray()
    markers.markers.append(Marker(header=header, ns=namespace, action=Marker.DELETEALL))
    span = float(np.ptp(energies)) if len(energies) > 1 else 1.0
    points = [Point(x=float(a), y=float(b), z=float(c)) for seg in _SEGMENTS for a, b, c in seg]
    for index, (pose, energy) in enumerate(zip(poses, energies, strict=True)):
        badness = (float(energy) - float(energies.min())) / span if span > 0 else 0.0
        marker = Marker(header=header, ns=namespace, id=index, type=Marker.LINE_LIST)
        marker.action = Marker.ADD
        marker.pose = transform_to_pose_msg(pose)
        marker.scale.x = 0.004 if index else 0.008
        marker.color = ColorRGBA(r=badness, g=1.0 - badness, b=0.1, a=1.0 if index == 0 else 0.6)
        marker.points = points
        markers.markers.append(marker)
    return markers
