"""``edf publish-cloud``: publish a saved cloud as PointCloud2, like a camera driver would.

Reads the project's own ``.npz`` clouds (``PointCloud.save_npz``), PLY files
(through trimesh: vertices and, when present, vertex colours) and PCD files
(through pypcd4: x, y, z and a packed ``rgb`` field or separate r, g, b fields;
ASCII, binary and compressed). Publishes with
sensor-data QoS by default, at ``--rate`` Hz (0: once, latched, then keep serving).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from edf_ros.geometry import PointCloud, PointCloudError


def load_cloud(path: Path, frame: str) -> PointCloud:
    """A PointCloud from ``.npz``, ``.ply`` or ``.pcd``, in ``frame`` (or the file's own)."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        cloud = PointCloud.load_npz(path)
        return PointCloud(cloud.xyz, cloud.rgb, frame or cloud.frame_id)
    if suffix == ".ply":
        import trimesh

        try:
            loaded = trimesh.load(path, process=False)
        except Exception as error:  # trimesh raises many kinds for a bad file
            raise PointCloudError(f"{path}: not a readable PLY file ({error})") from error
        xyz = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))))
        colours = getattr(loaded, "colors", None)
        if colours is None and hasattr(loaded, "visual"):
            colours = getattr(loaded.visual, "vertex_colors", None)
        rgb = None
        if colours is not None and len(colours) == len(xyz):
            rgb = np.asarray(colours)[:, :3] / 255.0
        return PointCloud(xyz, rgb, frame or "world")
    if suffix == ".pcd":
        return _load_pcd(path, frame)
    raise PointCloudError(
        f"{path}: unsupported cloud file type '{suffix}' (use .npz, .ply or .pcd)"
    )


def _load_pcd(path: Path, frame: str) -> PointCloud:
    from pypcd4 import PointCloud as PcdCloud

    try:
        pcd = PcdCloud.from_path(path)
    except Exception as error:  # pypcd4 raises many kinds for a bad file
        raise PointCloudError(f"{path}: not a readable PCD file ({error})") from error
    fields = set(pcd.fields)
    if not {"x", "y", "z"} <= fields:
        raise PointCloudError(f"{path}: PCD file has no x, y, z fields ({sorted(fields)})")
    xyz = pcd.numpy(("x", "y", "z")).astype(np.float64)
    rgb = None
    if "rgb" in fields:
        rgb = PcdCloud.decode_rgb(pcd.numpy(("rgb",))[:, 0].astype(np.float32)) / 255.0
    elif {"r", "g", "b"} <= fields:
        rgb = pcd.numpy(("r", "g", "b")).astype(np.float64)
        rgb = rgb / 255.0 if rgb.max(initial=0) > 1 else rgb
    finite = np.isfinite(xyz).all(axis=1)  # unorganized view of an organized, non-dense cloud
    return PointCloud(xyz[finite], None if rgb is None else rgb[finite], frame or "world")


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
