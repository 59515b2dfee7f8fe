"""The one ``main()`` body of every edf_ros node: start, spin, stop cleanly on a signal."""

from __future__ import annotations

import sys
from collections.abc import Callable

import rclpy
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from edf_ros.config import ConfigError
from edf_ros.policy import PolicyError

__all__ = ["run_node"]

# What a node constructor raises for bad parameters or files: reported, exit code 1.
START_ERRORS = (ConfigError, PolicyError, ValueError, OSError)


def run_node(
    make_node: Callable[[], Node],
    name: str,
    make_executor: Callable[[Node], Executor] | None = None,
    args: list[str] | None = None,
) -> int:
    """Build the node, spin it until SIGINT/SIGTERM, and shut down; the process's exit code."""
    rclpy.init(args=args)
    try:
        node = make_node()
    except START_ERRORS as error:
        print(f"{name}: cannot start: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    executor = make_executor(node) if make_executor else SingleThreadedExecutor()
    executor.add_node(node)
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=5.0)  # do not wait forever on a running inference
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
