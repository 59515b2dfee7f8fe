"""Waits for the first ExecutionResult and prints it as one JSON line."""

import sys

from first_message import print_first_message

from edf_interfaces.msg import ExecutionResult
from edf_ros.ros.qos import RESULTS


def summary(msg) -> dict:
    return {
        "task": msg.task,
        "success": msg.success,
        "reason": msg.reason,
        "frame_id": msg.pose.header.frame_id,
        "position": [msg.pose.pose.position.x, msg.pose.pose.position.y, msg.pose.pose.position.z],
    }


if __name__ == "__main__":
    sys.exit(
        print_first_message(
            "execution_result_listener",
            ExecutionResult,
            "execution_result",
            RESULTS,
            summary,
        )
    )
