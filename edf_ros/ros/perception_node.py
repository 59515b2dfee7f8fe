"""perception_node: raw PointCloud2 in, validated, cropped, downsampled PointCloud2 out."""

from __future__ import annotations

import sys

from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header

from edf_ros.perception import CloudProcessor, PerceptionConfig, PerceptionError
from edf_ros.ros.parameters import declare_config
from edf_ros.ros.pointcloud2 import PointCloud2Error, cloud_to_msg, msg_to_cloud
from edf_ros.ros.qos import LATCHED, qos_by_name
from edf_ros.ros.spin import run_node


class PerceptionNode(Node):
    def __init__(self) -> None:
        super().__init__("perception_node")
        self.config = declare_config(self, PerceptionConfig)
        self.processor = CloudProcessor(self.config)
        input_qos = qos_by_name(self.declare_parameter("input_qos", "sensor_data").value)
        self.outputs = {
            kind: self.create_publisher(PointCloud2, f"{kind}_cloud", LATCHED)
            for kind in ("scene", "grasp")
        }
        for kind in ("scene", "grasp"):
            self.create_subscription(
                PointCloud2,
                f"{kind}_cloud_raw",
                lambda msg, kind=kind: self.on_cloud(kind, msg),
                input_qos,
            )
        self.get_logger().info(
            f"ready: scene_cloud_raw -> scene_cloud ({self.config.planning_frame}), "
            f"grasp_cloud_raw -> grasp_cloud ({self.config.gripper_frame})"
        )

    def on_cloud(self, kind: str, msg: PointCloud2) -> None:
        try:
            cloud = msg_to_cloud(msg, max_points=self.config.max_points)
            processed = getattr(self.processor, kind)(cloud)
        except (PointCloud2Error, PerceptionError) as error:
            self.get_logger().warning(f"rejected {kind} cloud: {error}")
            return
        header = Header(stamp=msg.header.stamp, frame_id=processed.frame_id)
        self.outputs[kind].publish(cloud_to_msg(processed, header))
        self.get_logger().info(
            f"{kind} cloud: {len(cloud)} -> {len(processed)} points", throttle_duration_sec=5.0
        )


def main(args=None) -> int:
    return run_node(PerceptionNode, "perception_node", args=args)


if __name__ == "__main__":
    sys.exit(main())
