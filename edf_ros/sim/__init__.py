"""Simulated pick-and-place world (PyBullet): tasks, instances, cameras, expert, records.

Imports neither the model (``edf_ros.model``) nor ROS. The evaluation runner
and the mock robot talk to :class:`Episode`; poses are ``T_world_gripper``
(4, 4) transforms of the gripper frame documented in
:mod:`edf_ros.sim.gripper` (origin between the fingertips, ``+z`` approach,
``+y`` closing axis).
"""

from edf_ros.sim.config import SCENARIOS, TASKS, CameraRig, ExecutionConfig, SimConfig
from edf_ros.sim.episode import Episode
from edf_ros.sim.gripper import GripperConfig
from edf_ros.sim.tasks import DEMO_MODES, StageResult

__all__ = [
    "DEMO_MODES",
    "SCENARIOS",
    "TASKS",
    "CameraRig",
    "Episode",
    "ExecutionConfig",
    "GripperConfig",
    "SimConfig",
    "StageResult",
]
