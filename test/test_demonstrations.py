"""The demonstration recorder (core, no ROS): parts captured one by one, checked, written."""

import numpy as np
import pytest

from edf_ros.demonstrations import DemoRecorder, RecorderConfig, RecordError, load_record
from edf_ros.geometry import PointCloud
from edf_ros.perception import PerceptionError


def capture_all(recorder, demo, place=None):
    for part in ("scene_pick", "grasp", "scene_place"):
        recorder.capture_cloud(part, demo[part])
    recorder.capture_pose("pick_pose", demo["pick_pose"], "world")
    place = demo["place_pose"] if place is None else place
    recorder.capture_pose("place_pose", place, "world")


def test_a_captured_demonstration_is_written_under_the_next_free_name(tmp_path, block_demo):
    recorder = DemoRecorder(RecorderConfig(task="block", out_dir=str(tmp_path / "demos")))
    assert recorder.missing == ["scene_pick", "pick_pose", "grasp", "scene_place", "place_pose"]
    capture_all(recorder, block_demo)
    assert recorder.missing == []
    first = recorder.save()
    assert first.name == "demo_block_000000.npz"
    assert len(recorder.missing) == 5  # a save starts the next demonstration
    capture_all(recorder, block_demo)
    assert recorder.save().name == "demo_block_000001.npz"
    record = load_record(first)
    assert record.task == "block" and record.meta["scenario"] == "recorded"
    np.testing.assert_allclose(record.pick_pose, block_demo["pick_pose"])
    np.testing.assert_allclose(record.place_pose, block_demo["place_pose"])
    # cropped to the workspace and voxelized at 4 mm, not the model's 1.7 cm
    assert 2000 < len(record.scene_pick) <= 3400


def test_missing_wrong_frame_and_inconsistent_parts_write_nothing(tmp_path, block_demo):
    out = tmp_path / "demos"
    recorder = DemoRecorder(RecorderConfig(task="block", out_dir=str(out)))
    recorder.capture_cloud("scene_pick", block_demo["scene_pick"])
    with pytest.raises(RecordError, match="not captured yet: pick_pose, grasp"):
        recorder.save()
    with pytest.raises(PerceptionError, match="expected 'world'"):
        recorder.capture_pose("pick_pose", block_demo["pick_pose"], "camera")
    with pytest.raises(PerceptionError, match="expected 'gripper'"):
        recorder.capture_cloud("grasp", PointCloud(np.zeros((50, 3)), None, "world"))
    with pytest.raises(ValueError, match="not a pose"):
        recorder.capture_pose("grasp", block_demo["pick_pose"], "world")
    far = block_demo["place_pose"].copy()
    far[2, 3] = 0.5  # the held object 40 cm above the table
    capture_all(recorder, block_demo, place=far)
    with pytest.raises(RecordError, match="held object"):
        recorder.save()
    assert not out.exists()
    assert recorder.missing == []  # kept: the place pose can be captured again
    recorder.capture_pose("place_pose", block_demo["place_pose"], "world")
    assert recorder.save().exists()
    recorder.capture_cloud("scene_pick", block_demo["scene_pick"])
    recorder.discard()
    assert len(recorder.missing) == 5


def test_recorder_config_is_checked():
    with pytest.raises(ValueError, match="task"):
        RecorderConfig(task="")
    with pytest.raises(ValueError, match="max_gap_m"):
        RecorderConfig(max_gap_m=0.0)
    assert RecorderConfig().perception.scene_voxel_size_m == 0.004
