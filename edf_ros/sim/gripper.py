"""A free-floating parallel-jaw gripper moved by a fixed constraint.

Gripper frame ``G`` (used by every pose in edf_ros: the sim, the model's
pick and place poses, the ROS nodes):

- origin: midway between the two fingertips (the centre of the closing line
  at the tip of the finger pads);
- ``+z``: the approach axis, pointing from the palm out through the
  fingertips (the gripper moves along ``+z`` to reach an object);
- ``+y``: the closing axis: the fingers sit at ``y = +/- opening / 2`` and
  close towards ``y = 0``;
- ``+x = y x z`` (the finger pads' width direction).

The fingers are ``finger_length_m`` long along ``-z`` from the origin, the
palm sits behind them. A gear constraint (ratio -1 on mirrored joints) keeps
the fingers symmetric, without which a held object slides out of the grasp.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as pb

from edf_ros.sim.world import SimWorld, matrix_to_pose, pose_to_matrix

__all__ = ["Gripper", "GripperConfig", "body_points"]


@dataclass(frozen=True)
class GripperConfig:
    """Geometry and strength of the gripper.

    Attributes:
        max_opening_m: distance between the finger pads when fully open.
        finger_length_m: length of a finger along the approach axis.
        finger_width_m: width of a finger pad along x.
        finger_thickness_m: thickness of a finger along y.
        palm_depth_m: thickness of the palm along z.
        grip_force_n: force each finger squeezes with.
        move_force_n: maximum force of the constraint that moves the gripper.
        speed_m_s: Cartesian speed of scripted motions.
        angular_speed_rad_s: rotational speed of scripted motions.
    """

    max_opening_m: float = 0.08
    finger_length_m: float = 0.05
    finger_width_m: float = 0.02
    finger_thickness_m: float = 0.01
    palm_depth_m: float = 0.02
    grip_force_n: float = 80.0
    move_force_n: float = 500.0
    speed_m_s: float = 0.4
    angular_speed_rad_s: float = 2.0

    def __post_init__(self) -> None:
        for name in self.__dataclass_fields__:
            if not getattr(self, name) > 0:
                raise ValueError(f"gripper {name} must be > 0, got {getattr(self, name)}")


def palm_box(config: GripperConfig) -> tuple[list[float], float]:
    """The palm's box: its half sizes (x, y, z) and its centre's z, gripper frame, metres."""
    g = config
    half = [
        g.finger_width_m / 2 + 0.005,
        g.max_opening_m / 2 + g.finger_thickness_m,
        g.palm_depth_m / 2,
    ]
    return half, -g.finger_length_m - g.palm_depth_m / 2


def body_points(config: GripperConfig) -> np.ndarray:
    """(12, 3) the open gripper's outer corners, gripper frame, metres: the palm box's
    eight and each finger's outer face at its tip and root. What a planner keeps above the
    table (``edf_ros.policy.EDFPolicy``'s ``gripper_points_m``)."""
    (half_x, half_y, half_z), palm_z = palm_box(config)
    palm = [
        (sx * half_x, sy * half_y, palm_z + sz * half_z)
        for sx in (1, -1)
        for sy in (1, -1)
        for sz in (1, -1)
    ]
    tips_and_roots = (0.0, -config.finger_length_m)
    fingers = [(0.0, side * half_y, z) for side in (1, -1) for z in tips_and_roots]
    return np.array(palm + fingers)


class Gripper:
    """The gripper's body in a :class:`SimWorld`, registered as ``gripper``."""

    NAME = "gripper"

    def __init__(self, world: SimWorld, config: GripperConfig, T_world_gripper: np.ndarray):
        self.world, self.config = world, config
        c, g = world.client, config
        half_open = g.max_opening_m / 2
        palm_half, palm_z = palm_box(g)
        finger_half = [g.finger_width_m / 2, g.finger_thickness_m / 2, g.finger_length_m / 2]
        grey, dark = [0.6, 0.6, 0.65, 1], [0.25, 0.25, 0.3, 1]
        palm_col = c.createCollisionShape(
            pb.GEOM_BOX, halfExtents=palm_half, collisionFramePosition=[0, 0, palm_z]
        )
        palm_vis = c.createVisualShape(
            pb.GEOM_BOX, halfExtents=palm_half, visualFramePosition=[0, 0, palm_z], rgbaColor=grey
        )
        cols, viss = [], []
        for side in (1, -1):
            centre = [0, side * g.finger_thickness_m / 2, -g.finger_length_m / 2]
            cols.append(
                c.createCollisionShape(
                    pb.GEOM_BOX, halfExtents=finger_half, collisionFramePosition=centre
                )
            )
            viss.append(
                c.createVisualShape(
                    pb.GEOM_BOX,
                    halfExtents=finger_half,
                    visualFramePosition=centre,
                    rgbaColor=dark,
                )
            )
        pos, quat = matrix_to_pose(T_world_gripper)
        self.body = c.createMultiBody(
            baseMass=0.5,
            baseCollisionShapeIndex=palm_col,
            baseVisualShapeIndex=palm_vis,
            basePosition=pos,
            baseOrientation=quat,
            linkMasses=[0.05, 0.05],
            linkCollisionShapeIndices=cols,
            linkVisualShapeIndices=viss,
            linkPositions=[[0, 0, 0], [0, 0, 0]],
            linkOrientations=[[0, 0, 0, 1]] * 2,
            linkInertialFramePositions=[[0, 0, 0]] * 2,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2,
            linkParentIndices=[0, 0],
            linkJointTypes=[pb.JOINT_PRISMATIC] * 2,
            linkJointAxis=[[0, 1, 0], [0, -1, 0]],
        )
        world.register(self.NAME, self.body, dynamic=False)
        for link in (-1, 0, 1):
            # friction anchors: without them a rim grasp crept (rotated about the closing
            # axis) by several degrees per carry, enough to miss the hanger's peg
            c.changeDynamics(
                self.body, link, lateralFriction=1.5, spinningFriction=0.002, frictionAnchor=1
            )
        for joint in (0, 1):
            c.changeDynamics(self.body, joint, jointLowerLimit=0.0, jointUpperLimit=half_open)
            c.resetJointState(self.body, joint, half_open)
        gear = c.createConstraint(
            self.body, 0, self.body, 1, pb.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0]
        )
        c.changeConstraint(gear, gearRatio=-1, erp=0.1, maxForce=100)
        self.constraint = c.createConstraint(
            self.body,
            -1,
            -1,
            -1,
            pb.JOINT_FIXED,
            [0, 0, 0],
            [0, 0, 0],
            pos,
            childFrameOrientation=quat,
        )
        self._target_opening = g.max_opening_m
        self._attachment: int | None = None
        self.command(T_world_gripper)
        self.set_opening(g.max_opening_m)

    # ------------------------------------------------------------------ state

    def pose(self) -> np.ndarray:
        """``T_world_gripper`` of the body as simulated."""
        pos, quat = self.world.client.getBasePositionAndOrientation(self.body)
        return pose_to_matrix(pos, quat)

    def opening(self) -> float:
        """Current distance between the finger pads, metres."""
        return sum(self.world.client.getJointState(self.body, j)[0] for j in (0, 1))

    def copy_state(self, other: Gripper) -> None:
        """Take ``other``'s pose and finger positions (another world's gripper), at rest."""
        self.teleport(other.pose())
        for joint in (0, 1):
            position = other.world.client.getJointState(other.body, joint)[0]
            self.world.client.resetJointState(self.body, joint, position)

    def teleport(self, T_world_gripper: np.ndarray) -> None:
        pos, quat = matrix_to_pose(T_world_gripper)
        self.world.client.resetBasePositionAndOrientation(self.body, pos, quat)
        self.world.client.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])
        self.command(T_world_gripper)

    def command(self, T_world_gripper: np.ndarray) -> None:
        pos, quat = matrix_to_pose(T_world_gripper)
        self.world.client.changeConstraint(
            self.constraint,
            pos,
            jointChildFrameOrientation=quat,
            maxForce=self.config.move_force_n,
        )

    def set_opening(self, opening_m: float) -> None:
        """Command both fingers towards ``opening_m`` with the grip force limit."""
        self._target_opening = float(np.clip(opening_m, 0.0, self.config.max_opening_m))
        for joint in (0, 1):
            self.world.client.setJointMotorControl2(
                self.body,
                joint,
                pb.POSITION_CONTROL,
                targetPosition=self._target_opening / 2,
                force=self.config.grip_force_n,
                maxVelocity=0.2,
            )

    @property
    def attached(self) -> bool:
        """Whether a body is fixed to the gripper (:meth:`attach`)."""
        return self._attachment is not None

    def attach(self, name: str) -> None:
        """Fix body ``name`` to the gripper where it is now, until :meth:`detach`."""
        self.detach()
        client = self.world.client
        # base poses (centres of mass), the frames pybullet's constraints take
        position, quaternion = matrix_to_pose(
            np.linalg.inv(self.pose()) @ self.world.body_pose(name)
        )
        self._attachment = client.createConstraint(
            self.body, -1, self.world.bodies[name], -1, pb.JOINT_FIXED, [0, 0, 0],
            position, [0, 0, 0], parentFrameOrientation=quaternion,
        )  # fmt: skip
        client.changeConstraint(self._attachment, maxForce=self.config.move_force_n)

    def detach(self) -> None:
        """Undo :meth:`attach`; nothing when nothing is attached."""
        if self._attachment is not None:
            self.world.client.removeConstraint(self._attachment)
            self._attachment = None

    def fingers_touch(self, name: str) -> int:
        """How many of the two fingers touch body ``name``."""
        other = self.world.bodies[name]
        return sum(
            bool(self.world.client.getContactPoints(self.body, other, linkIndexA=link))
            for link in (0, 1)
        )
