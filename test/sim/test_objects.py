"""Procedural instances: meshes, decompositions, the train/unseen split."""

import numpy as np
import pybullet as pb
import pytest
import trimesh

from edf_ros.sim.objects import ShapeParams, build_asset, sample_params
from edf_ros.sim.world import SimWorld


@pytest.mark.parametrize("kind", ["mug", "bowl", "bottle"])
@pytest.mark.parametrize("split", ["train", "unseen"])
def test_instances_build_watertight_meshes(kind, split):
    params = sample_params(kind, split, np.random.default_rng(4))
    asset = build_asset(params)
    mesh = trimesh.load(asset.visual_path, force="mesh")
    assert mesh.is_watertight
    assert np.allclose(mesh.center_mass, 0, atol=2e-3)  # body frame at the centre of mass
    assert asset.collision_path.read_text().count("\no ") + 1 >= 2
    assert ShapeParams.from_dict(params.to_dict()) == params


def test_unseen_mugs_differ_from_train_mugs():
    train = [sample_params("mug", "train", np.random.default_rng(s)).dims for s in range(50)]
    unseen = [sample_params("mug", "unseen", np.random.default_rng(s)).dims for s in range(50)]
    train_r = {round(d["radius"], 4) for d in train}
    assert all(not (0.036 <= d["radius"] <= 0.042) for d in unseen)
    assert all(0.036 <= r <= 0.042 for r in train_r)
    assert all(d["taper"] >= 0.008 for d in unseen) and all(d["taper"] <= 0.004 for d in train)


def test_mug_collision_keeps_the_handle_hole_open():
    params = sample_params("mug", "train", np.random.default_rng(0))
    asset = build_asset(params)
    d = params.dims
    with SimWorld() as world:
        body = world.add_asset("mug", asset, np.eye(4))
        world.client.performCollisionDetection()
        r_at = d["radius"] + d["taper"] * d["handle_z_frac"]
        x_hole = 0.5 * (r_at + r_at - 0.003 + d["handle_radius"] - d["handle_tube"])
        z = d["height"] * d["handle_z_frac"]
        through_hole = world.client.rayTest([x_hole, -0.2, z], [x_hole, 0.2, z])[0]
        through_handle = world.client.rayTest(
            [r_at - 0.003 + d["handle_radius"], -0.2, z],
            [r_at - 0.003 + d["handle_radius"], 0.2, z],
        )[0]
        assert through_hole[0] != body, "the handle hole is closed in the collision shape"
        assert through_handle[0] == body
        assert pb.GEOM_MESH in {s[2] for s in world.client.getCollisionShapeData(body, -1)}
