"""Waits for the first ExecutionResult and prints it as one JSON line."""

import json
import sys

import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from edf_interfaces.msg import ExecutionResult


def main():
    rclpy.init()
    node = Node("execution_result_listener")
    received = []
    node.create_subscription(
        ExecutionResult,
        "execution_result",
        received.append,
        QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
    )
    print("LISTENING", flush=True)
    while rclpy.ok() and not received:
        rclpy.spin_once(node, timeout_sec=0.5)
    msg = received[0]
    print(
        "RESULT "
        + json.dumps(
            {
                "task": msg.task,
                "success": msg.success,
                "reason": msg.reason,
                "frame_id": msg.pose.header.frame_id,
            }
        ),
        flush=True,
    )
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
