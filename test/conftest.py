"""Test-wide settings. Runs before any test module, so before any rclpy import.

DDS discovery is kept on loopback and each run gets its own domain id: the
default discovery multicasts off the machine, which is not allowed here, and
two concurrent test runs must not see each other's nodes.
"""

import os
import random

import pytest
import torch

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(1 + os.getpid() % 100))
os.environ.pop("ROS_LOCALHOST_ONLY", None)  # deprecated; conflicts with the range setting


@pytest.fixture(autouse=True)
def _seed_everything():
    random.seed(0)
    torch.manual_seed(0)
    yield


@pytest.fixture
def block_demo():
    """A demonstration's five parts: a table with a block at (0.2, 0.1) picked from above,
    a block-sized grasp cloud below the gripper origin, the bare table placed onto."""
    import numpy as np

    from edf_ros.geometry import PointCloud

    rng = np.random.default_rng(0)
    table = np.c_[rng.uniform(-0.25, 0.25, (3000, 2)), np.zeros(3000)]
    block = rng.uniform([0.18, 0.08, 0.0], [0.22, 0.12, 0.05], (400, 3))
    held = rng.uniform(-0.02, 0.02, (300, 3)) + [0, 0, 0.02]
    down = np.diag([1.0, -1.0, -1.0, 1.0])  # approach axis pointing down
    pick, place = down.copy(), down.copy()
    pick[:3, 3], place[:3, 3] = [0.2, 0.1, 0.06], [0.0, -0.1, 0.08]
    return {
        "scene_pick": PointCloud(np.r_[table, block], None, "world"),
        "pick_pose": pick,
        "grasp": PointCloud(held, None, "gripper"),
        "scene_place": PointCloud(table, None, "world"),
        "place_pose": place,
    }
