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
