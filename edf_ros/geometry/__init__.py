"""Geometry core: SO(3)/SE(3) in torch and point clouds in numpy. Imports no ROS."""

from edf_ros.geometry.pointcloud import (
    PointCloud,
    PointCloudError,
    crop_box,
    radius_neighbors,
    voxel_downsample,
)
from edf_ros.geometry.se3 import *  # noqa: F403
from edf_ros.geometry.se3 import __all__ as _se3_all

__all__ = [
    "PointCloud",
    "PointCloudError",
    "crop_box",
    "radius_neighbors",
    "voxel_downsample",
    *_se3_all,
]
