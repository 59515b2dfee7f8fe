"""Prints the size and frame of the first PointCloud2 on a topic. Usage: cloud_listener.py TOPIC"""

import json
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2

from edf_ros.ros.pointcloud2 import msg_to_cloud


def main():
    rclpy.init()
    node = Node("cloud_listener")
    received = []
    node.create_subscription(PointCloud2, sys.argv[1], received.append, qos_profile_sensor_data)
    print("LISTENING", flush=True)
    while rclpy.ok() and not received:
        rclpy.spin_once(node, timeout_sec=0.5)
    cloud = msg_to_cloud(received[0])
    print(
        "RESULT "
        + json.dumps(
            {"points": len(cloud), "frame": cloud.frame_id, "mean_rgb": cloud.rgb.mean(0).tolist()}
        ),
        flush=True,
    )
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
