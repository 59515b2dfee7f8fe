"""Publishes a processed scene cloud (world frame) and, right after it, a grasp cloud
(gripper frame), latched, as a robot does after a pick; then spins until stopped.
Usage: cloud_burst.py"""

import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from stopped import spin_until_stopped

from edf_ros.geometry import PointCloud
from edf_ros.ros.pointcloud2 import cloud_to_msg
from edf_ros.ros.qos import LATCHED

if __name__ == "__main__":
    rclpy.init()
    node = Node("cloud_burst")
    rng = np.random.default_rng(0)
    clouds = {
        "scene": PointCloud(rng.uniform(-0.2, 0.2, (600, 3)), np.full((600, 3), 0.5), "world"),
        "grasp": PointCloud(rng.uniform(-0.05, 0.05, (200, 3)), np.full((200, 3), 0.5), "gripper"),
    }
    publishers = {k: node.create_publisher(PointCloud2, f"{k}_cloud", LATCHED) for k in clouds}
    # both matched first, so that the two arrive together, as a robot's do
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() == 0 for p in publishers.values()):
        if time.monotonic() > deadline:
            sys.exit("no subscriber on scene_cloud and grasp_cloud")
        rclpy.spin_once(node, timeout_sec=0.1)
    for kind, cloud in clouds.items():
        header = Header(stamp=node.get_clock().now().to_msg(), frame_id=cloud.frame_id)
        publishers[kind].publish(cloud_to_msg(cloud, header))
    print("PUBLISHED", flush=True)
    spin_until_stopped(node)
