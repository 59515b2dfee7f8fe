"""What every task shares: stage results, the task interface, grasp-frame helpers."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from edf_ros.sim.config import ExecutionConfig
from edf_ros.sim.objects import ShapeParams
from edf_ros.sim.world import SimWorld

__all__ = [
    "DEMO_MODES",
    "GraspCandidate",
    "StageResult",
    "Task",
    "gripper_frame",
    "settle",
    "tilt_deg",
]

# low-variance unimodal, diverse but consistent, diverse and inconsistent (paper, Sec. 5)
DEMO_MODES = ("fixed", "rim", "rim_or_handle")
TARGET = "target"
FIXTURE = "fixture"
# at most these speeds (m/s, rad/s) a placed bowl or bottle is at rest
REST_SPEEDS = (0.02, 0.5)


@dataclass(frozen=True)
class StageResult:
    """Outcome of a pick or place stage.

    Attributes:
        success: whether the stage succeeded.
        reason: why it failed (empty on success), for logs and reports.
        detail: a place's pose described against the fixture's goal with the grasp as
            observed (:meth:`Task.describe_place`), success or not; '' if not known.
    """

    success: bool
    reason: str = ""
    detail: str = ""

    def __bool__(self) -> bool:
        return self.success


@dataclass(frozen=True)
class GraspCandidate:
    """A grasp in the object frame.

    Attributes:
        T_object_gripper: (4, 4) gripper pose in the object frame.
        label: which family it belongs to (``rim``, ``handle``, ``cap``, ``neck``).
        preference: smaller is preferred by the ``fixed`` mode (distance from its spot).
    """

    T_object_gripper: np.ndarray
    label: str
    preference: float


def gripper_frame(origin: np.ndarray, approach: np.ndarray, closing: np.ndarray) -> np.ndarray:
    """(4, 4) gripper pose with ``+z = approach`` and ``+y`` the closing axis (orthogonalised)."""
    z = approach / np.linalg.norm(approach)
    y = closing - np.dot(closing, z) * z
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = np.cross(y, z), y, z, origin
    return T


def tilt_deg(T_world_object: np.ndarray) -> float:
    """Angle between the object's axis (+z) and the world's up axis."""
    return float(np.degrees(np.arccos(np.clip(T_world_object[2, 2], -1.0, 1.0))))


def rim_grasps(
    rim_radius: float, rim_height: float, depth_m: float, preferred_angle: float
) -> list[GraspCandidate]:
    """Grasps straddling a circular rim, every 30 deg, straight down or tilted outwards 25 deg."""
    out = []
    for phi in np.radians(np.arange(0, 360, 30)):
        radial = np.array([np.cos(phi), np.sin(phi), 0.0])
        rim_point = rim_radius * radial + np.array([0, 0, rim_height])
        for tilt in (0.0, np.radians(25)):
            approach = -np.cos(tilt) * np.array([0, 0, 1.0]) - np.sin(tilt) * radial
            T = gripper_frame(rim_point + depth_m * approach, approach, radial)
            gap = abs((phi - preferred_angle + np.pi) % (2 * np.pi) - np.pi)
            out.append(GraspCandidate(T, "rim", gap + tilt))
    return out


class Task(ABC):
    """One pick-and-place task: its fixture, grasps, place targets and success check."""

    name: str = ""

    @abstractmethod
    def build_fixture(
        self, world: SimWorld, T_world_fixture: np.ndarray, rng: np.random.Generator, cache_dir
    ) -> dict:
        """Add the static fixture (registered as ``fixture``); returns its parameters."""

    @abstractmethod
    def grasp_candidates(self, params: ShapeParams, mode: str) -> list[GraspCandidate]:
        """Candidate grasps on the target, object frame, for a demonstration mode."""

    @abstractmethod
    def place_targets(self, world: SimWorld, params: ShapeParams) -> list[np.ndarray]:
        """Candidate ``T_world_object`` goals for the held object, best first."""

    @abstractmethod
    def preplace_offset(self, world: SimWorld, distance_m: float) -> np.ndarray:
        """(3,) world-frame offset of the pre-place pose from the place pose."""

    @abstractmethod
    def check_place(self, world: SimWorld, execution: ExecutionConfig) -> StageResult:
        """After release with the gripper away: simulate and judge the placement."""

    def describe_place(self, world: SimWorld, params: ShapeParams, T_world_object) -> str:
        """Where ``T_world_object`` puts the held object against the fixture's goal, in
        words ('' if the task has no measure): an evaluation report says where each place
        pose meant to put the object, so a poor choice shows apart from a poor execution."""
        return ""

    def lying_probability(self) -> float:
        """Chance the target starts lying on its side in ``pose`` scenarios."""
        return 0.7


# a settling check reads the object's speed this often, and calls it at rest only when
# two reads in a row are slow: one read can fall on a still moment (the turn of a rocking
# object, a mug that stops on the peg and then slides off)
SETTLE_READ_S = 0.1


def settle(
    world: SimWorld,
    name: str,
    minimum_s: float,
    limit_s: float,
    max_linear: float,
    max_angular: float,
) -> tuple[float, float]:
    """Simulate for ``minimum_s``, then on until ``name`` is at rest (speeds at most
    ``max_linear`` m/s and ``max_angular`` rad/s at two reads in a row) or ``limit_s`` has
    passed: a check judges where the object comes to rest, not where it is passing at a
    fixed time. Returns its last (linear, angular) speeds."""
    world.step(world.steps_for(minimum_s))
    elapsed, speeds = minimum_s, world.velocity(name)
    still = speeds[0] <= max_linear and speeds[1] <= max_angular
    while elapsed < limit_s:
        world.step(world.steps_for(SETTLE_READ_S))
        elapsed += SETTLE_READ_S
        speeds = world.velocity(name)
        was_still, still = still, speeds[0] <= max_linear and speeds[1] <= max_angular
        if was_still and still:
            break
    return speeds


def check_rest_on_fixture(
    world: SimWorld, execution: ExecutionConfig, fixture_radius: float
) -> StageResult:
    """Bowl/bottle check: once the object has come to rest (at least ``rest_check_s``, at
    most ``settle_limit_s``), it must rest upright on the plate."""
    linear, angular = settle(
        world, TARGET, execution.rest_check_s, execution.settle_limit_s, *REST_SPEEDS
    )
    T = world.object_pose(TARGET)
    touching = world.touching(TARGET)
    if "table" in touching:
        return StageResult(False, "object touches the table, not resting on the plate")
    if FIXTURE not in touching:
        return StageResult(False, "object is not on the plate")
    tilt = tilt_deg(T)
    if tilt > execution.upright_tolerance_deg:
        return StageResult(False, f"object is tilted {tilt:.0f} deg (not upright)")
    offset = np.linalg.norm(T[:2, 3] - world.object_pose(FIXTURE)[:2, 3])
    if offset > fixture_radius:
        return StageResult(False, f"object centre {offset:.3f} m from the plate centre")
    if linear > REST_SPEEDS[0] or angular > REST_SPEEDS[1]:
        return StageResult(False, f"object still moving ({linear:.3f} m/s)")
    return StageResult(True)
