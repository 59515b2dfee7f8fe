"""Training examples of one stage, and the augmentations that respect the task."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import ConvexHull, QhullError

from edf_ros.geometry import PointCloud, voxel_downsample

__all__ = [
    "StageExample",
    "augment_cloud",
    "occlude_from_random_views",
    "random_viewpoints",
    "visible_points",
]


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


def visible_points(xyz: np.ndarray, viewpoint: np.ndarray, exponent: float = 2.5) -> np.ndarray:
    """Indices of the points a camera at ``viewpoint`` would see (hidden point removal).

    Katz, Tal and Basri (2007): invert the cloud about a sphere centred at the viewpoint
    (spherical flipping); the points on the convex hull of the flipped cloud and the
    viewpoint are the visible ones. ``exponent`` sets the sphere's radius, 10**exponent
    times the farthest point's distance: larger keeps fewer points behind surfaces.
    """
    offsets = xyz - viewpoint
    distance = np.maximum(np.linalg.norm(offsets, axis=1, keepdims=True), 1e-9)
    radius = distance.max() * 10.0**exponent
    flipped = offsets + 2 * (radius - distance) * offsets / distance
    try:
        hull = ConvexHull(np.vstack((flipped, np.zeros((1, 3)))))
    except QhullError:  # fewer than four points, or all on a plane: all visible
        return np.arange(len(xyz))
    return np.sort(hull.vertices[hull.vertices < len(xyz)])


def random_viewpoints(
    centre: np.ndarray,
    count: int,
    distance_m: float,
    min_elevation_rad: float,
    rng: np.random.Generator,
) -> np.ndarray:
    """(count, 3) camera positions ``distance_m`` from ``centre``, uniform in azimuth and
    uniform over the sphere's area between ``min_elevation_rad`` and straight above."""
    azimuth = rng.uniform(0, 2 * np.pi, count)
    height = rng.uniform(np.sin(min_elevation_rad), 1.0, count)  # z uniform: area-uniform
    ring = np.sqrt(1 - height**2)
    directions = np.stack((ring * np.cos(azimuth), ring * np.sin(azimuth), height), 1)
    return centre + distance_m * directions


def occlude_from_random_views(
    cloud: PointCloud, centre: np.ndarray, config, rng: np.random.Generator
) -> PointCloud:
    """The cloud as other cameras would have seen it near ``centre``.

    Within ``config.radius_m`` of ``centre`` only the points visible from one of
    ``config.cameras`` random viewpoints stay (hidden point removal, per viewpoint,
    on that neighbourhood); points farther away are kept as observed. Why: the
    demonstrations' cameras see an upright object from above and all round, a test
    object lying on its side is seen from one side, and a local descriptor that has
    only met the first view does not recognise the second (bottle caps: a lying cap's
    energy was 16.8-21.2 against 13.1-15.4 upright, 13.6-17.0 with six low cameras).

    Args:
        config: a :class:`edf_ros.training.config.ViewAugmentation`.
    """
    near = np.linalg.norm(cloud.xyz - centre, axis=1) < config.radius_m
    near_idx = np.flatnonzero(near)
    if len(near_idx) < 4:
        return cloud
    count = int(rng.integers(config.cameras[0], config.cameras[1] + 1))
    viewpoints = random_viewpoints(
        centre, count, config.distance_m, np.radians(config.min_elevation_deg), rng
    )
    seen = np.zeros(len(near_idx), dtype=bool)
    for viewpoint in viewpoints:
        seen[visible_points(cloud.xyz[near_idx], viewpoint, config.hpr_exponent)] = True
    keep = ~near
    keep[near_idx[seen]] = True
    return cloud.subset(np.flatnonzero(keep))
