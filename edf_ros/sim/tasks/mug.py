"""Mug task: pick a mug, hang it by its handle on a hanger with a tilted peg.

The hanger is built from primitives (base plate, vertical post, peg tilted up
by ``PEG_TILT_DEG``), so it simulates fast. Fixture frame: origin at the
centre of the base on the table, the peg pointing along the fixture's ``+x``.
"""

from __future__ import annotations

import numpy as np
import pybullet as pb

from edf_ros.sim.config import ExecutionConfig
from edf_ros.sim.objects import ShapeParams
from edf_ros.sim.tasks.base import (
    FIXTURE,
    TARGET,
    GraspCandidate,
    StageResult,
    Task,
    gripper_frame,
    rim_grasps,
    settle,
)
from edf_ros.sim.world import SimWorld, matrix_to_pose

__all__ = ["MugTask"]

PEG_TILT_DEG = 25.0
PEG_LENGTH, PEG_RADIUS = 0.12, 0.005
POST_RADIUS, POST_HEIGHT, POST_X = 0.01, 0.20, -0.04
HANG_AT = 0.08  # distance along the peg from the post axis where the handle is placed
PEG_ROLLING_FRICTION = 0.003
PREPLACE_BEYOND_TIP = 0.075  # the handle starts its slide this far beyond the peg tip
HANG_SPEEDS = (0.05, 1.0)  # at most these speeds (m/s, rad/s) a hung mug is at rest


def handle_hole(params: ShapeParams) -> tuple[np.ndarray, float, np.ndarray]:
    """Where the peg goes through the handle, object frame (in the handle's ``xz`` plane).

    Returns:
        point: (3,) centre of the largest circle that fits in the free part of
            the hole (between the mug's outer wall and the handle's inner arc):
            the peg threads the hole there, with the most clearance all round.
        radius: that circle's radius (the peg's clearance is ``radius - PEG_RADIUS``).
        centre: (3,) centre of the handle's arc; a hanging mug rests with the
            arc's top on the peg, so its centre of mass hangs below this point.
    """
    d = params.dims
    a, b = d["handle_radius"], d["handle_tube"]
    zc = d["height"] * d["handle_z_frac"]
    r_at = d["radius"] + d["taper"] * d["handle_z_frac"]
    xc = r_at - 0.003  # as built in objects._handle
    hole = a - b
    slope = d["taper"] / d["height"]  # the outer wall: x = radius + slope * z
    x, z = np.meshgrid(np.linspace(xc, xc + hole, 61), np.linspace(zc - hole, zc + hole, 121))
    to_arc = hole - np.hypot(x - xc, z - zc)
    to_wall = (x - d["radius"] - slope * z) / np.hypot(1.0, slope)
    clearance = np.minimum(to_arc, to_wall)
    i = np.unravel_index(np.argmax(clearance), clearance.shape)
    return np.array([x[i], 0.0, z[i]]), float(clearance[i]), np.array([xc, 0.0, zc])


def hanging_rotation(params: ShapeParams, com: np.ndarray, peg: np.ndarray) -> np.ndarray:
    """``R_world_object`` of the mug at rest on a peg along ``peg`` (unit, world frame).

    The handle's hole axis (object ``y``) lies along the peg and the mug is
    turned about it until its centre of mass ``com`` (object frame) hangs
    straight below the handle's arc centre, where gravity holds it: released
    in this attitude a mug barely swings. (Released upright, it swung through
    about 80 deg, kept moving for over 2 s and could throw itself off the peg.)
    """
    _, _, centre = handle_hole(params)
    u = centre - com
    u = np.array([u[0], 0.0, u[2]]) / np.hypot(u[0], u[2])  # object frame, towards the arc
    up = np.array([0, 0, 1.0])
    # (Gravity then twists the handle about 20 deg on the tilted peg, a slow settle;
    # turning the mug so far beforehand would angle the hole against the peg and
    # the peg would graze a wide mug's body while the handle slides on.)
    z = up - np.dot(up, peg) * peg
    z /= np.linalg.norm(z)
    y = peg
    world_axes = np.column_stack([np.cross(y, z), y, z])
    object_axes = np.column_stack([np.cross([0, 1.0, 0], u), [0, 1.0, 0], u])
    return world_axes @ object_axes.T


