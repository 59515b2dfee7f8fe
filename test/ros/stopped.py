"""Shared by the test scripts that serve or publish until the test stops them."""

import rclpy
from rclpy.executors import ExternalShutdownException


def spin_until_stopped(node) -> None:
    """Spin ``node`` until SIGINT or SIGTERM, then destroy it and shut rclpy down."""
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
