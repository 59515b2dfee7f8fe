"""Shared by the listener scripts: wait for the first message on a topic, print it as
one ``RESULT {json}`` line (after a ``LISTENING`` line the test waits for)."""

import json

import rclpy
from rclpy.node import Node


def print_first_message(node_name, msg_type, topic, qos, summary) -> int:
    """Subscribe, print LISTENING, spin until one message arrives, print RESULT summary(msg)."""
    rclpy.init()
    node = Node(node_name)
    received = []
    node.create_subscription(msg_type, topic, received.append, qos)
    print("LISTENING", flush=True)
    while rclpy.ok() and not received:
        rclpy.spin_once(node, timeout_sec=0.5)
    print("RESULT " + json.dumps(summary(received[0])), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0