class MugTask(Task):
    """Hang a mug on the hanger's peg.

    Demonstration modes: ``fixed`` grasps the rim opposite the handle; ``rim``
    any rim spot; ``rim_or_handle`` any rim spot or the outer arc of the handle.
    """

    name = "mug"

    def build_fixture(self, world, T_world_fixture, rng, cache_dir) -> dict:
        c = world.client
        tilt = np.radians(PEG_TILT_DEG)
        direction = np.array([np.cos(tilt), 0.0, np.sin(tilt)])
        peg_quat = pb.getQuaternionFromEuler([0.0, np.pi / 2 - tilt, 0.0])
        peg_centre = np.array([POST_X, 0, POST_HEIGHT - 0.01]) + 0.5 * PEG_LENGTH * direction
        shapes = [
            (pb.GEOM_BOX, {"halfExtents": [0.07, 0.06, 0.006]}, [0, 0, 0.006], [0, 0, 0, 1]),
            (
                pb.GEOM_CYLINDER,
                {"radius": POST_RADIUS, "length": POST_HEIGHT},
                [POST_X, 0, POST_HEIGHT / 2],
                [0, 0, 0, 1],
            ),
            (
                pb.GEOM_CYLINDER,
                {"radius": PEG_RADIUS, "length": PEG_LENGTH},
                peg_centre.tolist(),
                list(peg_quat),
            ),
        ]
        col = c.createCollisionShapeArray(
            [s[0] for s in shapes],
            halfExtents=[s[1].get("halfExtents", [0, 0, 0]) for s in shapes],
            radii=[s[1].get("radius", 0) for s in shapes],
            lengths=[s[1].get("length", 0) for s in shapes],
            collisionFramePositions=[s[2] for s in shapes],
            collisionFrameOrientations=[s[3] for s in shapes],
        )
        colour = [0.55, 0.35, 0.2, 1]
        vis = c.createVisualShapeArray(
            [s[0] for s in shapes],
            halfExtents=[s[1].get("halfExtents", [0, 0, 0]) for s in shapes],
            radii=[s[1].get("radius", 0) for s in shapes],
            lengths=[s[1].get("length", 0) for s in shapes],
            visualFramePositions=[s[2] for s in shapes],
            visualFrameOrientations=[s[3] for s in shapes],
            rgbaColors=[colour] * 3,
        )
        pos, quat = matrix_to_pose(T_world_fixture)
        world.register(FIXTURE, c.createMultiBody(0, col, vis, pos, quat), dynamic=False)
        # rolling and spinning friction at the peg damp a released mug's swing on it
        c.changeDynamics(
            world.bodies[FIXTURE],
            -1,
            lateralFriction=1.0,
            rollingFriction=PEG_ROLLING_FRICTION,
            spinningFriction=PEG_ROLLING_FRICTION,
        )
        self.T_world_fixture = T_world_fixture
        return {"kind": "hanger", "peg_tilt_deg": PEG_TILT_DEG, "peg_length": PEG_LENGTH}

    def _peg(self) -> tuple[np.ndarray, np.ndarray]:
        """Peg root point and unit direction, world frame."""
        tilt = np.radians(PEG_TILT_DEG)
        R = self.T_world_fixture[:3, :3]
        root = self.T_world_fixture[:3, 3] + R @ np.array([POST_X, 0, POST_HEIGHT - 0.01])
        return root, R @ np.array([np.cos(tilt), 0.0, np.sin(tilt)])

    def grasp_candidates(self, params: ShapeParams, mode: str) -> list[GraspCandidate]:
        d = params.dims
        rim = rim_grasps(d["radius"] + d["taper"] - d["wall"] / 2, d["height"], 0.015, np.pi)
        # the rim next to the handle is blocked by it
        rim = [
            g
            for g in rim
            if abs(np.arctan2(g.T_object_gripper[1, 3], g.T_object_gripper[0, 3])) > 0.6
        ]
        if mode != "rim_or_handle":
            return rim
        a, b = d["handle_radius"], d["handle_tube"]
        zc = d["height"] * d["handle_z_frac"]
        outer = np.array([d["radius"] + d["taper"] * d["handle_z_frac"] - 0.003 + a, 0, zc])
        handle = []
        for pitch in np.radians([0, 30, -30]):
            approach = -np.array([np.cos(pitch), 0, np.sin(pitch)])
            origin = outer + (b * 0.2) * approach
            T = gripper_frame(origin, approach, np.array([0, 1.0, 0]))
            handle.append(GraspCandidate(T, "handle", 5.0 + abs(pitch)))
        return rim + handle

    def place_targets(self, world: SimWorld, params: ShapeParams) -> list[np.ndarray]:
        """Handle threaded on the peg, mug in its hanging attitude, facing either side."""
        root, direction = self._peg()
        point, _, _ = handle_hole(params)
        com = -world.offsets[TARGET][:3, 3]  # T_body_object = translation by -com
        targets = []
        for peg in (direction, -direction):
            T = np.eye(4)
            T[:3, :3] = hanging_rotation(params, com, peg)
            T[:3, 3] = root + HANG_AT * direction - T[:3, :3] @ point
            targets.append(T)
        return targets

    def preplace_offset(self, world: SimWorld, distance_m: float) -> np.ndarray:
        """Out along the peg, far enough beyond its tip that the mug's body clears it.

        The handle then slides onto the peg along it; at the nominal distance the
        body (which reaches ``radius + taper`` along the peg from the handle)
        overhung the tip while coming down to the pre-place pose and hit it.
        """
        _, direction = self._peg()
        return max(distance_m, PREPLACE_BEYOND_TIP + PEG_LENGTH - HANG_AT) * direction

    def describe_place(self, world: SimWorld, params: ShapeParams, T_world_object) -> str:
        """The handle's hole against the peg: its distance from the peg's axis (and the
        clearance it has), how far along the peg it is, and its axis's angle to the peg."""
        root, direction = self._peg()
        point, radius, _ = handle_hole(params)
        T = np.asarray(T_world_object, dtype=np.float64)
        hole = T[:3, :3] @ point + T[:3, 3] - root
        along = float(hole @ direction)
        off_axis = float(np.linalg.norm(hole - along * direction))
        # the handle lies in the mug's xz plane, so its hole's axis is the mug's y axis
        angle = np.degrees(np.arccos(min(1.0, abs(float(T[:3, 1] @ direction)))))
        return (
            f"with the handle's hole {1000 * off_axis:.0f} mm off the peg's axis "
            f"({1000 * (radius - PEG_RADIUS):.0f} mm clearance), {100 * along:.1f} cm along "
            f"the peg (goal {100 * HANG_AT:.0f}), its axis {angle:.0f} deg off the peg's"
        )

    def check_place(self, world: SimWorld, execution: ExecutionConfig) -> StageResult:
        linear, angular = settle(
            world, TARGET, execution.hang_check_s, execution.settle_limit_s, *HANG_SPEEDS
        )
        touching = world.touching(TARGET)
        if "table" in touching:
            return StageResult(False, "mug fell onto the table")
        if FIXTURE not in touching:
            return StageResult(False, "mug is not on the hanger")
        low, _ = world.aabb(TARGET)
        base_top = self.T_world_fixture[2, 3] + 0.012
        if low[2] < base_top + 0.002:
            return StageResult(False, "mug rests on the hanger's base, not on the peg")
        if linear > HANG_SPEEDS[0] or angular > HANG_SPEEDS[1]:
            return StageResult(False, f"mug still swinging ({angular:.2f} rad/s)")
        return StageResult(True)
