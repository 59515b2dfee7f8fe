"""One pick-and-place episode: the interface the evaluation runner and the mock robot use.

::

    episode = Episode("mug", "full", seed=3)
    scene = episode.observe_scene()                  # PointCloud, frame "world"
    pick = episode.execute_pick(T_world_gripper)     # StageResult(success, reason)
    grasp = episode.observe_grasp()                  # PointCloud, frame "gripper"
    scene = episode.observe_scene()                  # the scene at place time
    place = episode.execute_place(T_world_gripper)   # StageResult
    episode.close()

Poses are (4, 4) numpy transforms ``T_world_gripper`` of the gripper frame
documented in :mod:`edf_ros.sim.gripper`. Stages never raise on a bad pose:
invalid, unreachable or colliding poses come back as failed results with a
reason. ``expert_pick_pose()`` / ``expert_place_pose()`` give the scripted
demonstrator's answer for the current state.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from edf_ros.geometry import PointCloud
from edf_ros.sim.cameras import fuse, look_at_cameras
from edf_ros.sim.config import SimConfig
from edf_ros.sim.gripper import Gripper
from edf_ros.sim.scenarios import Scene, _park_pose, build_scene
from edf_ros.sim.tasks.base import DEMO_MODES, FIXTURE, TARGET, GraspCandidate, StageResult

__all__ = ["Episode"]

GOAL_TOLERANCE_M = 0.01
"""A motion that stops this close to its goal has arrived (an object pressed onto its
support stops the gripper a little short); ExecutionConfig.place_object_penetration_m
lets the planner accept place poses that sink the object as deep."""


def _translate(T: np.ndarray, offset_world: np.ndarray) -> np.ndarray:
    out = T.copy()
    out[:3, 3] = out[:3, 3] + offset_world
    return out


def _grasp_change(before: np.ndarray, after: np.ndarray) -> tuple[float, float]:
    """How far a held object moved in the grasp: (mm, degrees)."""
    turn = Rotation.from_matrix(before[:3, :3].T @ after[:3, :3]).magnitude()
    return 1000 * float(np.linalg.norm(after[:3, 3] - before[:3, 3])), float(np.degrees(turn))


def _with_place_notes(
    result: StageResult, grasps: list[np.ndarray], intent: str = ""
) -> StageResult:
    """A failed place's reason, with where the place pose meant to put the object
    (``intent``: the task's description of the pose with the grasp as observed) and how
    far the object moved in the grasp while carried and on the final approach
    (``grasps``: as observed, before the final approach, at the end). A place pose that
    sends the object into the fixture shows as a slide on the final approach; the grasp
    cloud the policy saw no longer matches after a slide while carried. A success is
    returned as it is."""
    if result.success:
        return result
    notes = [f"the place pose put the object {intent}"] if intent else []
    if len(grasps) >= 3:
        carried, final = _grasp_change(*grasps[:2]), _grasp_change(*grasps[1:3])
        notes.append(
            f"in the grasp the object moved {carried[0]:.0f} mm, {carried[1]:.0f} deg while "
            f"carried, {final[0]:.0f} mm, {final[1]:.0f} deg on the final approach"
        )
    return StageResult(False, f"{result.reason} ({'; '.join(notes)})") if notes else result


def _check_pose(T) -> str:
    """Why ``T`` is not a rigid transform, or an empty string."""
    try:
        T = np.asarray(T, dtype=np.float64)
    except (TypeError, ValueError):
        return "pose is not numeric"
    if T.shape != (4, 4):
        return f"pose must be a (4, 4) matrix, got shape {T.shape}"
    if not np.isfinite(T).all():
        return "pose contains NaN or infinite values"
    R = T[:3, :3]
    if np.abs(R.T @ R - np.eye(3)).max() > 1e-4 or np.linalg.det(R) < 0:
        return "pose rotation is not orthonormal with det +1"
    if np.abs(T[3] - [0, 0, 0, 1]).max() > 1e-9:
        return "pose last row must be [0, 0, 0, 1]"
    return ""


class Episode:
    """A scene of ``task`` in ``scenario`` built from ``seed``, and its two stages.

    Args:
        task: ``mug``, ``bowl`` or ``bottle``.
        scenario: ``upright``, ``pose``, ``instance``, ``distractor`` or ``full``.
        seed: the scene's seed; the same seed gives the same scene bit for bit.
        config: sim settings (cameras, gripper, execution); defaults if ``None``.
    """

    def __init__(self, task: str, scenario: str, seed: int, config: SimConfig | None = None):
        self.config = config or SimConfig()
        self.scene: Scene = build_scene(task, scenario, seed, self.config)
        self.world, self.gripper = self.scene.world, self.scene.gripper
        self.task = self.scene.task
        self.holding = False
        self.pick_result: StageResult | None = None
        self.place_result: StageResult | None = None

    def close(self) -> None:
        self.world.close()

    def twin(self) -> Episode:
        """A separate episode in this one's current state: the same seed's scene with every
        body where it is here, the gripper's pose and fingers copied, velocities zero, and
        the same holding flag. For queries that test poses by moving the gripper there and
        back (the demonstrator's choice of a pose) without touching this episode's physics,
        which teleporting back, or even pybullet's save and restore, perturbs in rounding.
        The caller closes it."""
        other = Episode(self.scene.task_name, self.scene.scenario, self.scene.seed, self.config)
        for name in self.world.bodies:
            if name != Gripper.NAME and name in other.world.bodies:
                other.world.set_object_pose(name, self.world.object_pose(name))
        other.gripper.copy_state(self.gripper)
        other.holding = self.holding
        if self.gripper.attached:
            other.gripper.attach(TARGET)
        return other

    def __enter__(self) -> Episode:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def target_tilt_deg(self) -> float:
        """The target's axis (its frame's z: a bottle's cap, a mug's or bowl's opening)
        from straight up now, degrees: 0 standing, 90 on its side, 180 upside down."""
        axis_z = float(self.world.object_pose(TARGET)[2, 2])
        return float(np.degrees(np.arccos(np.clip(axis_z, -1.0, 1.0))))

    # ------------------------------------------------------------ observations

    def observe_scene(self) -> PointCloud:
        """Fused scene cloud, world frame, cropped to the workspace (table included).

        The gripper is parked above the crop box while the cameras look.
        """
        cloud, _ = self.render_scene()
        return cloud

    def render_scene(self) -> tuple[PointCloud, list[np.ndarray]]:
        """The scene cloud and the cameras' RGB images ``(H, W, 3)`` uint8."""
        if not self.holding:
            self.gripper.teleport(_park_pose(self.config))
        cams = self.config.cameras
        centre = np.array([0.0, 0.0, 0.05])
        cameras = look_at_cameras(
            centre,
            cams.scene_distance_m,
            list(cams.scene_yaws_deg),
            [cams.scene_pitch_deg] * len(cams.scene_yaws_deg),
            cams.scene_width,
            cams.scene_height,
            cams.scene_fov_deg,
        )
        lo, hi = np.array(self.config.workspace_min), np.array(self.config.workspace_max)
        return fuse(self.world, cameras, lo, hi, cams.voxel_size_m)

    def observe_grasp(self) -> PointCloud:
        """Cloud of the gripper and what it holds, from 6 cameras around it, gripper frame."""
        cams = self.config.cameras
        T = self.gripper.pose()
        centre = T[:3, 3]
        yaws = [0, 60, 120, 180, 240, 300]
        pitches = [-45, 30, -45, 30, -45, 30]
        cameras = look_at_cameras(
            centre, cams.grasp_distance_m, yaws, pitches, cams.grasp_width, cams.grasp_height
        )
        half = np.full(3, cams.grasp_crop_m)
        cloud, _ = fuse(self.world, cameras, centre - half, centre + half, cams.voxel_size_m)
        return cloud.transformed(np.linalg.inv(T), frame_id="gripper")

    # ------------------------------------------------------------ stages

    def execute_pick(self, T_world_gripper: np.ndarray) -> StageResult:
        """Approach from the pre-grasp offset, close, lift, then judge the pick."""
        result = self._pick(T_world_gripper)
        if result:
            result = self._park_holding()
        self.pick_result = result
        return result

    def execute_place(self, T_world_gripper: np.ndarray) -> StageResult:
        """Carry the held object to the place pose via the pre-place pose, open, retreat, judge."""
        if not self.holding:
            result = StageResult(False, "no object held (the pick failed or did not run)")
        else:
            result = self._place(T_world_gripper)
        self.place_result = result
        return result

    # ------------------------------------------------------------ the expert

    def expert_pick_pose(
        self, mode: str = "rim", rng: np.random.Generator | None = None
    ) -> np.ndarray | None:
        """The demonstrator's grasp for the target as it lies now, or ``None`` if none is free.

        Args:
            mode: ``fixed`` (always the same spot: low-variance unimodal), ``rim``
                (anywhere on the rim: diverse, consistent), ``rim_or_handle``
                (rim or handle: diverse, inconsistent).
            rng: chooses among the feasible grasps (``fixed`` ignores it).
        """
        rng = rng or np.random.default_rng(self.scene.seed)
        feasible = self._feasible_grasps(mode)
        if not feasible:
            return None
        if mode == "fixed":
            return min(feasible, key=lambda item: item[0])[2]
        if mode == "rim_or_handle":
            labels = sorted({c.label for _, c, _ in feasible})
            label = labels[int(rng.integers(len(labels)))]
            feasible = [f for f in feasible if f[1].label == label]
        good = sorted(feasible, key=lambda item: item[0])[: max(1, len(feasible) // 2 + 1)]
        return good[int(rng.integers(len(good)))][2]

    def expert_pick_poses(self, mode: str = "rim") -> list[np.ndarray]:
        """Every feasible demonstrator grasp of the target as it lies now, preferred first
        (:meth:`expert_pick_pose` draws from the better half)."""
        return [T for _, _, T in sorted(self._feasible_grasps(mode), key=lambda f: f[0])]

    def _feasible_grasps(self, mode: str) -> list[tuple[float, GraspCandidate, np.ndarray]]:
        """(preference score, candidate, gripper pose) of each feasible grasp, unsorted."""
        if mode not in DEMO_MODES:
            raise ValueError(f"unknown demonstration mode {mode!r}; choose from {DEMO_MODES}")
        T_object = self.world.object_pose(TARGET)
        feasible = []
        for candidate in self.task.grasp_candidates(self.scene.target, mode):
            T = T_object @ candidate.T_object_gripper
            if self._grasp_feasible(T):
                # prefer grasps from above: lower palms hit the table and the support
                score = candidate.preference + 2.0 * (1.0 + T[2, 2])
                feasible.append((score, candidate, T))
        return feasible

    def expert_place_pose(self) -> np.ndarray | None:
        """Gripper pose that puts the held object at the task's goal, or ``None``."""
        poses = self.expert_place_poses()
        return poses[0] if poses else None

    def expert_place_poses(self) -> list[np.ndarray]:
        """Every feasible gripper pose that puts the held object at one of the task's goal
        poses (a plate's at several yaws), the one the demonstrator takes first: the least
        turn from the gripper's pose, approach pointing down. Empty when nothing is held."""
        if not self.holding:
            return []
        T_gripper, T_gripper_object = self.gripper.pose(), self._held_in_gripper()
        scored = []
        for T_goal in self.task.place_targets(self.world, self.scene.target):
            T = T_goal @ np.linalg.inv(T_gripper_object)
            if not self._reachable(T) or self._place_collisions(T):
                continue
            angle = np.linalg.norm(
                Rotation.from_matrix(T[:3, :3].T @ T_gripper[:3, :3]).as_rotvec()
            )
            scored.append((angle - 3.0 * (-T[2, 2]), len(scored), T))  # down is easiest
        return [T for _, _, T in sorted(scored, key=lambda item: item[:2])]

    # ------------------------------------------------------------ internals

    def _reachable(self, T: np.ndarray) -> bool:
        lo, hi = self.config.execution.reach_min, self.config.execution.reach_max
        return bool(np.all(T[:3, 3] >= lo) and np.all(T[:3, 3] <= hi))

    def _grasp_feasible(self, T: np.ndarray) -> bool:
        ex = self.config.execution
        pre = T @ np.array(
            [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -ex.pregrasp_offset_m], [0, 0, 0, 1]]
        )
        if not (self._reachable(T) and self._reachable(pre)):
            return False
        saved = self.gripper.pose()
        try:
            self.gripper.teleport(pre)
            if any(d < 0.002 for d in self._clearances().values()):
                return False
            self.gripper.teleport(T)
            clear = self._clearances()
            return (
                all(d > 0.002 for name, d in clear.items() if name != TARGET)
                and clear.get(TARGET, 1.0) > -0.001
            )
        finally:
            self.gripper.teleport(saved)

    def _place_collisions(self, T: np.ndarray) -> list[str]:
        """What the gripper (not the held object) hits at ``T`` or on its retreat from it.

        (A mug hangs with its axis about horizontal, so the gripper holding its rim
        points sideways and, on one of the two sides, its palm sat on the scene.)
        """
        saved = self.gripper.pose()
        hits = set()
        try:
            for pose in (T, self._retreat_pose(T)):
                self.gripper.teleport(pose)
                hits |= {n for n, d in self._clearances().items() if n != TARGET and d < 0.002}
            return sorted(hits)
        finally:
            self.gripper.teleport(saved)

    def _held_object_penetrations(self, T: np.ndarray) -> dict[str, float]:
        """Bodies the held object, carried to ``T`` in its grasp, sinks into deeper than
        the allowed depth (name: depth, metres); empty when nothing is held."""
        if not self.holding:
            return {}
        client, body = self.world.client, self.world.bodies[TARGET]
        saved, velocity = self.world.object_pose(TARGET), client.getBaseVelocity(body)
        T_gripper_object = self._held_in_gripper()
        allowed = self.config.execution.place_object_penetration_m
        try:
            self.world.set_object_pose(TARGET, np.asarray(T, dtype=np.float64) @ T_gripper_object)
            client.performCollisionDetection()
            distances = self.world.penetrations(body, margin_m=0.0)
            # the fingers hold it (the gripper itself is checked by _place_collisions)
            return {n: -d for n, d in distances.items() if -d > allowed and n != self.gripper.NAME}
        finally:
            self.world.set_object_pose(TARGET, saved)
            client.resetBaseVelocity(body, *velocity)
            # contact queries (fingers_touch) must not see the trial pose's contacts
            client.performCollisionDetection()

    def _retreat_pose(self, T: np.ndarray) -> np.ndarray:
        retreat = T.copy()
        retreat[:3, 3] -= self.config.execution.retreat_m * T[:3, 2]
        return retreat

    def _clearances(self) -> dict[str, float]:
        self.world.client.performCollisionDetection()
        return self.world.penetrations(self.gripper.body, margin_m=0.01)

    def pick_precheck(self, T_world_gripper: np.ndarray) -> str:
        """Why a pick would be refused before any motion, or '' if it would start.

        The checks a motion planner makes on a candidate: a valid pose, inside the
        reach box, the open gripper at the grasp pose touching nothing but the target
        (the allowed collision of a pick), a collision-free pre-grasp pose. Nothing
        moves (the gripper is put back), so a caller can walk a ranked list and execute
        the first that passes. While an object is held every pick is refused untried:
        the check opens the fingers, which would drop it.
        """
        if self.holding:
            return "already holding an object"
        saved = self.gripper.pose()
        try:
            return self._pick_precheck(T_world_gripper)
        finally:
            self.gripper.teleport(saved)

    def place_precheck(self, T_world_gripper: np.ndarray) -> str:
        """Why a place would be refused before any motion, or ''.

        The planner's checks: a valid pose, inside the reach box (with its pre-place
        pose), the gripper clear of the scene at the place pose and on its retreat,
        and the held object, carried there in its current grasp, sunk no deeper than
        ``place_object_penetration_m`` into any body (it may touch: it is being put
        somewhere). Nothing moves.
        """
        why = _check_pose(T_world_gripper)
        if why:
            return f"invalid place pose: {why}"
        T = np.asarray(T_world_gripper, dtype=np.float64)
        pre = _translate(
            T, self.task.preplace_offset(self.world, self.config.execution.preplace_offset_m)
        )
        if not self._reachable(T) or not self._reachable(pre):
            return "unreachable: place pose outside the gripper's reach box"
        hits = self._place_collisions(T)
        if hits:
            return f"place pose: gripper collides with {', '.join(hits)}"
        sunk = self._held_object_penetrations(T)
        if sunk:
            depths = ", ".join(f"{name} {depth:.3f} m" for name, depth in sorted(sunk.items()))
            return f"place pose: held object sinks into {depths}"
        return ""

    def feasible_index(self, stage: str, poses) -> int | None:
        """Index of the best-ranked of ``poses`` the robot's planner accepts for ``stage``
        (its precheck returns ''), as in the paper ("the lowest-energy feasible pose");
        None if it accepts none."""
        check = self.pick_precheck if stage == "pick" else self.place_precheck
        return next((i for i, pose in enumerate(poses) if not check(pose)), None)

    def _pick_precheck(self, T) -> str:
        """As :meth:`pick_precheck`, but leaves the open gripper at the pre-grasp pose."""
        why = _check_pose(T)
        if why:
            return f"invalid pick pose: {why}"
        T = np.asarray(T, dtype=np.float64)
        pre = T.copy()
        pre[:3, 3] -= self.config.execution.pregrasp_offset_m * T[:3, 2]
        if not self._reachable(T) or not self._reachable(pre):
            return "unreachable: pick pose outside the gripper's reach box"
        self.gripper.set_opening(self.config.gripper.max_opening_m)
        # the grasp pose itself may touch only the target (a planner's allowed collision)
        self.gripper.teleport(T)
        clearances = self._clearances()
        hits = {n: d for n, d in clearances.items() if d < 0 and n != TARGET}
        if hits:
            return f"grasp pose collides with {', '.join(sorted(hits))}"
        sunk = -clearances.get(TARGET, 0.0)
        if sunk > self.config.execution.grasp_target_penetration_m:
            return f"grasp pose sinks {sunk:.3f} m into the target"
        self.gripper.teleport(pre)
        hits = {n: d for n, d in self._clearances().items() if d < 0}
        if hits:
            return f"pre-grasp pose collides with {', '.join(sorted(hits))}"
        return ""

    def _pick(self, T) -> StageResult:
        if self.pick_result is not None:
            return StageResult(False, "pick already executed in this episode")
        start_z = self.world.object_pose(TARGET)[2, 3]
        why = self._pick_precheck(T)
        if why:
            return StageResult(False, why)
        T = np.asarray(T, dtype=np.float64)
        ex = self.config.execution
        failure = self._move(T, allowed={TARGET})
        if failure is not None:
            return failure
        self.gripper.set_opening(0.0)
        self.world.step(self.world.steps_for(0.5))
        lifted = _translate(T, np.array([0, 0, ex.lift_height_m]))
        failure = self._move(lifted, allowed={TARGET}, check_contacts=False)
        if failure is not None:
            return failure
        self.world.step(self.world.steps_for(0.3))
        rise = self.world.object_pose(TARGET)[2, 3] - start_z
        if self.gripper.fingers_touch(TARGET) == 0:
            held = ", ".join(self._held_instead()) or "nothing"
            return StageResult(
                False,
                f"object not in the gripper after the lift (rose {rise:.3f} m; "
                f"the fingers hold {held})",
            )
        if rise < ex.pick_success_rise_m:
            return StageResult(False, f"object rose only {rise:.3f} m")
        self.holding = True
        return StageResult(True)

    def _held_instead(self) -> list[str]:
        """What the fingers closed on when they missed the target (distractors by kind)."""
        names = (n for n in self.world.bodies if n not in (TARGET, self.gripper.NAME))
        touched = {n for n in names if self.gripper.fingers_touch(n)}
        return sorted({"a distractor" if n in self.scene.distractors else n for n in touched})

    def _park_holding(self) -> StageResult:
        """Carry the grasped object up to the observation height (off the scene cameras)."""
        T = self.gripper.pose()
        T[:3, 3] = [T[0, 3] * 0.3, T[1, 3] * 0.3, self.config.execution.observe_height_m]
        self._move(T, allowed=set(), check_contacts=False)
        self.world.step(self.world.steps_for(0.2))
        if self.gripper.fingers_touch(TARGET) == 0:
            self.holding = False
            return StageResult(False, "object slipped out of the gripper while carried")
        if self.config.execution.attach_held_object:
            self.gripper.attach(TARGET)  # the grasp observed is the grasp carried
        return StageResult(True)

    def _place(self, T) -> StageResult:
        held = self._held_in_gripper()  # as observed, when the policy chose T
        intent = ""
        if not _check_pose(T):  # a rigid pose: where it puts the object is defined
            T = np.asarray(T, dtype=np.float64)
            intent = self.task.describe_place(self.world, self.scene.target, T @ held)
        return dataclasses.replace(self._carry_and_release(T, held, intent), detail=intent)

    def _carry_and_release(self, T, held: np.ndarray, intent: str) -> StageResult:
        grasps = [held]  # then before the final approach, then at the end
        why = self.place_precheck(T)
        if why:
            return _with_place_notes(StageResult(False, why), grasps, intent)
        ex = self.config.execution
        pre = _translate(T, self.task.preplace_offset(self.world, ex.preplace_offset_m))
        above = pre.copy()
        above[2, 3] = max(pre[2, 3], self.config.execution.observe_height_m - 0.2)
        for goal in (above, pre, T):
            if goal is T:
                grasps.append(self._held_in_gripper())
            failure = self._move(goal, allowed={TARGET})
            if failure is not None:
                return _with_place_notes(failure, grasps + [self._held_in_gripper()], intent)
        grasps.append(self._held_in_gripper())
        self.gripper.detach()
        self.gripper.set_opening(self.config.gripper.max_opening_m)
        self.world.step(self.world.steps_for(0.4))
        self.holding = False
        retreat = self._retreat_pose(T)
        failure = self._move(retreat, allowed={TARGET, FIXTURE}, check_contacts=False)
        self.gripper.teleport(_park_pose(self.config))  # "with the gripper away"
        if failure is not None:
            return StageResult(False, f"retreat after release failed: {failure.reason}")
        return _with_place_notes(self.task.check_place(self.world, ex), grasps, intent)

    def _held_in_gripper(self) -> np.ndarray:
        """``T_gripper_object`` now (a read: nothing moves)."""
        return np.linalg.inv(self.gripper.pose()) @ self.world.object_pose(TARGET)

    def _move(
        self, goal: np.ndarray, allowed: set[str], check_contacts: bool = True
    ) -> StageResult | None:
        """Drive the gripper along a straight line to ``goal``; a failure result or None."""
        g: Gripper = self.gripper
        start = g.pose()
        distance = np.linalg.norm(goal[:3, 3] - start[:3, 3])
        rotations = Rotation.from_matrix(np.stack([start[:3, :3], goal[:3, :3]]))
        angle = np.linalg.norm((rotations[0].inv() * rotations[1]).as_rotvec())
        duration = max(distance / g.config.speed_m_s, angle / g.config.angular_speed_rad_s, 0.05)
        n = self.world.steps_for(duration)
        fractions = np.arange(1, n + 1) / n
        quaternions = Slerp([0.0, 1.0], rotations)(fractions).as_quat()
        positions = (1 - fractions)[:, None] * start[:3, 3] + fractions[:, None] * goal[:3, 3]
        ignore = allowed | {Gripper.NAME}
        force_limit = self.config.execution.collision_force_n
        client, force = self.world.client, g.config.move_force_n
        for position, quaternion in zip(positions.tolist(), quaternions.tolist(), strict=True):
            client.changeConstraint(
                g.constraint, position, jointChildFrameOrientation=quaternion, maxForce=force
            )
            self.world.step()
            if check_contacts:
                for point in client.getContactPoints(bodyA=g.body):
                    name = self.world.name_of(point[2])
                    if name not in ignore and point[9] > force_limit:
                        return StageResult(False, f"gripper collided with {name}")
        self.world.step(self.world.steps_for(0.1))
        error = np.linalg.norm(g.pose()[:3, 3] - goal[:3, 3])
        if error > GOAL_TOLERANCE_M:
            return StageResult(False, f"motion blocked {error:.3f} m short of its goal")
        return None
