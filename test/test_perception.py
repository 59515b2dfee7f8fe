"""CloudProcessor: frames, static transforms, crop and downsample, refusals."""

import numpy as np
import pytest

from edf_ros.geometry import PointCloud
from edf_ros.perception import CloudProcessor, PerceptionConfig, PerceptionError, StaticTransform


def table_cloud(frame="world", n=5000, seed=0):
    rng = np.random.default_rng(seed)
    xyz = np.c_[rng.uniform(-0.5, 0.5, (n, 2)), rng.normal(0, 0.001, n)]
    return PointCloud(xyz, rng.uniform(size=(n, 3)), frame)


def test_scene_is_cropped_and_downsampled():
    config = PerceptionConfig(scene_voxel_size_m=0.017)
    cloud = table_cloud()
    out = CloudProcessor(config).scene(cloud)
    assert out.frame_id == "world"
    assert (out.xyz[:, :2] >= -0.3).all() and (out.xyz[:, :2] <= 0.3).all()
    cells = np.unique(np.floor(out.xyz / 0.017), axis=0)
    assert len(out) == len(cells) < (np.abs(cloud.xyz[:, :2]) <= 0.3).all(axis=1).sum()


def test_wrong_frame_is_refused_unless_a_static_transform_is_given():
    processor = CloudProcessor(PerceptionConfig())
    with pytest.raises(PerceptionError, match="frame 'camera', expected 'world'"):
        processor.scene(table_cloud("camera"))
    shifted = PerceptionConfig(scene_transform=StaticTransform("camera", (0.0, 0.0, 0.1)))
    out = CloudProcessor(shifted).scene(table_cloud("camera"))
    assert out.frame_id == "world" and abs(np.median(out.xyz[:, 2]) - 0.1) < 0.01


def test_empty_and_out_of_workspace_clouds_are_refused():
    processor = CloudProcessor(PerceptionConfig())
    with pytest.raises(PerceptionError, match="empty"):
        processor.scene(PointCloud(np.zeros((0, 3)), frame_id="world"))
    far = PointCloud(np.full((100, 3), 5.0), frame_id="world")
    with pytest.raises(PerceptionError, match="0 points after cropping"):
        processor.scene(far)
    with pytest.raises(PerceptionError, match="expected 'gripper'"):
        processor.grasp(table_cloud("world"))


def test_invalid_configs_are_rejected():
    with pytest.raises(ValueError, match="workspace_min must be below"):
        PerceptionConfig(workspace_min=(0.0, 0.0, 0.0), workspace_max=(0.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="non-zero quaternion"):
        StaticTransform("camera", rotation_xyzw=(0.0, 0.0, 0.0, 0.0))
