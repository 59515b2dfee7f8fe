"""Client process for the infer_node tests: runs the request cases, prints one JSON line.

Usage: sample_poses_cases_client.py NODE_NAME
"""

import json
import sys

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile

from edf_interfaces.srv import SamplePoses
from edf_ros.geometry import PointCloud
from edf_ros.ros.pointcloud2 import cloud_to_msg


def scene(n=20000, frame="world", seed=0):
    rng = np.random.default_rng(seed)
    table = np.c_[rng.uniform(-0.25, 0.25, (n, 2)), rng.normal(0, 0.001, n)]
    return PointCloud(table, rng.uniform(size=(n, 3)), frame)


def grasp(n=3000):
    rng = np.random.default_rng(1)
    d = rng.normal(size=(n, 3))
    return PointCloud(
        0.04 * d / np.linalg.norm(d, axis=1, keepdims=True), rng.uniform(size=(n, 3)), "gripper"
    )


def main():
    rclpy.init()
    node = Node("sample_poses_cases_client")
    # A deep response queue: 20 answers may arrive before we read them (FACTS.md).
    client = node.create_client(
        SamplePoses, f"/{sys.argv[1]}/sample_poses", qos_profile=QoSProfile(depth=100)
    )
    if not client.wait_for_service(timeout_sec=60):
        print("RESULT " + json.dumps({"error": "no service"}), flush=True)
        return 1

    def call(request, timeout=120):
        future = client.call_async(request)
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
        response = future.result()
        return {
            "success": response.success,
            "message": response.message,
            "count": len(response.poses),
            "energies": list(response.energies),
            "frames": sorted({p.header.frame_id for p in response.poses}),
            "inference_time": response.inference_time,
        }

    results = {}
    results["no_scene_yet"] = call(SamplePoses.Request(task="pick"))
    results["pick"] = call(
        SamplePoses.Request(task="pick", scene=cloud_to_msg(scene()), num_samples=5, seed=3)
    )
    results["pick_latest"] = call(SamplePoses.Request(task="pick", num_samples=3, seed=4))
    results["place"] = call(
        SamplePoses.Request(task="place", grasp=cloud_to_msg(grasp()), num_samples=4, seed=5)
    )
    bad = cloud_to_msg(scene(100))
    bad.data = bytes(bad.data)[:-7]
    results["malformed"] = call(SamplePoses.Request(task="pick", scene=bad))
    results["wrong_frame"] = call(
        SamplePoses.Request(task="pick", scene=cloud_to_msg(scene(500, "camera_link")))
    )
    results["unknown_task"] = call(SamplePoses.Request(task="juggle"))
    results["out_of_workspace"] = call(
        SamplePoses.Request(
            task="pick", scene=cloud_to_msg(PointCloud(np.full((50, 3), 9.0), frame_id="world"))
        )
    )
    results["huge"] = call(
        SamplePoses.Request(
            task="pick", scene=cloud_to_msg(scene(2_000_000, seed=7)), num_samples=2
        )
    )
    results["good_after_errors"] = call(SamplePoses.Request(task="pick", num_samples=2, seed=9))

    # Twenty concurrent calls; request i asks for i + 1 poses, so each answer shows whose it is.
    futures = [
        client.call_async(SamplePoses.Request(task="pick", num_samples=i + 1, seed=i + 1))
        for i in range(20)
    ]
    for future in futures:
        rclpy.spin_until_future_complete(node, future, timeout_sec=300)
    results["concurrent"] = [
        {
            "asked": i + 1,
            "done": f.done(),
            "success": f.result().success if f.done() else None,
            "message": f.result().message if f.done() else "",
            "count": len(f.result().poses) if f.done() else -1,
        }
        for i, f in enumerate(futures)
    ]
    print("RESULT " + json.dumps(results), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
