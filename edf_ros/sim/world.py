"""The physics world: one object owns one pybullet client and the bodies in it.

Never the global ``pybullet`` module state: every call goes through
``SimWorld.client`` (a ``BulletClient`` in DIRECT mode), so several worlds can
live in one process and tests never leak state into each other. Bodies are
registered by name; poses are (4, 4) numpy transforms ``T_world_body``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb
from pybullet_utils.bullet_client import BulletClient
from scipy.spatial.transform import Rotation

from edf_ros.sim.objects import ObjectAsset

__all__ = ["SimWorld", "matrix_to_pose", "pose_to_matrix"]


def pose_to_matrix(position, quaternion_xyzw) -> np.ndarray:
    """(4, 4) transform from a position and an (x, y, z, w) quaternion."""
    transform = np.eye(4)
    transform[:3, :3] = Rotation.from_quat(
        np.asarray(quaternion_xyzw, dtype=np.float64)
    ).as_matrix()
    transform[:3, 3] = position
    return transform


def matrix_to_pose(transform: np.ndarray) -> tuple[list[float], list[float]]:
    """Position and (x, y, z, w) quaternion lists of a (4, 4) transform."""
    quaternion = Rotation.from_matrix(np.asarray(transform)[:3, :3]).as_quat()
    return [float(v) for v in transform[:3, 3]], [float(v) for v in quaternion]


@dataclass(frozen=True)
class PhysicsSettings:
    """Contact and damping settings that keep a hung mug still (see FACTS.md)."""

    time_step_s: float = 1.0 / 240.0
    solver_iterations: int = 50
    linear_damping: float = 0.1
    angular_damping: float = 0.5
    lateral_friction: float = 1.0
    spinning_friction: float = 0.001
    rolling_friction: float = 0.0005


class SimWorld:
    """A pybullet world with named bodies.

    Args:
        physics: solver and contact settings.
    """

    def __init__(self, physics: PhysicsSettings | None = None) -> None:
        self.physics = physics or PhysicsSettings()
        self.client = BulletClient(connection_mode=pb.DIRECT)
        self.client.setGravity(0, 0, -9.81)
        self.client.setPhysicsEngineParameter(
            fixedTimeStep=self.physics.time_step_s,
            numSolverIterations=self.physics.solver_iterations,
            deterministicOverlappingPairs=1,
        )
        self.bodies: dict[str, int] = {}
        self.offsets: dict[str, np.ndarray] = {}  # T_body_object per body (identity if absent)
        self.time_s = 0.0

    def close(self) -> None:
        if self.client is not None:
            self.client.disconnect()
            self.client = None  # type: ignore[assignment]

    def __enter__(self) -> SimWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- bodies

    def register(self, name: str, body_id: int, dynamic: bool = True) -> int:
        if name in self.bodies:
            raise ValueError(f"body name {name!r} already used")
        self.bodies[name] = body_id
        if dynamic:
            self.client.changeDynamics(
                body_id,
                -1,
                lateralFriction=self.physics.lateral_friction,
                spinningFriction=self.physics.spinning_friction,
                rollingFriction=self.physics.rolling_friction,
                linearDamping=self.physics.linear_damping,
                angularDamping=self.physics.angular_damping,
            )
        return body_id

    def name_of(self, body_id: int) -> str:
        for name, value in self.bodies.items():
            if value == body_id:
                return name
        return f"body{body_id}"

    def add_box(
        self, name: str, half_extents, T_world_body: np.ndarray, rgba, mass_kg: float = 0.0
    ) -> int:
        c = self.client
        col = c.createCollisionShape(pb.GEOM_BOX, halfExtents=list(half_extents))
        vis = c.createVisualShape(
            pb.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba)
        )
        pos, quat = matrix_to_pose(T_world_body)
        body = c.createMultiBody(mass_kg, col, vis, pos, quat)
        return self.register(name, body, dynamic=mass_kg > 0)

    def add_asset(self, name: str, asset: ObjectAsset, T_world_object: np.ndarray) -> int:
        """Load a built mesh asset with its object frame at ``T_world_object``."""
        c = self.client
        col = c.createCollisionShape(pb.GEOM_MESH, fileName=str(asset.collision_path))
        vis = c.createVisualShape(
            pb.GEOM_MESH, fileName=str(asset.visual_path), rgbaColor=list(asset.params.rgba)
        )
        offset = np.eye(4)
        offset[:3, 3] = -asset.com  # T_body_object: body frame sits at the centre of mass
        pos, quat = matrix_to_pose(T_world_object @ np.linalg.inv(offset))
        body = c.createMultiBody(asset.params.mass_kg, col, vis, pos, quat)
        self.offsets[name] = offset
        return self.register(name, body, dynamic=asset.params.mass_kg > 0)

    def remove(self, name: str) -> None:
        self.client.removeBody(self.bodies.pop(name))
        self.offsets.pop(name, None)

    # ---------------------------------------------------------------- state

    def body_pose(self, name: str) -> np.ndarray:
        pos, quat = self.client.getBasePositionAndOrientation(self.bodies[name])
        return pose_to_matrix(pos, quat)

    def object_pose(self, name: str) -> np.ndarray:
        """``T_world_object`` (the object frame, not the centre-of-mass frame)."""
        return self.body_pose(name) @ self.offsets.get(name, np.eye(4))

    def set_object_pose(self, name: str, T_world_object: np.ndarray) -> None:
        T_body = T_world_object @ np.linalg.inv(self.offsets.get(name, np.eye(4)))
        pos, quat = matrix_to_pose(T_body)
        self.client.resetBasePositionAndOrientation(self.bodies[name], pos, quat)
        self.client.resetBaseVelocity(self.bodies[name], [0, 0, 0], [0, 0, 0])

    def velocity(self, name: str) -> tuple[float, float]:
        """Linear (m/s) and angular (rad/s) speed of a body."""
        lin, ang = self.client.getBaseVelocity(self.bodies[name])
        return float(np.linalg.norm(lin)), float(np.linalg.norm(ang))

    def aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.client.getAABB(self.bodies[name])
        return np.array(lo), np.array(hi)

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.client.stepSimulation()
        self.time_s += n * self.physics.time_step_s

    def steps_for(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.physics.time_step_s)))

    def in_contact(self, a: str, b: str) -> bool:
        return bool(self.client.getContactPoints(self.bodies[a], self.bodies[b]))

    def touching(self, name: str) -> set[str]:
        """Names of the bodies in contact with ``name``."""
        ids = {pt[2] for pt in self.client.getContactPoints(bodyA=self.bodies[name])}
        return {self.name_of(i) for i in ids}

    def penetrations(self, body_id: int, margin_m: float = 0.0) -> dict[str, float]:
        """Closest signed distance to every other registered body within ``margin_m``."""
        out = {}
        for name, other in self.bodies.items():
            if other == body_id:
                continue
            points = self.client.getClosestPoints(body_id, other, margin_m)
            if points:
                out[name] = min(p[8] for p in points)
        return out
