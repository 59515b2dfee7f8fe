"""External meshes: coacd decomposition (keeps holes open), cached by content and scale."""

import time

import numpy as np
import pytest
import trimesh

from edf_ros.sim.meshes import mesh_asset, parse_mesh_spec
from edf_ros.sim.world import SimWorld


def test_parse_mesh_spec():
    assert parse_mesh_spec("a/b.obj:0.5") == (parse_mesh_spec("a/b.obj")[0], 0.5)
    assert parse_mesh_spec("b.stl")[1] == 1.0


@pytest.mark.slow
def test_torus_mesh_keeps_its_hole_and_is_cached(tmp_path):
    path = tmp_path / "ring.stl"
    trimesh.creation.torus(0.03, 0.008, major_sections=32, minor_sections=12).export(path)
    asset = mesh_asset(path, scale=1.5, cache_dir=tmp_path / "cache")
    assert asset.collision_path.read_text().count("\no ") >= 3
    start = time.perf_counter()
    again = mesh_asset(path, scale=1.5, cache_dir=tmp_path / "cache")
    assert again.collision_path == asset.collision_path and time.perf_counter() - start < 0.5
    other = mesh_asset(path, scale=1.0, cache_dir=tmp_path / "cache")
    assert other.collision_path != asset.collision_path
    with SimWorld() as world:
        body = world.add_asset("ring", asset, np.eye(4))
        world.client.performCollisionDetection()
        assert world.client.rayTest([0, 0, 0.2], [0, 0, -0.2])[0][0] != body  # the hole
        assert world.client.rayTest([0.045, 0, 0.2], [0.045, 0, -0.2])[0][0] == body


def test_missing_mesh_file_is_an_error(tmp_path):
    with pytest.raises(FileNotFoundError):
        mesh_asset(tmp_path / "nope.obj")
