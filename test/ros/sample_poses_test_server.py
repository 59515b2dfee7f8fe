"""Test-only SamplePoses server: answers with poses derived from the cloud it gets.

It proves the interface works across processes; the real server is infer_node.
Poses: identity orientation at the cloud's centroid, raised 1 cm per rank;
energy = rank. The message reports the point count of the cloud used.
"""

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from stopped import spin_until_stopped

from edf_interfaces.srv import SamplePoses
from edf_ros.ros.conversions import transforms_to_pose_stamped
from edf_ros.ros.pointcloud2 import PointCloud2Error, msg_to_cloud

LATCHED = QoSProfile(
    depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL
)


class SamplePosesTestServer(Node):
    def __init__(self):
        super().__init__("sample_poses_test_server")
        self.latest_scene = None
        self.create_subscription(PointCloud2, "scene_cloud", self.on_scene, LATCHED)
        self.create_service(
            SamplePoses, "sample_poses", self.on_request, qos_profile=QoSProfile(depth=100)
        )

    def on_scene(self, msg):
        self.latest_scene = msg_to_cloud(msg)

    def on_request(self, request, response):
        try:
            if request.task not in ("pick", "place"):
                raise ValueError(f"unknown task '{request.task}'")
            if request.scene.width * request.scene.height > 0:
                cloud = msg_to_cloud(request.scene)
            elif self.latest_scene is not None:
                cloud = self.latest_scene
            else:
                raise ValueError("no scene cloud received yet")
        except (ValueError, PointCloud2Error) as error:
            response.success, response.message = False, str(error)
            return response
        count = request.num_samples or 5
        transforms = np.repeat(np.eye(4)[None], count, axis=0)
        transforms[:, :3, 3] = cloud.xyz.mean(axis=0)
        transforms[:, 2, 3] += 0.01 * np.arange(count)
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=cloud.frame_id)
        response.poses = transforms_to_pose_stamped(transforms, header)
        response.energies = [float(k) for k in range(count)]
        response.success, response.message = True, f"{len(cloud)} points"
        return response


def main():
    rclpy.init()
    node = SamplePosesTestServer()
    print("READY", flush=True)
    spin_until_stopped(node)


if __name__ == "__main__":
    main()
