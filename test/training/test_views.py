"""Re-observing a demonstration from random cameras: hidden point removal and its config."""

import numpy as np
import pytest

from edf_ros.geometry import PointCloud
from edf_ros.training import TrainConfig
from edf_ros.training.config import ViewAugmentation
from edf_ros.training.data import occlude_from_random_views, random_viewpoints, visible_points


def sphere(count=2000, radius=0.05, seed=0):
    rng = np.random.default_rng(seed)
    directions = rng.normal(size=(count, 3))
    return radius * directions / np.linalg.norm(directions, axis=1, keepdims=True)


def test_a_camera_sees_the_near_half_of_a_sphere_only():
    xyz = sphere()
    viewpoint = np.array([0.6, 0.0, 0.0])
    seen = np.zeros(len(xyz), dtype=bool)
    seen[visible_points(xyz, viewpoint)] = True
    # from 0.6 m a 5 cm sphere shows the cap x > r sin(asin(r / d)) ~ 4 mm, nothing behind
    assert seen[xyz[:, 0] > 0.01].mean() > 0.9
    assert not seen[xyz[:, 0] < -0.002].any()


def test_visible_points_handles_degenerate_clouds():
    assert visible_points(np.zeros((2, 3)), np.ones(3)).tolist() == [0, 1]
    flat = np.c_[np.random.default_rng(0).uniform(size=(50, 2)), np.zeros(50)]
    assert len(visible_points(flat, np.array([0.5, 0.5, 0.0]))) > 0


def test_viewpoints_keep_their_distance_and_elevation():
    rng = np.random.default_rng(0)
    centre = np.array([0.1, -0.2, 0.3])
    points = random_viewpoints(centre, 500, 0.6, np.radians(-30), rng)
    offsets = points - centre
    np.testing.assert_allclose(np.linalg.norm(offsets, axis=1), 0.6)
    elevation = np.degrees(np.arcsin(offsets[:, 2] / 0.6))
    assert elevation.min() >= -30 - 1e-9 and elevation.max() <= 90
    assert elevation.min() < -20  # the whole band is used, not only the top
    assert np.ptp(np.arctan2(offsets[:, 1], offsets[:, 0])) > 6.0


def test_occlusion_touches_only_the_demo_neighbourhood():
    near = sphere()  # the object around the demonstrated grasp
    far = sphere(seed=1) + [0.5, 0.0, 0.0]  # another object, outside radius_m
    cloud = PointCloud(np.concatenate((near, far)), np.full((4000, 3), 0.5), "world")
    config = ViewAugmentation(probability=1.0, cameras=(1, 1), radius_m=0.15)
    out = occlude_from_random_views(cloud, np.zeros(3), config, np.random.default_rng(0))
    kept_far = np.linalg.norm(out.xyz - [0.5, 0, 0], axis=1) < 0.06
    assert kept_far.sum() == 2000  # untouched
    assert 700 < (~kept_far).sum() < 1300  # one camera: about half of the near sphere
    assert out.frame_id == "world"


def test_view_config_is_checked_and_off_by_default():
    assert TrainConfig().views.probability == 0.0
    with pytest.raises(ValueError, match="probability"):
        ViewAugmentation(probability=1.5)
    with pytest.raises(ValueError, match="cameras"):
        ViewAugmentation(cameras=(3, 1))
    with pytest.raises(ValueError, match="radius_m"):
        ViewAugmentation(radius_m=0.0)
