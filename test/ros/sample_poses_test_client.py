"""Test-only client: publishes a 20k-point cloud, calls SamplePoses, prints what came back."""

import json
import sys
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2

from edf_interfaces.srv import SamplePoses
from edf_ros.geometry import PointCloud
from edf_ros.ros.conversions import pose_msg_to_transform
from edf_ros.ros.pointcloud2 import cloud_to_msg

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


def call(node, client, request, timeout=10.0):
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    if not future.done():
        raise TimeoutError("no answer from sample_poses")
    return future.result()


def main():
    rclpy.init()
    node = Node("sample_poses_test_client")
    rng = np.random.default_rng(7)
    cloud = PointCloud(
        rng.normal([0.5, 0.0, 0.7], 0.1, (20000, 3)), rng.uniform(size=(20000, 3)), "world"
    )
    publisher = node.create_publisher(PointCloud2, "scene_cloud", LATCHED)
    publisher.publish(cloud_to_msg(cloud))
    client = node.create_client(SamplePoses, "sample_poses")
    if not client.wait_for_service(timeout_sec=20.0):
        print("RESULT " + json.dumps({"error": "service not available"}), flush=True)
        return 1
    result = {}
    # The latched cloud may reach the server just after the service does: retry briefly.
    deadline = time.monotonic() + 15.0
    while True:
        response = call(node, client, SamplePoses.Request(task="pick", num_samples=4))
        if response.success or time.monotonic() > deadline:
            break
        time.sleep(0.1)
    result["from_topic"] = {
        "success": response.success,
        "message": response.message,
        "frame_ids": [p.header.frame_id for p in response.poses],
        "positions": [pose_msg_to_transform(p.pose)[:3, 3].tolist() for p in response.poses],
        "energies": list(response.energies),
    }
    inline = call(
        node, client, SamplePoses.Request(task="place", scene=cloud_to_msg(cloud), num_samples=2)
    )
    result["inline"] = {
        "success": inline.success,
        "message": inline.message,
        "count": len(inline.poses),
    }
    bad = call(node, client, SamplePoses.Request(task="juggle"))
    result["unknown_task"] = {"success": bad.success, "message": bad.message}
    result["centroid"] = cloud.xyz.mean(axis=0).tolist()
    print("RESULT " + json.dumps(result), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
