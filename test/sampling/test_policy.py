"""EDFPolicy: sampled poses respect the robot's reachable box; scores match samples."""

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


def test_score_gives_the_energies_infer_ranked_by():
    model = small_pick_model().float()
    rng = np.random.default_rng(1)
    scene = PointCloud(rng.uniform([0, 0, 0], [0.2, 0.2, 0.1], (300, 3)), None, "world")
    sampler = SamplerConfig(num_chains=8, init_candidates=32, mh_steps=3, langevin_steps=2)
    policy = EDFPolicy({"pick": model}, sampler)
    candidates = policy.infer("pick", scene, seed=2)
    scores = policy.score("pick", scene, None, candidates.poses)
    np.testing.assert_allclose(scores, candidates.energies, rtol=1e-4, atol=1e-5)
    with pytest.raises(PolicyError, match=r"shape \(B, 4, 4\)"):
        policy.score("pick", scene, None, candidates.poses[0])
    with pytest.raises(PolicyError, match="no place model"):
        policy.score("place", scene, scene, candidates.poses)
