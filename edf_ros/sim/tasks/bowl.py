"""Bowl task: pick a bowl by its rim, place it upright on a plate."""

from __future__ import annotations

from edf_ros.sim.objects import ShapeParams
from edf_ros.sim.tasks.base import GraspCandidate, rim_grasps
from edf_ros.sim.tasks.plate import PlateTask

__all__ = ["BowlTask"]


class BowlTask(PlateTask):
    """Bowls have no handle: every demonstration mode grasps the rim.

    ``fixed`` always takes the rim spot on the bowl's ``+x`` side (the bowl is
    symmetric, so "the same spot" is the same spot relative to its yaw);
    ``rim`` and ``rim_or_handle`` take any rim spot.
    """

    name = "bowl"

    def grasp_candidates(self, params: ShapeParams, mode: str) -> list[GraspCandidate]:
        d = params.dims
        return rim_grasps(d["radius"] - d["wall"] / 2, d["depth"], 0.015, preferred_angle=0.0)

    def lying_probability(self) -> float:
        return 0.0  # a bowl on its side rolls away; ``pose`` tilts it on a support instead
