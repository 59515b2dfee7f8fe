"""Publishes one PoseArray latched (one identity-rotation pose at X Y Z), then spins until
stopped. Usage: pose_array_publisher.py TOPIC FRAME_ID X Y Z"""

import sys

import rclpy
from geometry_msgs.msg import Pose, PoseArray
from rclpy.node import Node
from stopped import spin_until_stopped

from edf_ros.ros.qos import LATCHED

if __name__ == "__main__":
    topic, frame_id = sys.argv[1:3]
    x, y, z = (float(v) for v in sys.argv[3:6])
    rclpy.init()
    node = Node("pose_array_publisher")
    publisher = node.create_publisher(PoseArray, topic, LATCHED)
    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    pose.orientation.w = 1.0
    msg = PoseArray(poses=[pose])
    msg.header.frame_id = frame_id
    publisher.publish(msg)
    print("PUBLISHED", flush=True)
    spin_until_stopped(node)
