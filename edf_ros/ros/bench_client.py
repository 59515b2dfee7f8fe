"""Benchmark client of infer_node (a child process of ``edf bench``; imports rclpy).

Waits for ``/infer_node/sample_poses`` and notes when it appeared (``time.monotonic``,
comparable across processes on Linux), then calls it with clouds inside the requests
and writes the round trips and the node's own inference times as JSON.

``python -m edf_ros.ros.bench_client --scene S.npz --grasp G.npz --calls N --out R.json``
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import rclpy
from rclpy.node import Node

from edf_interfaces.srv import SamplePoses
from edf_ros.geometry import PointCloud
from edf_ros.ros.pointcloud2 import cloud_to_msg

SERVICE = "/infer_node/sample_poses"


def _call(node, client, request, timeout):
    start = time.perf_counter()
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=timeout)
    elapsed = time.perf_counter() - start
    if not future.done():
        raise TimeoutError(f"no answer from {SERVICE} within {timeout} s")
    return elapsed, future.result()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--scene", required=True)
    parser.add_argument("--grasp", required=True)
    parser.add_argument("--calls", type=int, default=5)
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--out", required=True)
    args = parser.parse_args(argv)
    scene = cloud_to_msg(PointCloud.load_npz(args.scene))
    grasp = cloud_to_msg(PointCloud.load_npz(args.grasp))
    rclpy.init()
    node = Node("edf_bench_client")
    client = node.create_client(SamplePoses, SERVICE)
    print("WAITING", flush=True)
    deadline = time.monotonic() + args.timeout
    while not client.wait_for_service(timeout_sec=0.02):
        if time.monotonic() > deadline:
            print(f"{SERVICE} did not appear within {args.timeout} s", file=sys.stderr)
            return 1
    result = {"service_seen_monotonic": time.monotonic(), "calls": []}
    print("SERVICE SEEN", flush=True)
    try:
        for stage in ("pick", "place"):
            for index in range(args.calls + 1):  # the first call of each stage is a warm-up
                request = SamplePoses.Request(
                    task=stage, scene=scene, grasp=grasp, num_samples=10, seed=index + 1
                )
                round_trip, response = _call(node, client, request, args.timeout)
                result["calls"].append(
                    {
                        "stage": stage,
                        "warmup": index == 0,
                        "success": bool(response.success),
                        "message": response.message,
                        "round_trip_s": round_trip,
                        "inference_s": float(response.inference_time),
                    }
                )
    finally:
        with open(args.out, "w") as f:
            json.dump(result, f)
        node.destroy_node()
        rclpy.try_shutdown()
    print("DONE", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
