"""EDFPolicy: sampled poses respect the robot's reachable box."""

import numpy as np
import pytest

from edf_ros.geometry import PointCloud
from edf_ros.policy import EDFPolicy, PolicyError
from edf_ros.sampling import SamplerConfig

from .test_policy_equivariance import small_pick_model


def test_poses_are_sampled_only_inside_the_reach_box():
    model = small_pick_model().float()
    rng = np.random.default_rng(0)
    scene = PointCloud(rng.uniform([0, 0, 0], [0.2, 0.2, 0.1], (400, 3)), None, "world")
    sampler = SamplerConfig(num_chains=16, init_candidates=64, mh_steps=5, langevin_steps=3)
    reach = ((0.05, 0.05, 0.06), (0.15, 0.15, 0.2))
    policy = EDFPolicy({"pick": model}, sampler, reach_box=reach)
    candidates = policy.infer("pick", scene, seed=1)
    xyz = candidates.poses[:, :3, 3]
    assert np.all(xyz >= np.array(reach[0]) - 1e-6) and np.all(xyz <= np.array(reach[1]) + 1e-6)
    free = policy.infer("pick", scene, seed=1, reach_box=((-1, -1, -1), (1, 1, 1)))
    assert free.poses[:, 2, 3].min() < reach[0][2]  # the limit is what kept them above
    with pytest.raises(PolicyError, match="outside the reachable box"):
        policy.infer("pick", scene, seed=1, reach_box=((1, 1, 1), (2, 2, 2)))
