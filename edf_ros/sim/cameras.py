"""Simulated RGB-D cameras and their deprojection into coloured point clouds.

Images come from pybullet's TinyRenderer (``ER_TINY_RENDERER``, DIRECT mode,
no display). Depth is deprojected through ``inv(P @ V)`` with the depth
buffer mapped to normalised device coordinates as ``2 d - 1``; pixels at the
far plane (background) are dropped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from edf_ros.geometry import PointCloud
from edf_ros.sim.world import SimWorld

__all__ = ["Camera", "RenderedView", "look_at_cameras", "render", "fuse"]


@dataclass(frozen=True)
class Camera:
    """A pinhole camera looking from ``eye`` at ``target``.

    Attributes:
        eye: (3,) camera position, world frame, metres.
        target: (3,) point looked at.
        up: (3,) approximate up direction of the image.
        width: image width, pixels.
        height: image height, pixels.
        fov_deg: vertical field of view.
        near_m: near clipping plane.
        far_m: far clipping plane.
    """

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    width: int = 480
    height: int = 360
    fov_deg: float = 60.0
    near_m: float = 0.05
    far_m: float = 3.0

    def matrices(self) -> tuple[list[float], list[float]]:
        view = pb.computeViewMatrix(list(self.eye), list(self.target), list(self.up))
        proj = pb.computeProjectionMatrixFOV(
            self.fov_deg, self.width / self.height, self.near_m, self.far_m
        )
        return view, proj


@dataclass(frozen=True)
class RenderedView:
    """One rendered image: ``rgb (H, W, 3)`` uint8 and the cloud of its pixels (world frame)."""

    rgb: np.ndarray
    cloud: PointCloud


def look_at_cameras(
    target: np.ndarray,
    distance_m: float,
    yaws_deg: list[float],
    pitches_deg: list[float],
    width: int,
    height: int,
    fov_deg: float = 60.0,
) -> list[Camera]:
    """Cameras on a sphere around ``target`` (pitch < 0 looks down)."""
    cameras = []
    for yaw, pitch in zip(yaws_deg, pitches_deg, strict=True):
        yaw_r, pitch_r = np.radians(yaw), np.radians(pitch)
        direction = np.array(
            [np.cos(pitch_r) * np.cos(yaw_r), np.cos(pitch_r) * np.sin(yaw_r), np.sin(pitch_r)]
        )
        eye = np.asarray(target) - distance_m * direction  # looking along +direction
        up = (0.0, 0.0, 1.0) if abs(np.sin(pitch_r)) < 0.99 else (1.0, 0.0, 0.0)
        cameras.append(
            Camera(tuple(eye), tuple(np.asarray(target, float)), up, width, height, fov_deg)
        )
    return cameras


def render(world: SimWorld, camera: Camera) -> RenderedView:
    """Render one view and deproject its pixels into a world-frame cloud."""
    view, proj = camera.matrices()
    _, _, rgba, depth, _ = world.client.getCameraImage(
        camera.width,
        camera.height,
        viewMatrix=view,
        projectionMatrix=proj,
        renderer=pb.ER_TINY_RENDERER,
        shadow=0,
    )
    rgba = np.reshape(np.asarray(rgba, dtype=np.uint8), (camera.height, camera.width, 4))
    depth = np.reshape(np.asarray(depth, dtype=np.float64), (camera.height, camera.width))
    # pybullet matrices are column-major flat lists
    V = np.asarray(view, dtype=np.float64).reshape(4, 4, order="F")
    P = np.asarray(proj, dtype=np.float64).reshape(4, 4, order="F")
    inverse = np.linalg.inv(P @ V)
    cols, rows = np.meshgrid(np.arange(camera.width), np.arange(camera.height))
    x_ndc = (2.0 * (cols + 0.5) / camera.width) - 1.0
    y_ndc = 1.0 - (2.0 * (rows + 0.5) / camera.height)
    valid = depth < 1.0 - 1e-6
    ndc = np.stack(
        [x_ndc[valid], y_ndc[valid], 2.0 * depth[valid] - 1.0, np.ones(valid.sum())], axis=0
    )
    world_h = inverse @ ndc
    xyz = (world_h[:3] / world_h[3]).T
    rgb = rgba[..., :3][valid].astype(np.float32) / 255.0
    return RenderedView(rgba[..., :3].copy(), PointCloud(xyz, rgb, "world"))


def fuse(
    world: SimWorld,
    cameras: list[Camera],
    box_min: np.ndarray,
    box_max: np.ndarray,
    voxel_size_m: float,
) -> tuple[PointCloud, list[np.ndarray]]:
    """Render every camera, fuse, crop to the box and voxel-downsample (world frame)."""
    views = [render(world, camera) for camera in cameras]
    cloud = PointCloud.concatenate([v.cloud for v in views]).cropped(box_min, box_max)
    if voxel_size_m > 0:
        cloud = cloud.voxel_downsampled(voxel_size_m)
    return cloud, [v.rgb for v in views]
