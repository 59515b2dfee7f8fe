"""``edf publish-cloud``: publish a saved cloud as PointCloud2, like a camera driver would.

Reads what :func:`edf_ros.geometry.cloud_files.load_cloud` reads: the project's
own ``.npz`` clouds, PLY and PCD files. Publishes with
sensor-data QoS by default, at ``--rate`` Hz (0: once, latched, then keep serving).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from edf_ros.geometry import PointCloudError
from edf_ros.geometry.cloud_files import load_cloud


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="edf publish-cloud", description=__doc__)
    parser.add_argument("file", type=Path, help=".npz (edf_ros), .ply or .pcd")
    parser.add_argument("--topic", default="scene_cloud_raw")
    parser.add_argument("--frame", default="", help="frame_id to stamp (default: the file's)")
    parser.add_argument("--rate", type=float, default=1.0, help="Hz; 0 publishes once, latched")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    try:
        cloud = load_cloud(args.file, args.frame)
    except (PointCloudError, OSError) as error:
        print(f"edf publish-cloud: {error}", file=sys.stderr)
        return 1
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import PointCloud2
    from std_msgs.msg import Header

    from edf_ros.ros.pointcloud2 import cloud_to_msg
    from edf_ros.ros.qos import LATCHED
    from edf_ros.ros.spin import run_node

    class CloudPublisher(Node):
        def __init__(self) -> None:
            super().__init__("publish_cloud")
            qos = LATCHED if args.rate <= 0 else qos_profile_sensor_data
            self.publisher = self.create_publisher(PointCloud2, args.topic, qos)
            self.publish()
            if args.rate > 0:
                self.create_timer(1.0 / args.rate, self.publish)
            self.get_logger().info(
                f"publishing {len(cloud)} points from {args.file} on '{args.topic}' "
                f"in frame '{cloud.frame_id}'" + (f" at {args.rate} Hz" if args.rate > 0 else "")
            )

        def publish(self) -> None:
            header = Header(stamp=self.get_clock().now().to_msg(), frame_id=cloud.frame_id)
            self.publisher.publish(cloud_to_msg(cloud, header))

    return run_node(CloudPublisher, "edf publish-cloud", args=[])


if __name__ == "__main__":
    sys.exit(main())
