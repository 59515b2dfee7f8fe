"""The demonstration recorder (core, no ROS): parts captured one by one, checked, written."""

import numpy as np
import pytest

from edf_ros.demonstrations import DemoRecorder, RecorderConfig, RecordError, load_record
from edf_ros.geometry import PointCloud
from edf_ros.perception import PerceptionError

PICK = np.array([[1.0, 0, 0, 0.2], [0, -1, 0, 0.1], [0, 0, -1, 0.06], [0, 0, 0, 1]])
PLACE = np.array([[1.0, 0, 0, 0.0], [0, -1, 0, -0.1], [0, 0, -1, 0.08], [0, 0, 0, 1]])


def clouds(grasp_frame="gripper"):
    """A table with a block at (0.2, 0.1) to pick, the table alone to place on, and a
    block-sized grasp cloud below the gripper origin."""
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.25, 0.25, (3000, 2)), np.zeros(3000)]
    block = rng.uniform([0.18, 0.08, 0.0], [0.22, 0.12, 0.05], (400, 3))
    held = rng.uniform(-0.02, 0.02, (300, 3)) + [0, 0, 0.02]
    return (
        PointCloud(np.r_[table, block], None, "world"),
        PointCloud(held, None, grasp_frame),
        PointCloud(table, None, "world"),
    )


def capture_all(recorder, place=PLACE, grasp_frame="gripper"):
    scene_pick, grasp, scene_place = clouds(grasp_frame)
    recorder.capture_cloud("scene_pick", scene_pick)
    recorder.capture_pose("pick_pose", PICK, "world")
    recorder.capture_cloud("grasp", grasp)
    recorder.capture_cloud("scene_place", scene_place)
    recorder.capture_pose("place_pose", place, "world")


def test_a_captured_demonstration_is_written_under_the_next_free_name(tmp_path):
    recorder = DemoRecorder(RecorderConfig(task="block", out_dir=str(tmp_path / "demos")))
    assert recorder.missing == ["scene_pick", "pick_pose", "grasp", "scene_place", "place_pose"]
    capture_all(recorder)
    assert recorder.missing == []
    first = recorder.save()
    assert first.name == "demo_block_000000.npz"
    assert len(recorder.missing) == 5  # a save starts the next demonstration
    capture_all(recorder)
    assert recorder.save().name == "demo_block_000001.npz"
    record = load_record(first)
    assert record.task == "block" and record.meta["scenario"] == "recorded"
    np.testing.assert_allclose(record.pick_pose, PICK)
    np.testing.assert_allclose(record.place_pose, PLACE)
    # cropped to the workspace and voxelized at 4 mm, not the model's 1.7 cm
    assert 2000 < len(record.scene_pick) <= 3400 and record.scene_pick.xyz[:, 0].max() < 0.3


def test_missing_wrong_frame_and_inconsistent_parts_write_nothing(tmp_path):
    out = tmp_path / "demos"
    recorder = DemoRecorder(RecorderConfig(task="block", out_dir=str(out)))
    scene_pick, _, _ = clouds()
    recorder.capture_cloud("scene_pick", scene_pick)
    with pytest.raises(RecordError, match="not captured yet: pick_pose, grasp"):
        recorder.save()
    with pytest.raises(PerceptionError, match="expected 'world'"):
        recorder.capture_pose("pick_pose", PICK, "camera")
    with pytest.raises(PerceptionError, match="expected 'gripper'"):
        recorder.capture_cloud("grasp", PointCloud(np.zeros((50, 3)), None, "world"))
    with pytest.raises(ValueError, match="not a pose"):
        recorder.capture_pose("grasp", PICK, "world")
    far = PLACE.copy()
    far[:3, 3] = [0.0, -0.1, 0.5]  # the held object 40 cm above the table
    capture_all(recorder, place=far)
    with pytest.raises(RecordError, match="held object"):
        recorder.save()
    assert not out.exists()
    assert recorder.missing == []  # kept: the place pose can be captured again
    recorder.capture_pose("place_pose", PLACE, "world")
    assert recorder.save().exists()
    recorder.capture_cloud("scene_pick", scene_pick)
    recorder.discard()
    assert len(recorder.missing) == 5


def test_recorder_config_is_checked():
    with pytest.raises(ValueError, match="task"):
        RecorderConfig(task="")
    with pytest.raises(ValueError, match="max_gap_m"):
        RecorderConfig(max_gap_m=0.0)
    assert RecorderConfig().perception.scene_voxel_size_m == 0.004
