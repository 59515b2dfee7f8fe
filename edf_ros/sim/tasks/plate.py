"""Placing upright on a procedural plate: shared by the bowl and bottle tasks."""

from __future__ import annotations

import numpy as np

from edf_ros.sim.config import ExecutionConfig
from edf_ros.sim.objects import ShapeParams, build_asset
from edf_ros.sim.tasks.base import (
    FIXTURE,
    TARGET,
    StageResult,
    Task,
    check_rest_on_fixture,
    tilt_deg,
)
from edf_ros.sim.world import SimWorld

__all__ = ["PlateTask"]

_PLATE_THICKNESS = 0.01


class PlateTask(Task):
    """Pick the target, then set it down upright on the plate."""

    def build_fixture(self, world, T_world_fixture, rng, cache_dir) -> dict:
        radius = round(float(rng.uniform(0.10, 0.115)), 4)
        params = ShapeParams(
            "plate",
            {"radius": radius, "thickness": _PLATE_THICKNESS, "rim_height": 0.008},
            (0.92, 0.92, 0.88, 1.0),
            0.0,
            "fixture",
        )
        world.add_asset(FIXTURE, build_asset(params, cache_dir), T_world_fixture)
        self.plate_radius = radius
        return params.to_dict()

    def place_targets(self, world: SimWorld, params: ShapeParams) -> list[np.ndarray]:
        """Upright at the plate centre, 5 mm above its surface, at several yaws."""
        T_plate = world.object_pose(FIXTURE)
        targets = []
        for yaw in np.radians(np.arange(0, 360, 45)):
            T = np.eye(4)
            c, s = np.cos(yaw), np.sin(yaw)
            T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
            T[:3, 3] = T_plate[:3, 3] + [0, 0, _PLATE_THICKNESS + 0.005]
            targets.append(T)
        return targets

    def preplace_offset(self, world: SimWorld, distance_m: float) -> np.ndarray:
        return np.array([0.0, 0.0, distance_m])

    def check_place(self, world: SimWorld, execution: ExecutionConfig) -> StageResult:
        return check_rest_on_fixture(world, execution, self.plate_radius)

    def describe_place(self, world: SimWorld, params: ShapeParams, T_world_object) -> str:
        """Tilt from upright, distance from the plate's centre, height of the object's base
        above the plate's surface (the goal: upright, centred, 5 mm up)."""
        T_plate = world.object_pose(FIXTURE)
        offset = np.linalg.norm(T_world_object[:2, 3] - T_plate[:2, 3])
        height = T_world_object[2, 3] - T_plate[2, 3] - _PLATE_THICKNESS
        return (
            f"{tilt_deg(T_world_object):.0f} deg off upright, {100 * offset:.1f} cm from the "
            f"plate's centre, {1000 * height:.0f} mm above it"
        )

    def held_target_ok(self, world: SimWorld) -> bool:
        return TARGET in world.bodies
