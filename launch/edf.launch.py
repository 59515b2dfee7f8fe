"""Launch the three edf_ros nodes with the package's parameter files (needs launch_ros).

    ros2 launch edf_ros edf.launch.py                       # mock robot + perception + inference
    ros2 launch edf_ros edf.launch.py mock_robot:=false     # with a real camera driver instead

Parameters come from share/edf_ros/config/<node>.yaml, as with the console scripts.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    config = os.path.join(get_package_share_directory("edf_ros"), "config")
    task = LaunchConfiguration("task")
    mock_robot = LaunchConfiguration("mock_robot")

    def params(name, **overrides):
        return [os.path.join(config, f"{name}.yaml"), overrides]

    return LaunchDescription(
        [
            DeclareLaunchArgument("task", default_value="mug", description="mug, bowl or bottle"),
            DeclareLaunchArgument("scenario", default_value="full"),
            DeclareLaunchArgument("continuous", default_value="true"),
            DeclareLaunchArgument("mock_robot", default_value="true"),
            Node(
                package="edf_ros",
                executable="perception_node",
                parameters=params("perception_node", input_qos="latched"),
                output="screen",
            ),
            Node(
                package="edf_ros",
                executable="infer_node",
                parameters=params(
                    "infer_node", task=task, continuous=LaunchConfiguration("continuous")
                ),
                output="screen",
            ),
            Node(
                package="edf_ros",
                executable="mock_robot_node",
                parameters=params(
                    "mock_robot_node", task=task, scenario=LaunchConfiguration("scenario")
                ),
                condition=IfCondition(mock_robot),
                output="screen",
            ),
        ]
    )
