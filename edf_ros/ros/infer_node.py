"""infer_node: serves EDF pick/place poses (~/sample_poses) and, optionally, streams them.

Inference runs on executor worker threads (a MultiThreadedExecutor with a
reentrant group), one at a time behind a lock; at most ``max_pending``
requests wait for it and later ones are answered 'busy' at once, so threads
stay free for the subscriptions and the node keeps answering.
"""

from __future__ import annotations

import sys
import threading
import time

from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup, ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from edf_interfaces.srv import SamplePoses
from edf_ros.inference import ContinuousTrigger, InferenceConfig, load_policy
from edf_ros.perception import CloudProcessor, PerceptionConfig, PerceptionError
from edf_ros.policy import PolicyError
from edf_ros.ros.conversions import transform_to_pose_msg, transforms_to_pose_stamped
from edf_ros.ros.markers import candidate_markers
from edf_ros.ros.parameters import declare_config
from edf_ros.ros.pointcloud2 import PointCloud2Error, msg_to_cloud
from edf_ros.ros.qos import LATCHED
from edf_ros.ros.spin import run_node


class InferNode(Node):
    def __init__(self) -> None:
        super().__init__("infer_node")
        self.config = declare_config(self, InferenceConfig)
        self.processor = CloudProcessor(declare_config(self, PerceptionConfig, "perception."))
        self.policy = load_policy(self.config)  # raises PolicyError: reported by main()
        self.latest = {"scene": None, "grasp": None}
        self.trigger = ContinuousTrigger()
        self.inference_lock, self.pending_lock, self.pending = (
            threading.Lock(),
            threading.Lock(),
            0,
        )
        work = ReentrantCallbackGroup()
        clouds = MutuallyExclusiveCallbackGroup()
        for kind in ("scene", "grasp"):
            self.create_subscription(
                PointCloud2,
                f"{kind}_cloud",
                lambda m, k=kind: self.on_cloud(k, m),
                LATCHED,
                callback_group=clouds if not self.config.continuous else work,
            )
        self.targets = {
            s: self.create_publisher(PoseStamped, f"{s}_target", LATCHED)
            for s in ("pick", "place")
        }
        self.candidates = {
            s: self.create_publisher(PoseArray, f"{s}_candidates", LATCHED)
            for s in ("pick", "place")
        }
        self.markers = self.create_publisher(MarkerArray, "~/candidates", LATCHED)
        self.create_service(
            SamplePoses,
            "~/sample_poses",
            self.on_request,
            qos_profile=QoSProfile(depth=100),
            callback_group=work,
        )
        self.get_logger().info(
            f"ready: task {self.config.task}, models {self.config.checkpoint_dir or 'shipped'}"
        )

    # ------------------------------------------------------------ clouds (already processed)

    def on_cloud(self, kind: str, msg: PointCloud2) -> None:
        try:
            self.latest[kind] = msg_to_cloud(msg)
        except PointCloud2Error as error:
            self.get_logger().warning(f"ignored {kind}_cloud: {error}")
            return
        if self.config.continuous:
            if not self.trigger.arrived(kind):  # joined the open burst, whose opener decides
                return
            time.sleep(self.config.continuous_settle_s)  # a cloud published with it joins
            stage = self.trigger.decide()
            result, message = self.run(stage, None, None, self.config.num_samples or None, 0)
            if result is None:
                self.get_logger().warning(f"continuous {stage}: {message}")
                return
            header = self.header()
            target = PoseStamped(header=header, pose=transform_to_pose_msg(result.poses[0]))
            self.targets[stage].publish(target)
            ranked = [transform_to_pose_msg(pose) for pose in result.poses]
            self.candidates[stage].publish(PoseArray(header=header, poses=ranked))
            self.get_logger().info(f"{stage}_target published: {message}")

    # ------------------------------------------------------------ the service

    def on_request(self, request, response):
        def decoded(msg, kind):
            if msg.width * msg.height == 0:
                return None
            cloud = msg_to_cloud(msg, max_points=self.processor.config.max_points)
            return getattr(self.processor, kind)(cloud)

        try:
            scene, grasp = decoded(request.scene, "scene"), decoded(request.grasp, "grasp")
        except (PointCloud2Error, PerceptionError) as error:
            response.success, response.message = False, f"malformed request: {error}"
            return response
        # A cloud sent in a request is the latest the node received, as a topic cloud would be.
        for kind, cloud in (("scene", scene), ("grasp", grasp)):
            if cloud is not None:
                self.latest[kind] = cloud
        count = request.num_samples or self.config.num_samples or None  # None: all found
        result, message = self.run(request.task, scene, grasp, count, request.seed)
        response.success, response.message = result is not None, message
        if result is not None:
            response.poses = transforms_to_pose_stamped(result.poses, self.header())
            response.energies = [float(e) for e in result.energies]
            response.inference_time = float(result.timings["total"])
        return response

    def header(self) -> Header:
        frame = self.processor.config.planning_frame
        return Header(stamp=self.get_clock().now().to_msg(), frame_id=frame)

    def run(self, stage, scene, grasp, num_samples, seed):
        """(PoseCandidates, message) or (None, reason); never raises for bad input."""
        with self.pending_lock:
            if self.pending > self.config.max_pending:
                return None, f"busy: {self.pending} requests already queued; retry later"
            self.pending += 1
        try:
            with self.inference_lock:
                scene = scene if scene is not None else self.latest["scene"]
                grasp = grasp if grasp is not None else self.latest["grasp"]
                if scene is None:
                    return None, "no scene cloud: none in the request and none received yet"
                result = self.policy.infer(stage, scene, grasp, num_samples, seed or None)
        except PolicyError as error:
            return None, str(error)
        finally:
            with self.pending_lock:
                self.pending -= 1
        self.markers.publish(
            candidate_markers(result.poses, result.energies, self.header(), stage)
        )
        return result, f"{len(result.poses)} {stage} poses in {result.timings['total']:.3f} s"


def main(args=None) -> int:
    return run_node(
        InferNode,
        "infer_node",
        lambda node: MultiThreadedExecutor(num_threads=node.config.max_pending + 3),
        args,
    )


if __name__ == "__main__":
    sys.exit(main())
