import numpy as np
import pytest
import torch

from edf_ros.geometry import PointCloud, PointCloudError, crop_box, radius_neighbors


def random_cloud(n=1000, seed=0, frame="world"):
    rng = np.random.default_rng(seed)
    return PointCloud(rng.uniform(-1, 1, (n, 3)), rng.uniform(0, 1, (n, 3)), frame)


def test_container_validates_shapes_and_values():
    with pytest.raises(PointCloudError, match=r"shape \(N, 3\)"):
        PointCloud(np.zeros((4, 2)))
    with pytest.raises(PointCloudError, match="does not match"):
        PointCloud(np.zeros((4, 3)), np.zeros((3, 3)))
    with pytest.raises(PointCloudError, match="NaN"):
        PointCloud(np.array([[0, 0, np.nan]]))
    with pytest.raises(PointCloudError, match=r"\[0, 1\]"):
        PointCloud(np.zeros((1, 3)), np.full((1, 3), 2.0))
    cloud = PointCloud(np.zeros((2, 3)))
    assert cloud.rgb.shape == (2, 3) and (cloud.rgb == 0.5).all() and cloud.xyz.dtype == np.float32


def test_voxel_downsample_means_and_determinism():
    xyz = np.array([[0.01, 0.01, 0.01], [0.03, 0.03, 0.03], [0.15, 0.01, 0.01]])
    rgb = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]])
    down = PointCloud(xyz, rgb).voxel_downsampled(0.1)
    assert len(down) == 2
    np.testing.assert_allclose(down.xyz[0], [0.02, 0.02, 0.02], atol=1e-6)
    np.testing.assert_allclose(down.rgb[0], [0.5, 0, 0.5], atol=1e-6)
    cloud = random_cloud(5000)
    shuffled = cloud.subset(np.random.default_rng(1).permutation(len(cloud)))
    a, b = cloud.voxel_downsampled(0.05), shuffled.voxel_downsampled(0.05)
    np.testing.assert_allclose(a.xyz, b.xyz, atol=1e-6)
    occupied = np.unique(np.floor(cloud.xyz / 0.05), axis=0)
    assert len(a) == len(occupied)
    with pytest.raises(PointCloudError, match="voxel_size_m"):
        cloud.voxel_downsampled(0.0)
    assert len(PointCloud(np.zeros((0, 3))).voxel_downsampled(0.1)) == 0


def test_crop_box_and_transform():
    cloud = random_cloud()
    inside = cloud.cropped([-0.5, -0.5, -0.5], [0.5, 0.5, 0.5])
    assert (np.abs(inside.xyz) <= 0.5).all()
    assert len(inside) == crop_box(cloud.xyz, [-0.5] * 3, [0.5] * 3).sum()
    with pytest.raises(PointCloudError, match="crop box"):
        cloud.cropped([1, 0, 0], [0, 1, 1])
    transform = np.eye(4)
    transform[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    transform[:3, 3] = [1, 2, 3]
    moved = cloud.transformed(transform, "base")
    assert moved.frame_id == "base"
    np.testing.assert_allclose(moved.xyz[:, 0], -cloud.xyz[:, 1] + 1, atol=1e-6)


def test_radius_neighbors_matches_brute_force():
    points = torch.rand(700, 3, dtype=torch.float64)
    queries = torch.rand(300, 3, dtype=torch.float64)
    q, p = radius_neighbors(points, queries, 0.1, chunk_size=64)
    expected = (torch.cdist(queries, points) < 0.1).nonzero()
    assert torch.equal(torch.stack((q, p), dim=1), expected)
    q, p = radius_neighbors(points, queries[:0], 0.1)
    assert q.numel() == 0 and p.numel() == 0


def test_npz_round_trip_and_refusals(tmp_path):
    cloud = random_cloud(50, frame="camera")
    path = tmp_path / "nested" / "cloud.npz"
    cloud.save_npz(path)
    back = PointCloud.load_npz(path)
    np.testing.assert_array_equal(back.xyz, cloud.xyz)
    np.testing.assert_array_equal(back.rgb, cloud.rgb)
    assert back.frame_id == "camera"
    assert list(path.parent.iterdir()) == [path]  # no temporary file left behind
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(path.read_bytes()[:100])
    with pytest.raises(PointCloudError, match="not a readable point cloud"):
        PointCloud.load_npz(truncated)
    with pytest.raises(PointCloudError, match="not a readable"):
        PointCloud.load_npz(tmp_path / "missing.npz")
