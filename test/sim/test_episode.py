"""Episodes: determinism, observations, failures that come back as results."""

import dataclasses

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from edf_ros.sim import Episode
from edf_ros.sim.episode import _with_place_notes
from edf_ros.sim.tasks.base import StageResult, gripper_frame

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")


def _state(episode):
    return np.stack([episode.world.body_pose(n) for n in sorted(episode.world.bodies)])


def test_same_seed_same_scene_bit_for_bit(ci_config):
    runs = []
    for _ in range(2):
        with Episode("mug", "full", 3, ci_config) as episode:
            cloud = episode.observe_scene()
            T = episode.expert_pick_pose("rim")
            result = episode.execute_pick(T)
            runs.append((_state(episode), cloud.xyz, cloud.rgb, T, result))
    (s0, x0, c0, t0, r0), (s1, x1, c1, t1, r1) = runs
    assert np.array_equal(s0, s1) and np.array_equal(x0, x1) and np.array_equal(c0, c1)
    assert np.array_equal(t0, t1) and r0 == r1
    with Episode("mug", "full", 4, ci_config) as other:
        assert not np.array_equal(other.world.object_pose("target"), runs[0][0][0])
        assert other.scene.target != Episode("mug", "full", 3, ci_config).scene.target


def test_scene_cloud_is_world_frame_cropped_with_the_table(ci_config):
    with Episode("bowl", "upright", 0, ci_config) as episode:
        cloud = episode.observe_scene()
    assert cloud.frame_id == "world" and len(cloud) > 1000
    lo, hi = np.array(ci_config.workspace_min), np.array(ci_config.workspace_max)
    assert (cloud.xyz >= lo - 1e-6).all() and (cloud.xyz <= hi + 1e-6).all()
    table = np.abs(cloud.xyz[:, 2]) < 0.003
    assert table.mean() > 0.5, "the table surface should be kept"
    # deprojection: table points lie on z = 0 within a couple of millimetres
    assert np.median(np.abs(cloud.xyz[table, 2])) < 0.002


def test_grasp_cloud_is_in_the_gripper_frame(ci_config):
    with Episode("bottle", "upright", 0, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("fixed"))
        cloud = episode.observe_grasp()
        T_gripper_object = np.linalg.inv(episode.gripper.pose()) @ episode.world.object_pose(
            "target"
        )
    assert cloud.frame_id == "gripper" and len(cloud) > 200
    assert np.abs(cloud.xyz).max() <= ci_config.cameras.grasp_crop_m + 1e-6
    # the bottle hangs along the approach axis (+z) from the fingertips
    assert T_gripper_object[2, 3] > 0.1
    assert (cloud.xyz[:, 2] > 0.05).sum() > 50


@pytest.mark.parametrize("task", ["bottle", "mug", "bowl"])
def test_grasp_cloud_shows_the_whole_held_object(ci_config, task):
    """Down to the base the object stands on: the place model needs to see it (a 0.15 m
    crop once cut off the bottom 4 cm of the unseen slim bottles held by the neck)."""
    with Episode(task, "instance", 100000, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        cloud = episode.observe_grasp()
        T_object_gripper = np.linalg.inv(episode.world.object_pose("target")) @ (
            episode.gripper.pose()
        )
    in_object = cloud.transformed(T_object_gripper).xyz
    assert in_object[:, 2].min() < 0.01, "the base of the held object is missing"


def _pose(xyz, R=None):
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0]) if R is None else R
    T[:3, 3] = xyz
    return T


@pytest.mark.parametrize(
    ("pose", "reason"),
    [
        (_pose([2.0, 0.0, 0.1]), "unreachable"),
        (_pose([0.0, 0.0, np.nan]), "invalid"),
        (_pose([0.0, 0.0, 0.1], R=np.diag([1.0, 1.0, -1.0])), "invalid"),
        (np.eye(3), "invalid"),
        ("not a pose", "invalid"),
        (_pose([0.2, 0.2, 0.085], R=np.eye(3)), "pre-grasp pose collides with table"),
    ],
)
def test_bad_pick_poses_fail_with_a_reason(ci_config, pose, reason):
    with Episode("mug", "upright", 0, ci_config) as episode:
        result = episode.execute_pick(pose)
        assert not result and reason in result.reason
        assert not episode.execute_place(_pose([0, 0, 0.3]))
        assert "no object held" in episode.place_result.reason


def test_grasp_pose_into_the_hanger_post_is_refused_by_the_planner_check(ci_config):
    with Episode("mug", "upright", 0, ci_config) as episode:
        T_fixture = episode.world.object_pose("fixture")
        post = T_fixture[:3, :3] @ np.array([-0.04, 0, 0.1]) + T_fixture[:3, 3]
        # fingers above and below the vertical post, approaching it sideways
        T = gripper_frame(post, np.array([0, 1.0, 0]), np.array([0, 0, 1.0]))
        before = _state(episode)
        assert episode.pick_precheck(T) == "grasp pose collides with fixture"
        np.testing.assert_array_equal(_state(episode), before)
        result = episode.execute_pick(T)
    assert not result and "collides with fixture" in result.reason


