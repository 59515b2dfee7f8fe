"""Configuration of the simulated world (defaults in ``config/sim.yaml``)."""

from __future__ import annotations

from dataclasses import dataclass, field

from edf_ros.sim.gripper import GripperConfig

__all__ = ["CameraRig", "ExecutionConfig", "SimConfig"]

SCENARIOS = ("upright", "pose", "instance", "distractor", "full")
TASKS = ("mug", "bowl", "bottle")


@dataclass(frozen=True)
class CameraRig:
    """Scene and grasp cameras.

    Attributes:
        scene_width: scene image width, pixels (paper: 480).
        scene_height: scene image height, pixels (paper: 360).
        scene_fov_deg: vertical field of view of the scene cameras.
        scene_distance_m: distance from the scene cameras to the workspace centre.
        scene_pitch_deg: pitch of the scene cameras (negative looks down).
        scene_yaws_deg: one yaw per scene camera (the paper used three).
        grasp_width: grasp-camera image width, pixels.
        grasp_height: grasp-camera image height, pixels.
        grasp_distance_m: distance from the grasp cameras to the gripper origin.
        grasp_crop_m: half size of the cube around the gripper origin kept in the grasp cloud.
        voxel_size_m: voxel edge the fused clouds are downsampled to (0 keeps every pixel).
    """

    scene_width: int = 480
    scene_height: int = 360
    scene_fov_deg: float = 60.0
    scene_distance_m: float = 0.75
    scene_pitch_deg: float = -60.0
    scene_yaws_deg: tuple[float, ...] = (0.0, 120.0, 240.0)
    grasp_width: int = 240
    grasp_height: int = 180
    # A bottle held by its neck hangs 20 cm below the gripper origin: a 0.15 m crop cut
    # off its bottom 4 cm, and at 0.3 m a 60 deg view reaches only 17 cm from the centre,
    # so the place model never saw where the bottle stands.
    grasp_distance_m: float = 0.4
    grasp_crop_m: float = 0.25
    voxel_size_m: float = 0.004

    def __post_init__(self) -> None:
        for name in ("scene_width", "scene_height", "grasp_width", "grasp_height"):
            if not 8 <= getattr(self, name) <= 4096:
                raise ValueError(f"{name} must be in [8, 4096] pixels, got {getattr(self, name)}")
        if not self.scene_yaws_deg:
            raise ValueError("scene_yaws_deg needs at least one camera")
        if not (0 < self.scene_fov_deg < 170 and self.scene_distance_m > 0):
            raise ValueError("scene_fov_deg must be in (0, 170) and scene_distance_m > 0")
        if self.grasp_distance_m <= 0 or self.grasp_crop_m <= 0 or self.voxel_size_m < 0:
            raise ValueError("grasp distances must be > 0 and voxel_size_m >= 0")


@dataclass(frozen=True)
class ExecutionConfig:
    """How picks and places are executed and judged.

    Attributes:
        pregrasp_offset_m: distance behind the grasp pose (along -approach) the approach starts.
        lift_height_m: how far the gripper lifts (world +z) after closing.
        pick_success_rise_m: the object must have risen at least this much after the lift.
        preplace_offset_m: distance from the place pose the final place motion starts.
        retreat_m: distance the open gripper backs off along -approach after releasing.
        hang_check_s: simulated time the mug must keep hanging with the gripper away
            (then, if it still swings, until it comes to rest).
        rest_check_s: simulated time bowls and bottles settle before the upright check
            (then, if still moving, until they come to rest).
        settle_limit_s: the longest a place check waits for the placed object to come to
            rest; one still moving then fails (at or below ``rest_check_s`` or
            ``hang_check_s``, the check reads the speed once, at that time). A bottle set
            down a few degrees off upright rocks for 1-2 s before it stands.
        upright_tolerance_deg: largest tilt of a placed bowl or bottle counted upright.
        collision_force_n: gripper contact force with a non-target body counted a collision.
        reach_min: (3,) lower corner of the box the gripper origin must stay in, world, metres.
        reach_max: (3,) upper corner of that box.
        observe_height_m: height the gripper parks at to observe the grasp and the scene.
        grasp_target_penetration_m: deepest the open gripper may sink into the target at
            the grasp pose and still pass the planner's check (finger pads may brush it).
        place_object_penetration_m: deepest the held object may sink into the scene at
            the place pose and still pass the planner's check. A planner checks the
            attached object as well as the arm (MoveIt's attached collision objects); the
            object is being put down, so it may touch and sink as deep as a place motion
            may stop short of its goal and still count as arrived (1 cm).
        attach_held_object: once a pick has carried the object to the observation pose,
            fix it to the gripper until the place releases it, as the paper's simulator
            does (it attaches the object with a fixed constraint once both fingers touch
            it). The fingers here are rigid boxes: a grasp a few degrees off a bottle
            neck's axis touches it at two points, and the bottle pivoted 2-6 cm in the
            carry to the place, where a real gripper's compliant pads hold it. The pick
            is judged before, and the grasp cloud observed at that pose, so only the
            carry changes. False: friction alone holds the object.
    """

    pregrasp_offset_m: float = 0.08
    lift_height_m: float = 0.15
    pick_success_rise_m: float = 0.08
    preplace_offset_m: float = 0.08
    retreat_m: float = 0.1
    hang_check_s: float = 2.0
    rest_check_s: float = 1.0
    settle_limit_s: float = 5.0
    upright_tolerance_deg: float = 15.0
    collision_force_n: float = 20.0
    reach_min: tuple[float, float, float] = (-0.5, -0.5, -0.01)
    reach_max: tuple[float, float, float] = (0.5, 0.5, 0.9)
    observe_height_m: float = 0.75
    grasp_target_penetration_m: float = 0.005
    place_object_penetration_m: float = 0.01
    attach_held_object: bool = True

    def __post_init__(self) -> None:
        positive = (
            "pregrasp_offset_m",
            "lift_height_m",
            "pick_success_rise_m",
            "preplace_offset_m",
            "retreat_m",
            "hang_check_s",
            "rest_check_s",
            "settle_limit_s",
            "upright_tolerance_deg",
            "collision_force_n",
            "grasp_target_penetration_m",
            "place_object_penetration_m",
        )
        for name in positive:
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if len(self.reach_min) != 3 or len(self.reach_max) != 3:
            raise ValueError("reach_min and reach_max need three values")
        if any(lo >= hi for lo, hi in zip(self.reach_min, self.reach_max, strict=True)):
            raise ValueError(f"reach box is empty: {self.reach_min} .. {self.reach_max}")
        if self.pick_success_rise_m > self.lift_height_m:
            raise ValueError("pick_success_rise_m cannot exceed lift_height_m")


