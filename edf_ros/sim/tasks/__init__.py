"""The three tasks of the paper, one per file, behind the :class:`Task` interface."""

from edf_ros.sim.tasks.base import DEMO_MODES, GraspCandidate, StageResult, Task
from edf_ros.sim.tasks.bottle import BottleTask
from edf_ros.sim.tasks.bowl import BowlTask
from edf_ros.sim.tasks.mug import MugTask

__all__ = ["DEMO_MODES", "TASKS", "BottleTask", "BowlTask", "GraspCandidate", "MugTask"]
__all__ += ["StageResult", "Task", "make_task"]

TASKS = {"mug": MugTask, "bowl": BowlTask, "bottle": BottleTask}


def make_task(name: str) -> Task:
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose from {sorted(TASKS)}")
    return TASKS[name]()
