"""``edf record-demo``: a demonstration record from files, checked before it is written."""

import numpy as np
import pytest

from edf_ros.cli import main
from edf_ros.cli.record import parse_pose
from edf_ros.cli.train import load_records, stage_examples
from edf_ros.geometry import PointCloud

DOWN = "0.2,0.1,0.06,1,0,0,0"  # 180 deg about x: approach axis pointing down
PLACE = "0.0,-0.1,0.08,1,0,0,0"


def write_clouds(tmp_path, grasp_offset=(0.0, 0.0, 0.0)):
    """A table with a block at (0.2, 0.1) to pick, and a block-sized grasp cloud."""
    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.3, 0.3, (2000, 2)), np.zeros(2000)]
    block = rng.uniform([0.18, 0.08, 0.0], [0.22, 0.12, 0.05], (300, 3))
    PointCloud(np.r_[table, block], None, "base").save_npz(tmp_path / "pick.npz")
    PointCloud(table, None, "base").save_npz(tmp_path / "place.npz")
    held = rng.uniform(-0.02, 0.02, (200, 3)) + [0, 0, 0.02] + np.asarray(grasp_offset)
    PointCloud(held, None, "tool0").save_npz(tmp_path / "grasp.npz")


def argv(tmp_path, pick=DOWN, out="demos/demo_0.npz"):
    return [
        "record-demo", "--task", "block", "--scene-pick", str(tmp_path / "pick.npz"),
        f"--pick-pose={pick}", "--grasp", str(tmp_path / "grasp.npz"),
        "--scene-place", str(tmp_path / "place.npz"), f"--place-pose={PLACE}",
        "--out", str(tmp_path / out),
    ]  # fmt: skip


def test_a_consistent_demonstration_is_written_and_trains(tmp_path, capsys):
    write_clouds(tmp_path)
    assert main(argv(tmp_path)) == 0
    assert "wrote" in capsys.readouterr().out
    (record,) = load_records(tmp_path / "demos", "block")
    np.testing.assert_allclose(record.pick_pose[:3, 3], [0.2, 0.1, 0.06])
    np.testing.assert_allclose(record.pick_pose[:3, :3], np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    assert record.meta["frames"] == {"scene_pick": "base", "grasp": "tool0", "scene_place": "base"}
    place = stage_examples([record], "place")[0]
    assert len(place.grasp) == 200 and place.scene.frame_id == "world"
    # the file is there: a second run refuses to replace it, --force does
    assert main(argv(tmp_path)) == 1 and "exists" in capsys.readouterr().err
    assert main([*argv(tmp_path), "--force"]) == 0


def test_frame_mix_ups_are_refused_and_nothing_is_written(tmp_path, capsys):
    write_clouds(tmp_path)
    assert main(argv(tmp_path, pick="1.2,0.1,0.06,1,0,0,0")) == 1
    assert "is the pose in the scene cloud's frame?" in capsys.readouterr().err
    write_clouds(tmp_path, grasp_offset=(0.5, 0.0, 0.0))  # a grasp cloud left in world
    assert main(argv(tmp_path)) == 1
    err = capsys.readouterr().err
    assert "is it in the gripper frame?" in err and "held object" in err
    assert not (tmp_path / "demos").exists()
    assert main(argv(tmp_path, out="demo.pcd")) == 2


def test_poses_are_parsed_strictly(tmp_path):
    np.testing.assert_allclose(
        parse_pose("1,2,3,0,0,0,1"), np.r_[np.c_[np.eye(3), [1, 2, 3]], [[0, 0, 0, 1]]]
    )
    with pytest.raises(ValueError, match="7 finite numbers"):
        parse_pose("1,2,3,0,0,1")
    with pytest.raises(ValueError, match="quaternion length"):
        parse_pose("1,2,3,0,0,0,2")
    with pytest.raises(ValueError, match="not numbers"):
        parse_pose("1,2,x,0,0,0,1")
    np.save(tmp_path / "skew.npy", np.eye(4) * 2)
    with pytest.raises(ValueError, match="not a rigid transform"):
        parse_pose(str(tmp_path / "skew.npy"))
    np.save(tmp_path / "pose.npy", np.eye(4))
    np.testing.assert_array_equal(parse_pose(str(tmp_path / "pose.npy")), np.eye(4))
