"""Plays one demonstration to record_node as a robot and its operator would: publishes
each cloud and gripper pose, calls the capture services, then ~/save. Prints one
``RESULT service success message`` line per answer. Usage: record_client.py DIR
(DIR holds scene_pick.npz, grasp.npz, scene_place.npz, pick_pose.npy, place_pose.npy)."""

import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from edf_ros.geometry import PointCloud
from edf_ros.ros.conversions import transform_to_pose_msg
from edf_ros.ros.pointcloud2 import cloud_to_msg
from edf_ros.ros.qos import LATCHED


def call(node, clients, service, expect=""):
    """Call ``service`` until its answer contains ``expect`` (the node may not have the
    message just published yet), at most 10 s; print and return the last answer."""
    deadline = time.monotonic() + 10.0
    while True:
        future = clients[service].call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        answer = future.result()
        if expect in answer.message or time.monotonic() > deadline:
            break
        time.sleep(0.2)
    print(f"RESULT {service} {answer.success} {answer.message}", flush=True)
    return answer


def main(folder: Path) -> int:
    rclpy.init()
    node = Node("record_client")
    clouds = {
        topic: node.create_publisher(PointCloud2, topic, LATCHED)
        for topic in ("scene_cloud_raw", "grasp_cloud_raw")
    }
    pose_out = node.create_publisher(PoseStamped, "gripper_pose", LATCHED)
    services = [
        "capture_pick_scene", "capture_pick_pose", "capture_grasp", "capture_place_scene",
        "capture_place_pose", "save", "discard",
    ]  # fmt: skip
    clients = {s: node.create_client(Trigger, f"/record_node/{s}") for s in services}
    for client in clients.values():
        if not client.wait_for_service(timeout_sec=60.0):
            print("RESULT no service", flush=True)
            return 1

    def publish_cloud(topic, name):
        cloud = PointCloud.load_npz(folder / f"{name}.npz")
        clouds[topic].publish(cloud_to_msg(cloud, Header(frame_id=cloud.frame_id)))
        return f"of {len(cloud)} points"

    def publish_pose(name, frame="world"):
        pose = np.load(folder / f"{name}.npy")
        msg = PoseStamped(header=Header(frame_id=frame), pose=transform_to_pose_msg(pose))
        pose_out.publish(msg)
        x, y, z = pose[:3, 3]
        return f"({x:.3f}, {y:.3f}, {z:.3f}) in '{frame}'"

    call(node, clients, "save")  # nothing captured yet
    call(node, clients, "capture_pick_scene", publish_cloud("scene_cloud_raw", "scene_pick"))
    call(node, clients, "capture_pick_pose", publish_pose("pick_pose"))
    call(node, clients, "capture_grasp", publish_cloud("grasp_cloud_raw", "grasp"))
    call(node, clients, "capture_place_scene", publish_cloud("scene_cloud_raw", "scene_place"))
    publish_pose("place_pose", "camera_link")  # a pose in the wrong frame is refused
    call(node, clients, "capture_place_pose", "'camera_link'")
    call(node, clients, "capture_place_pose", publish_pose("place_pose"))
    call(node, clients, "save")
    time.sleep(1.5)  # the node runs with max_message_age_s 1: the last pose is now stale
    call(node, clients, "capture_pick_pose", "ago")
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
