"""Reading clouds from .npz, .ply and .pcd files (edf_ros.geometry.cloud_files)."""

import numpy as np
import pytest
import trimesh

from edf_ros.geometry import PointCloud, PointCloudError
from edf_ros.geometry.cloud_files import load_cloud


def test_load_npz_and_ply_and_refuse_other_files(tmp_path):
    rng = np.random.default_rng(0)
    cloud = PointCloud(rng.uniform(size=(50, 3)), rng.uniform(size=(50, 3)), "camera")
    cloud.save_npz(tmp_path / "c.npz")
    assert load_cloud(tmp_path / "c.npz", "").frame_id == "camera"
    assert load_cloud(tmp_path / "c.npz", "world").frame_id == "world"
    colours = np.c_[np.full((50, 3), [255, 0, 0]), np.full(50, 255)].astype(np.uint8)
    trimesh.PointCloud(cloud.xyz, colors=colours).export(tmp_path / "c.ply")
    ply = load_cloud(tmp_path / "c.ply", "world")
    np.testing.assert_allclose(ply.xyz, cloud.xyz, atol=1e-6)
    np.testing.assert_allclose(ply.rgb[:, 0], 1.0)
    with pytest.raises(PointCloudError, match="unsupported cloud file type"):
        load_cloud(tmp_path / "c.xyz", "world")
    (tmp_path / "bad.ply").write_text("not a ply")
    with pytest.raises(PointCloudError):
        load_cloud(tmp_path / "bad.ply", "world")


@pytest.mark.parametrize("encoding", ["binary", "binary_compressed"])
def test_load_pcd_with_packed_colour_and_invalid_points(tmp_path, encoding):
    from pypcd4 import Encoding
    from pypcd4 import PointCloud as PcdCloud

    rng = np.random.default_rng(2)
    xyz = rng.uniform(size=(40, 3)).astype(np.float32)
    xyz[3] = np.nan  # a non-dense cloud: invalid returns are dropped
    rgb = np.tile(np.array([[255, 0, 128]], dtype=np.uint8), (40, 1))
    pcd = PcdCloud.from_xyzrgb_points(np.column_stack([xyz, PcdCloud.encode_rgb(rgb)]))
    pcd.save(tmp_path / "c.pcd", encoding=Encoding(encoding))
    cloud = load_cloud(tmp_path / "c.pcd", "")
    assert cloud.frame_id == "world" and len(cloud.xyz) == 39
    np.testing.assert_allclose(cloud.xyz, np.delete(xyz, 3, axis=0), atol=1e-6)
    np.testing.assert_allclose(cloud.rgb[0], [1.0, 0.0, 128 / 255], atol=1e-6)
    ascii_xyz = PcdCloud.from_xyz_points(np.delete(xyz, 3, axis=0))
    ascii_xyz.save(tmp_path / "xyz.pcd", encoding=Encoding("ascii"))
    grey = load_cloud(tmp_path / "xyz.pcd", "world")
    assert len(grey.xyz) == 39 and np.allclose(grey.rgb, grey.rgb[0])  # no colour field
    (tmp_path / "bad.pcd").write_text("VERSION .7\nnot a pcd")
    with pytest.raises(PointCloudError, match="PCD"):
        load_cloud(tmp_path / "bad.pcd", "world")
