"""mock_robot_node: a PyBullet robot and camera bridge for the EDF pipeline.

Publishes the scene cloud (planning frame) on ``scene_cloud_raw``; executes
``pick_target`` / ``place_target`` poses, or the best feasible of the ranked
``pick_candidates`` / ``place_candidates``; where its planner accepts none of them it
asks the sampling service for new ones (``replans`` times, as ``edf eval`` does) before
it executes the best-ranked. After a pick it publishes the scene then the grasp cloud
(gripper frame) on ``grasp_cloud_raw``; it reports every stage on
``execution_result``. ``~/reset`` (std_srvs/Trigger) starts the next seeded episode.
"""

from __future__ import annotations

import sys

from geometry_msgs.msg import PoseArray, PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from edf_interfaces.msg import ExecutionResult
from edf_interfaces.srv import SamplePoses
from edf_ros.ros.conversions import pose_msg_to_transform, transform_to_pose_msg
from edf_ros.ros.parameters import declare_config
from edf_ros.ros.pointcloud2 import cloud_to_msg
from edf_ros.ros.qos import LATCHED, RESULTS
from edf_ros.ros.spin import run_node
from edf_ros.sim.robot import MockRobot, MockRobotConfig


class MockRobotNode(Node):
    def __init__(self) -> None:
        super().__init__("mock_robot_node")
        self.config = declare_config(self, MockRobotConfig)
        self.planning_frame = self.declare_parameter("planning_frame", "world").value
        self.robot = MockRobot(self.config)
        self.clouds = {
            k: self.create_publisher(PointCloud2, f"{k}_cloud_raw", LATCHED)
            for k in ("scene", "grasp")
        }
        self.results = self.create_publisher(ExecutionResult, "execution_result", RESULTS)
        # 'target': execute each PoseStamped on <stage>_target; 'candidates': take the ranked
        # PoseArray on <stage>_candidates and execute the best one the planner accepts.
        self.input = self.declare_parameter("input", "target").value
        if self.input not in ("target", "candidates"):
            raise ValueError(f"input must be 'target' or 'candidates', got {self.input!r}")
        for stage in ("pick", "place"):
            if self.input == "target":
                self.create_subscription(
                    PoseStamped,
                    f"{stage}_target",
                    lambda m, s=stage: self.on_target(s, m),
                    LATCHED,
                )
            else:
                self.create_subscription(
                    PoseArray,
                    f"{stage}_candidates",
                    lambda m, s=stage: self.on_candidates(s, m),
                    LATCHED,
                )
        # Where the planner accepts no candidate: sample again from this service (empty
        # clouds: the latest it received; seed 0: a fresh seed), up to `replans` times.
        self.replans = self.declare_parameter("replans", 2).value
        if self.replans < 0:
            raise ValueError(f"replans must be >= 0, got {self.replans}")
        service = self.declare_parameter("sample_service", "/infer_node/sample_poses").value
        self.sampler = self.create_client(SamplePoses, service)
        self.create_service(Trigger, "~/reset", self.on_reset)
        self.publish_cloud("scene", self.robot.scene_cloud())
        self.get_logger().info(
            f"ready: {self.config.task}/{self.config.scenario} seed {self.robot.seed}"
        )

    def publish_cloud(self, kind: str, cloud) -> None:
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=cloud.frame_id)
        self.clouds[kind].publish(cloud_to_msg(cloud, header))

    def on_candidates(self, stage: str, msg: PoseArray) -> None:
        if not msg.poses:
            return
        if stage == "pick" and self.robot.holding:  # its planner refuses every pick then
            self.get_logger().info("ignoring pick_candidates: already holding an object")
            return
        try:
            poses = [pose_msg_to_transform(p) for p in msg.poses]
        except ValueError as error:
            self.report(stage, False, str(error), PoseStamped(header=msg.header))
            return
        self.choose(stage, msg.header, poses, self.replans)

    def choose(self, stage: str, header: Header, poses: list, replans_left: int) -> None:
        """Execute the best feasible of ``poses``, or ask for new ones while none is and
        replans are left; the best-ranked when none is feasible and none are left."""
        index = self.robot.feasible_index(stage, poses)
        if index is None and replans_left > 0:
            if self.sampler.service_is_ready():
                attempt = self.replans - replans_left + 1
                self.get_logger().info(
                    f"{stage}: the planner accepts none of {len(poses)} candidates; "
                    f"sampling again ({attempt} of {self.replans})"
                )
                episode = (self.robot.seed, self.robot.step)
                future = self.sampler.call_async(SamplePoses.Request(task=stage))
                future.add_done_callback(
                    lambda f: self.on_resampled(stage, header, poses, replans_left, episode, f)
                )
                return
            self.get_logger().warning(
                f"{stage}: the planner accepts none of the candidates and the sampling "
                f"service {self.sampler.srv_name} is not available: executing the best-ranked"
            )
        self.execute(stage, header, poses[0 if index is None else index])

    def execute(self, stage: str, header: Header, pose) -> None:
        self.on_target(stage, PoseStamped(header=header, pose=transform_to_pose_msg(pose)))

    def on_resampled(self, stage, header, previous, replans_left, episode, future) -> None:
        if (self.robot.seed, self.robot.step) != episode:
            self.get_logger().warning(f"{stage}: new samples arrived after the episode moved on")
            return
        response = future.result()
        problem = ""
        if response is None or not response.success:
            problem = response.message if response is not None else "no response"
        elif not response.poses:
            problem = "no poses"
        elif response.poses[0].header.frame_id != self.planning_frame:
            problem = f"poses in frame '{response.poses[0].header.frame_id}'"
        if problem:
            self.get_logger().warning(
                f"{stage}: sampling again failed ({problem}): executing the best-ranked"
            )
            self.execute(stage, header, previous[0])  # the planner refused all of them
            return
        try:
            poses = [pose_msg_to_transform(p.pose) for p in response.poses]
        except ValueError as error:
            self.get_logger().warning(f"{stage}: sampled poses malformed ({error})")
            self.execute(stage, header, previous[0])
            return
        self.choose(stage, response.poses[0].header, poses, replans_left - 1)

    def on_target(self, stage: str, msg: PoseStamped) -> None:
        if msg.header.frame_id != self.planning_frame:
            self.report(
                stage,
                False,
                f"pose in frame '{msg.header.frame_id}', expected '{self.planning_frame}'",
                msg,
            )
            return
        try:
            pose = pose_msg_to_transform(msg.pose)
        except ValueError as error:
            self.report(stage, False, str(error), msg)
            return
        if stage == "pick" and self.robot.holding:
            self.get_logger().info("ignoring pick_target: already holding an object")
            return
        result = self.robot.pick(pose) if stage == "pick" else self.robot.place(pose)
        self.report(stage, result.success, result.reason, msg)
        if stage == "pick" and result.success:
            # Both rendered before either goes out: a continuous infer_node makes one
            # decision of the clouds that arrive within its settle time (0.1 s), and the
            # grasp's six cameras took about that long between the two, so the scene
            # alone could arrive first and start a second pick.
            scene, grasp = self.robot.scene_cloud(), self.robot.grasp_cloud()
            self.publish_cloud("scene", scene)
            self.publish_cloud("grasp", grasp)

    def report(self, stage: str, success: bool, reason: str, target: PoseStamped) -> None:
        header = Header(stamp=self.get_clock().now().to_msg(), frame_id=self.planning_frame)
        self.results.publish(
            ExecutionResult(header=header, task=stage, success=success, reason=reason, pose=target)
        )
        # One call site per severity: rclpy refuses a severity change at the same call site.
        if success:
            self.get_logger().info(f"{stage} succeeded")
        else:
            self.get_logger().warning(f"{stage} failed: {reason}")

    def on_reset(self, request, response):
        seed = self.robot.reset()
        self.publish_cloud("scene", self.robot.scene_cloud())
        response.success, response.message = True, f"episode seed {seed}"
        return response

    def destroy_node(self) -> None:
        self.robot.close()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(MockRobotNode, "mock_robot_node", args=args)


if __name__ == "__main__":
    sys.exit(main())
