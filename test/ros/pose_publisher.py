"""Publishes one PoseStamped (identity pose) latched, then spins until stopped.
Usage: pose_publisher.py TOPIC FRAME_ID"""

import sys

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from stopped import spin_until_stopped

from edf_ros.ros.qos import LATCHED

if __name__ == "__main__":
    topic, frame_id = sys.argv[1:3]
    rclpy.init()
    node = Node("pose_publisher")
    publisher = node.create_publisher(PoseStamped, topic, LATCHED)
    msg = PoseStamped()
    msg.header.frame_id = frame_id
    msg.pose.orientation.w = 1.0
    publisher.publish(msg)
    print("PUBLISHED", flush=True)
    spin_until_stopped(node)