@dataclass(frozen=True)
class SimConfig:
    """Everything that shapes an episode except the task, scenario and seed.

    Attributes:
        cameras: scene and grasp cameras.
        gripper: gripper geometry and strength.
        execution: motion and success-check settings.
        workspace_min: (3,) lower corner of the scene-cloud crop box, world, metres
            (slightly below the table top, so the table surface is kept).
        workspace_max: (3,) upper corner of the crop box.
        n_distractors: distractors placed near the target in distractor scenarios.
        fixture_position_jitter_m: hanger/plate position randomisation (+/-, per axis).
        fixture_yaw_jitter_deg: hanger/plate yaw randomisation (+/-).
        distractor_meshes: extra OBJ/STL files for the distractor pool, each ``path:scale``.
        cache_dir: where built meshes and decompositions are cached ("" =
            ``$EDF_ROS_CACHE`` or ``~/.cache/edf_ros``).
    """

    cameras: CameraRig = field(default_factory=CameraRig)
    gripper: GripperConfig = field(default_factory=GripperConfig)
    execution: ExecutionConfig = field(default_factory=ExecutionConfig)
    workspace_min: tuple[float, float, float] = (-0.3, -0.3, -0.005)
    workspace_max: tuple[float, float, float] = (0.3, 0.3, 0.4)
    n_distractors: int = 4
    fixture_position_jitter_m: float = 0.05
    fixture_yaw_jitter_deg: float = 22.5
    distractor_meshes: tuple[str, ...] = ()
    cache_dir: str = ""

    def __post_init__(self) -> None:
        if len(self.workspace_min) != 3 or len(self.workspace_max) != 3:
            raise ValueError("workspace_min and workspace_max need three values")
        if any(lo >= hi for lo, hi in zip(self.workspace_min, self.workspace_max, strict=True)):
            raise ValueError(
                f"workspace box is empty: {self.workspace_min} .. {self.workspace_max}"
            )
        # the grasp cloud's crop cube, around the parked gripper, must not reach the scene
        if self.workspace_max[2] >= self.execution.observe_height_m - self.cameras.grasp_crop_m:
            raise ValueError(
                "workspace_max z must stay cameras.grasp_crop_m below execution.observe_height_m"
            )
        if not 0 <= self.n_distractors <= 8:
            raise ValueError(f"n_distractors must be in [0, 8], got {self.n_distractors}")
        if self.fixture_position_jitter_m < 0 or not 0 <= self.fixture_yaw_jitter_deg <= 180:
            raise ValueError("fixture jitters must be >= 0 (yaw at most 180 deg)")
        for spec in self.distractor_meshes:
            path, _, scale = spec.rpartition(":")
            if not path or not _is_positive_float(scale):
                raise ValueError(f"distractor_meshes entry {spec!r} must be 'path:scale'")


def _is_positive_float(text: str) -> bool:
    try:
        return float(text) > 0
    except ValueError:
        return False