def test_grasp_pose_may_touch_only_the_target(ci_config):
    with Episode("mug", "upright", 0, ci_config) as episode:
        T = episode.expert_pick_pose("rim")
        assert episode.pick_precheck(T) == ""
        sunk = T.copy()
        sunk[2, 3] = -0.005  # fingertips through the mug's bottom into the table
        assert "grasp pose collides with table" in episode.pick_precheck(sunk)
        deep = T.copy()
        deep[:3, 3] += 0.06 * T[:3, 2]  # on along the approach: the palm meets the rim
        assert "sinks" in episode.pick_precheck(deep)


def test_missed_grasp_and_bad_place_fail_cleanly(ci_config):
    with Episode("bowl", "upright", 1, ci_config) as episode:
        result = episode.execute_pick(_pose([0.2, 0.2, 0.05]))  # empty table
        assert not result and "not in the gripper" in result.reason
        assert result.reason.endswith("the fingers hold nothing)")
    with Episode("bowl", "upright", 1, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        assert "unreachable" in episode.execute_place(_pose([0, 3.0, 0.3])).reason
    with Episode("bowl", "upright", 1, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        result = episode.execute_place(_pose([0.2, -0.2, 0.02]))  # down into the table
        assert not result and result.reason


def test_place_pose_must_keep_the_gripper_clear_of_the_scene(ci_config):
    with Episode("mug", "upright", 0, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        T = episode.expert_place_pose()
        assert episode.place_precheck(T) == ""
        low = T.copy()
        low[2, 3] = 0.005  # the gripper down at the table
        why = episode.place_precheck(low)
        assert why.startswith("place pose: gripper collides with") and "table" in why


def test_pick_checks_while_holding_refuse_without_dropping_the_object(ci_config):
    """The pick check opens the fingers; asked while an object is held (a mock robot sent
    pick candidates after its pick) it must refuse untried, not drop the object."""
    with Episode("mug", "upright", 0, ci_config) as episode:
        grasp = episode.expert_pick_pose("rim")
        assert episode.execute_pick(grasp)
        held = episode._held_in_gripper()
        assert episode.pick_precheck(grasp) == "already holding an object"
        assert episode.feasible_index("pick", [grasp]) is None
        episode.world.step(episode.world.steps_for(0.5))
        np.testing.assert_allclose(episode._held_in_gripper(), held, atol=1e-3)
        assert episode.execute_place(episode.expert_place_pose())


def _carry_slip_mm(ci_config, attach: bool) -> tuple[float, bool, bool]:
    """Pick a bottle with the demonstrator's grasp tilted 6 degrees about its x axis (the
    pads then meet the neck at points, as the model's grasps do), turn the gripper 100
    degrees and carry it 30 cm: how far the bottle moved in the grasp, whether it was
    attached, and whether it was still attached after the place released it."""
    execution = dataclasses.replace(ci_config.execution, attach_held_object=attach)
    with Episode("bottle", "upright", 3, dataclasses.replace(ci_config, execution=execution)) as e:
        T = e.expert_pick_pose(rng=np.random.default_rng(3))
        T[:3, :3] = T[:3, :3] @ Rotation.from_euler("x", 6, degrees=True).as_matrix()
        assert e.execute_pick(T)
        attached, held = e.gripper.attached, e._held_in_gripper()
        carried = e.gripper.pose()
        carried[:3, :3] = carried[:3, :3] @ Rotation.from_euler("z", 100, degrees=True).as_matrix()
        carried[0, 3] += 0.3
        assert e._move(carried, allowed=set(), check_contacts=False) is None
        slip = np.linalg.norm((np.linalg.inv(held) @ e._held_in_gripper())[:3, 3])
        e.execute_place(e.expert_place_pose())
        return 1000 * slip, attached, e.gripper.attached


def test_the_held_object_is_attached_for_the_carry_and_released_at_the_place(ci_config):
    slip_attached, attached, after_place = _carry_slip_mm(ci_config, attach=True)
    slip_free, not_attached, _ = _carry_slip_mm(ci_config, attach=False)
    assert attached and not after_place and not not_attached
    assert slip_attached < 6.0 < 10.0 < slip_free, (slip_attached, slip_free)


def test_a_failed_place_says_how_far_the_object_moved_in_the_grasp():
    observed = np.eye(4)
    before_final = np.eye(4)
    before_final[:3, 3] = [0.003, 0.0, 0.004]  # 5 mm while carried
    final = before_final.copy()
    final[:3, :3] = Rotation.from_euler("x", 30, degrees=True).as_matrix()
    final[:3, 3] += [0.0, 0.02, 0.0]  # 20 mm and 30 deg on the final approach
    grasps = [observed, before_final, final]
    result = _with_place_notes(StageResult(False, "mug fell onto the table"), grasps)
    assert result.reason == (
        "mug fell onto the table (in the grasp the object moved 5 mm, 0 deg while carried, "
        "20 mm, 30 deg on the final approach)"
    )
    assert _with_place_notes(StageResult(True), grasps) == StageResult(True)


def test_a_failed_place_says_where_the_pose_meant_to_put_the_object():
    grasps = [np.eye(4)] * 3
    result = _with_place_notes(StageResult(False, "object is tilted 88 deg"), grasps, "47 deg off")
    assert result.reason == (
        "object is tilted 88 deg (the place pose put the object 47 deg off; in the grasp the "
        "object moved 0 mm, 0 deg while carried, 0 mm, 0 deg on the final approach)"
    )
    refused = _with_place_notes(StageResult(False, "unreachable"), grasps[:1], "47 deg off")
    assert refused.reason == "unreachable (the place pose put the object 47 deg off)"


def _described(episode, T_world_object) -> list[float]:
    """The numbers in the task's description of where a pose puts the object."""
    words = episode.task.describe_place(episode.world, episode.scene.target, T_world_object)
    return [
        float(w.strip("(),")) for w in words.split() if w.strip("(),").lstrip("-")[:1].isdigit()
    ]


def test_the_demonstrators_place_is_described_as_the_goal(ci_config):
    with Episode("bottle", "upright", 0, ci_config) as episode:
        goal = episode.task.place_targets(episode.world, episode.scene.target)[0]
        tilt, offset_cm, height_mm = _described(episode, goal)
        assert (tilt, offset_cm, height_mm) == (0, 0.0, 5)
        tilted = goal.copy()
        tilted[:3, :3] = Rotation.from_euler("x", 40, degrees=True).as_matrix()
        tilted[:3, 3] += [0.03, 0.04, 0.02]
        assert _described(episode, tilted) == [40, 5.0, 25]
    with Episode("mug", "upright", 0, ci_config) as episode:
        for goal in episode.task.place_targets(episode.world, episode.scene.target):
            off_axis_mm, clearance_mm, along_cm, goal_cm, angle = _described(episode, goal)
            assert off_axis_mm == 0 and along_cm == goal_cm == 8 and angle == 0
            assert 3 <= clearance_mm <= 9
        root, direction = episode.task._peg()
        shifted = goal.copy()
        side = np.cross(direction, [0, 0, 1.0])
        shifted[:3, 3] += 0.02 * direction + 0.006 * side / np.linalg.norm(side)
        off_axis_mm, _, along_cm, _, angle = _described(episode, shifted)
        assert (off_axis_mm, along_cm, angle) == (6, 10.0, 0)


@pytest.mark.parametrize(("task", "drop_m"), [("bottle", 0.06), ("mug", 0.15)])
def test_place_pose_must_not_sink_the_held_object_into_the_scene(ci_config, task, drop_m):
    with Episode(task, "upright", 0, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        T = episode.expert_place_pose()
        before = episode.world.object_pose("target")
        assert episode.place_precheck(T) == ""
        # further down, the object (not the gripper) goes into the plate, hanger or table
        sunk = T.copy()
        sunk[2, 3] -= drop_m
        assert episode._place_collisions(sunk) == []
        why = episode.place_precheck(sunk)
        assert why.startswith("place pose: held object sinks into"), why
        # the check moved nothing: the object is still held where it was
        np.testing.assert_allclose(episode.world.object_pose("target"), before, atol=1e-9)
        placed = episode.execute_place(T)
        assert placed and placed.reason == ""
        # a success says where the pose put the object too: at the goal
        assert placed.detail.startswith(
            "0 deg off upright, 0.0 cm" if task == "bottle" else "with"
        )


@pytest.mark.slow
def test_a_twin_answers_for_the_episode_without_touching_it():
    """The demonstrator's place pose found in a twin is the episode's own, and asking the
    twin leaves the episode's physics bit for bit as it was."""

    def place(ask_twin: bool):
        with Episode("mug", "upright", 5) as episode:
            assert episode.execute_pick(episode.expert_pick_pose(rng=np.random.default_rng(5)))
            twin_pose = None
            if ask_twin:
                with episode.twin() as twin:
                    assert twin.holding and twin.gripper.attached
                    twin_pose = twin.expert_place_poses()[0]
            pose = episode.expert_place_pose()
            result = episode.execute_place(pose)
            return twin_pose, pose, episode.world.object_pose("target"), result.success

    twin_pose, pose, final, success = place(ask_twin=True)
    _, pose_alone, final_alone, success_alone = place(ask_twin=False)
    np.testing.assert_allclose(twin_pose, pose, atol=1e-6)
    assert np.array_equal(pose, pose_alone) and np.array_equal(final, final_alone)
    assert success == success_alone
