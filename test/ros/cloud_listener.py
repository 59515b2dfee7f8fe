"""Prints the size and frame of the first PointCloud2 on a topic. Usage: cloud_listener.py TOPIC"""

import sys

from first_message import print_first_message
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import PointCloud2

from edf_ros.ros.pointcloud2 import msg_to_cloud


def summary(msg) -> dict:
    cloud = msg_to_cloud(msg)
    return {"points": len(cloud), "frame": cloud.frame_id, "mean_rgb": cloud.rgb.mean(0).tolist()}


if __name__ == "__main__":
    sys.exit(
        print_first_message(
            "cloud_listener", PointCloud2, sys.argv[1], qos_profile_sensor_data, summary
        )
    )
