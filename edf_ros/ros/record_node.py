"""record_node: record demonstrations from a live robot, for ``edf train``.

Keeps the latest message of ``scene_cloud_raw`` and ``grasp_cloud_raw``
(PointCloud2, as the perception node reads them) and of ``gripper_pose``
(PoseStamped, ``T_planning_gripper``). Each std_srvs/Trigger service takes one
of them as a part of the demonstration being recorded, in the order a
demonstration happens:

- ``~/capture_pick_scene``: the scene before the grasp (``scene_cloud_raw``);
- ``~/capture_pick_pose``: the gripper at the grasp (``gripper_pose``);
- ``~/capture_grasp``: the held object in the gripper frame (``grasp_cloud_raw``);
- ``~/capture_place_scene``: the scene to place into (``scene_cloud_raw``);
- ``~/capture_place_pose``: the gripper where it releases (``gripper_pose``);
- ``~/save``: checks the five parts for frame mix-ups and writes the record to
  ``out_dir`` (never over another); ``~/discard`` forgets the parts.

Every answer says what was taken or why not; a bad message, or one older than
``max_message_age_s`` (its source may have stopped; 0 for latched, one-shot
sources), is refused, never recorded, and never stops the node.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_srvs.srv import Trigger

from edf_ros.demonstrations import DemoRecorder, RecorderConfig, RecordError
from edf_ros.perception import PerceptionError
from edf_ros.ros.conversions import pose_msg_to_transform
from edf_ros.ros.parameters import declare_config
from edf_ros.ros.pointcloud2 import PointCloud2Error, msg_to_cloud
from edf_ros.ros.qos import qos_by_name
from edf_ros.ros.spin import run_node

# service name -> (demonstration part, topic whose latest message it takes)
CAPTURES = {
    "capture_pick_scene": ("scene_pick", "scene_cloud_raw"),
    "capture_pick_pose": ("pick_pose", "gripper_pose"),
    "capture_grasp": ("grasp", "grasp_cloud_raw"),
    "capture_place_scene": ("scene_place", "scene_cloud_raw"),
    "capture_place_pose": ("place_pose", "gripper_pose"),
}


class RecordNode(Node):
    def __init__(self) -> None:
        super().__init__("record_node")
        self.config = declare_config(self, RecorderConfig)
        self.recorder = DemoRecorder(self.config)
        input_qos = qos_by_name(self.declare_parameter("input_qos", "sensor_data").value)
        pose_qos = qos_by_name(self.declare_parameter("pose_qos", "reliable").value)
        # a streaming source that stopped leaves its last message behind: refuse it
        self.max_age_s = float(self.declare_parameter("max_message_age_s", 2.0).value)
        self.latest: dict[str, tuple[float, PointCloud2 | PoseStamped]] = {}
        for kind, topic, qos in (
            (PointCloud2, "scene_cloud_raw", input_qos),
            (PointCloud2, "grasp_cloud_raw", input_qos),
            (PoseStamped, "gripper_pose", pose_qos),
        ):
            self.create_subscription(kind, topic, lambda m, t=topic: self._keep(t, m), qos)
        for service, (part, topic) in CAPTURES.items():
            self.create_service(
                Trigger, f"~/{service}", lambda q, r, p=part, t=topic: self.on_capture(p, t, r)
            )
        self.create_service(Trigger, "~/save", self.on_save)
        self.create_service(Trigger, "~/discard", self.on_discard)
        self.get_logger().info(
            f"ready: recording '{self.config.task}' demonstrations into {self.config.out_dir}"
        )

    def _keep(self, topic: str, msg) -> None:
        self.latest[topic] = (time.monotonic(), msg)

    def on_capture(self, part: str, topic: str, response):
        if topic not in self.latest:
            return self._answer(response, False, f"{part}: nothing received on {topic} yet")
        received, msg = self.latest[topic]
        age = time.monotonic() - received
        if self.max_age_s > 0 and age > self.max_age_s:
            return self._answer(
                response,
                False,
                f"{part}: the latest message on {topic} arrived {age:.1f} s ago "
                f"(max_message_age_s {self.max_age_s:g}): has its source stopped?",
            )
        try:
            if isinstance(msg, PoseStamped):
                pose = pose_msg_to_transform(msg.pose)
                text = self.recorder.capture_pose(part, pose, msg.header.frame_id)
            else:
                cloud = msg_to_cloud(msg, max_points=self.config.perception.max_points)
                text = self.recorder.capture_cloud(part, cloud)
        except (PointCloud2Error, PerceptionError, ValueError) as error:
            return self._answer(response, False, f"{part} refused: {error}")
        missing = self.recorder.missing
        return self._answer(
            response, True, f"{text}; still to capture: {', '.join(missing) or 'nothing'}"
        )

    def on_save(self, request, response):
        try:
            path = self.recorder.save()
        except (RecordError, OSError) as error:
            return self._answer(response, False, str(error))
        return self._answer(response, True, f"wrote {path}")

    def on_discard(self, request, response):
        self.recorder.discard()
        return self._answer(response, True, "discarded the captured parts")

    def _answer(self, response, success: bool, message: str):
        response.success, response.message = success, message
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if success:
            self.get_logger().info(message)
        else:
            self.get_logger().warning(message)
        return response


def main(args=None) -> int:
    return run_node(RecordNode, "record_node", args=args)


if __name__ == "__main__":
    sys.exit(main())
