"""Bottle task: pick a bottle by its cap or neck, place it upright on a plate."""

from __future__ import annotations

import numpy as np

from edf_ros.sim.objects import ShapeParams
from edf_ros.sim.tasks.base import GraspCandidate, gripper_frame
from edf_ros.sim.tasks.plate import PlateTask

__all__ = ["BottleTask"]


class BottleTask(PlateTask):
    """Bottle grasps.

    ``fixed``: over the cap along the bottle's axis, fingers along the object's
    ``y`` axis. ``rim``: over the cap at any roll (every 15 deg), straight or tilted 20 deg.
    ``rim_or_handle``: those, or from the side around the neck.
    """

    name = "bottle"

    def grasp_candidates(self, params: ShapeParams, mode: str) -> list[GraspCandidate]:
        d = params.dims
        top = d["body_height"] + d["shoulder"] + d["neck_height"]
        axis = np.array([0, 0, 1.0])
        out = []
        # every 15 deg of roll: a slim bottle lying on the table has its cap only
        # 25 mm up, and the open palm clears the table only within ~8 deg of level
        for roll in np.radians(np.arange(0, 180, 15)):
            closing = np.array([-np.sin(roll), np.cos(roll), 0.0])
            for tilt in (0.0, np.radians(20)):
                side = np.cross(closing, axis)
                approach = -np.cos(tilt) * axis + np.sin(tilt) * side
                origin = np.array([0, 0, top]) + 0.02 * approach
                out.append(
                    GraspCandidate(gripper_frame(origin, approach, closing), "cap", roll + tilt)
                )
        if mode == "rim_or_handle":
            z = d["body_height"] + d["shoulder"] + 0.5 * (d["neck_height"] - d["cap_height"])
            for yaw in np.radians(np.arange(0, 360, 45)):
                approach = -np.array([np.cos(yaw), np.sin(yaw), 0.0])
                T = gripper_frame(np.array([0, 0, z]), approach, np.cross(axis, approach))
                out.append(GraspCandidate(T, "neck", 10.0 + yaw))
        return out
