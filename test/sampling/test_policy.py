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


def small_place_model():
    import torch

    from edf_ros.model import EDFConfig, EDFModel, EncoderConfig

    encoder = EncoderConfig(irreps_hidden="4x0e+2x1o+1x2e", lmax=2, num_layers=1, radial_hidden=8)
    torch.manual_seed(5)
    return EDFModel(
        EDFConfig(
            mode="place",
            descriptor_irreps="4x0e+2x1o+1x2e",
            scene_encoder=encoder,
            grasp_encoder=encoder,
            scene_voxel_size_m=0.0,
            grasp_voxel_size_m=0.0,
            num_query_points=6,
            query_selection="farthest_points",
        )
    )


def test_floor_cost_is_the_weighted_squared_depth_in_centimetres():
    import torch

    from edf_ros.policy import floor_cost

    pose = torch.eye(4, dtype=torch.float64)[None].repeat(2, 1, 1)
    pose[1, :3, :3] = torch.tensor([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])  # upside down
    pose[:, 2, 3] = 0.02
    points = torch.tensor([[0.0, 0, -0.05], [0.0, 0, 0.01]], dtype=torch.float64)
    # pose 0: heights -0.03 and 0.03; pose 1: 0.07 and 0.01; floor at -0.01
    cost = floor_cost(pose, points, -0.01, 3.0)
    torch.testing.assert_close(cost, torch.tensor([3.0 * 2.0**2, 0.0], dtype=torch.float64))


def test_place_keeps_the_held_object_and_the_gripper_above_the_reach_floor():
    import torch

    from edf_ros.policy import floor_cost

    rng = np.random.default_rng(3)
    table = np.c_[rng.uniform(-0.15, 0.15, (500, 2)), np.zeros(500)]
    box = rng.uniform([0.0, 0.0, 0.0], [0.05, 0.05, 0.05], (200, 3))
    scene = PointCloud(np.r_[table, box].astype(np.float32), None, "world")
    held = np.c_[rng.normal(0, 0.01, (150, 2)), rng.uniform(0.01, 0.12, 150)]  # along +z
    grasp = PointCloud(held.astype(np.float32), None, "gripper")
    gripper = np.array([[0.0, 0.0, -0.06], [0.0, 0.05, -0.05], [0.0, -0.05, -0.05]])
    reach = ((-0.3, -0.3, -0.01), (0.3, 0.3, 0.5))
    schedule = dict(num_chains=32, init_candidates=256, mh_steps=10, langevin_steps=5)

    def lowest_points(floor_weight):
        sampler = SamplerConfig(**schedule, floor_weight=floor_weight)
        policy = EDFPolicy(
            {"place": small_place_model().float()}, sampler, reach_box=reach,
            gripper_points_m=gripper,
        )  # fmt: skip
        candidates = policy.infer("place", scene, grasp, seed=4)
        query = policy.models["place"].encode_grasp(grasp).query_points_m.double()
        points = torch.cat((query, torch.as_tensor(gripper)))
        poses = torch.as_tensor(candidates.poses)
        heights = poses[:, 2, :3] @ points.T + poses[:, 2, 3:4]
        floor = floor_cost(poses, points, reach[0][2], floor_weight)
        scores = policy.score("place", scene, grasp, candidates.poses)
        # what infer ranks by: the model's energy plus the floor's cost
        np.testing.assert_allclose(
            candidates.energies, scores + floor.numpy(), rtol=1e-4, atol=1e-3
        )
        return heights.min(dim=1).values.numpy()

    assert lowest_points(0.0).min() < reach[0][2] - 0.02  # without it, under the table
    assert lowest_points(1000.0).min() > reach[0][2] - 0.003


def test_floor_settings_are_validated_and_infer_node_carries_the_mock_robots_gripper():
    import yaml

    from edf_ros.inference import InferenceConfig
    from edf_ros.paths import config_path
    from edf_ros.sim.gripper import GripperConfig, body_points

    with pytest.raises(ValueError, match="floor_weight"):
        SamplerConfig(floor_weight=-1.0)
    with pytest.raises(ValueError, match="gripper_points_m"):
        InferenceConfig(gripper_points_m=(0.0, 0.0))
    with pytest.raises(PolicyError, match="gripper_points_m"):
        EDFPolicy({}, SamplerConfig(), gripper_points_m=[[0.0, 1.0]])
    node = yaml.safe_load(config_path("infer_node.yaml").read_text())
    listed = node["infer_node"]["ros__parameters"]["gripper_points_m"]
    np.testing.assert_allclose(listed, body_points(GripperConfig()).ravel())
