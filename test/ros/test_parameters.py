"""Node parameters from config dataclasses: defaults, nested sections, overrides."""

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter

from edf_ros.demonstrations import RecorderConfig
from edf_ros.ros.parameters import declare_config

pytestmark = pytest.mark.ros


@pytest.fixture
def context():
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.shutdown(context=context)


def test_nested_sections_default_to_their_parent_and_take_overrides(context):
    plain = Node("plain", context=context)
    config = declare_config(plain, RecorderConfig)
    # the recorder's own default for its perception section (4 mm voxels), not the
    # PerceptionConfig class default (the model's 1.7 cm)
    assert config == RecorderConfig()
    assert plain.get_parameter("perception.scene_voxel_size_m").value == 0.004
    plain.destroy_node()
    overrides = [
        Parameter("task", value="cup"),
        Parameter("perception.workspace_max", value=[0.4, 0.4, 0.5]),
    ]
    tuned = Node("tuned", context=context, parameter_overrides=overrides)
    config = declare_config(tuned, RecorderConfig)
    assert config.task == "cup" and config.perception.workspace_max == (0.4, 0.4, 0.5)
    assert config.perception.grasp_voxel_size_m == 0.004
    tuned.destroy_node()
