"""The demo's watcher node: prints the pipeline's steps and resets the robot between episodes."""

from __future__ import annotations

import time

import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from edf_interfaces.msg import ExecutionResult
from edf_ros.ros.qos import LATCHED, RESULTS


class DemoMonitor(Node):
    def __init__(self, start: float) -> None:
        super().__init__("demo_monitor")
        self.start, self.results = start, []
        topics = {
            "scene_cloud_raw": (PointCloud2, "robot published the scene cloud"),
            "scene_cloud": (PointCloud2, "perception processed the scene cloud"),
            "grasp_cloud_raw": (PointCloud2, "robot published the grasp cloud"),
            "grasp_cloud": (PointCloud2, "perception processed the grasp cloud"),
            "pick_target": (PoseStamped, "inference published a pick pose"),
            "place_target": (PoseStamped, "inference published a place pose"),
        }
        for topic, (kind, text) in topics.items():
            self.create_subscription(kind, topic, lambda m, t=text: self.say(t, m), LATCHED)
        self.create_subscription(ExecutionResult, "execution_result", self.on_result, RESULTS)
        self.reset_client = self.create_client(Trigger, "/mock_robot_node/reset")

    def say(self, text: str, msg=None) -> None:
        detail = ""
        if isinstance(msg, PointCloud2):
            detail = f" ({msg.width * msg.height} points, frame '{msg.header.frame_id}')"
        elif isinstance(msg, PoseStamped):
            p = msg.pose.position
            detail = f" at ({p.x:.3f}, {p.y:.3f}, {p.z:.3f}) in '{msg.header.frame_id}'"
        print(f"[{time.monotonic() - self.start:7.2f} s] {text}{detail}", flush=True)

    def on_result(self, msg: ExecutionResult) -> None:
        outcome = "succeeded" if msg.success else f"FAILED ({msg.reason})"
        self.say(f"robot: {msg.task} {outcome}")
        self.results.append(msg)


def run_episodes(episodes: int, timeout: float, start: float, processes) -> list[bool | None]:
    """Watch ``episodes`` episodes: True (pick and place succeeded), False, or None (no
    verdict from the robot within ``timeout``)."""
    rclpy.init()
    node = DemoMonitor(start)
    outcomes = []
    try:
        for episode in range(episodes):
            if episode:
                node.reset_client.wait_for_service(timeout_sec=30)
                future = node.reset_client.call_async(Trigger.Request())
                rclpy.spin_until_future_complete(node, future, timeout_sec=60)
                node.say(
                    f"robot reset: {future.result().message if future.done() else 'no answer'}"
                )
            node.results.clear()
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.2)
                done = [r for r in node.results if r.task == "place" or not r.success]
                if done or any(p.poll() is not None for p in processes):
                    break
            if not node.results:
                node.say(f"episode {episode + 1}: no result within {timeout:.0f} s")
                outcomes.append(None)
                continue
            success = any(r.task == "place" and r.success for r in node.results)
            outcomes.append(success)
            node.say(f"episode {episode + 1}: {'SUCCESS' if success else 'failure'}")
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return outcomes
