"""The mock robot behind mock_robot_node: episodes in sequence, stages with state checks.

A real robot refuses a pick while it holds something and a place with empty
hands; the mock does the same, as failed results with a reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edf_ros.config import load_config
from edf_ros.geometry import PointCloud
from edf_ros.paths import config_path
from edf_ros.sim.config import SCENARIOS, TASKS, SimConfig
from edf_ros.sim.episode import Episode
from edf_ros.sim.tasks import StageResult
from edf_ros.visualization import plot_poses

__all__ = ["MockRobot", "MockRobotConfig"]


@dataclass(frozen=True)
class MockRobotConfig:
    """Which simulated episodes the mock robot runs."""

    task: str = "mug"
    """mug, bowl or bottle."""
    scenario: str = "full"
    """upright, pose, instance, distractor or full."""
    seed: int = 0
    """Seed of the first episode; each reset moves to the next seed."""
    sim_profile: str = "default"
    """Section of config/sim.yaml (cameras, resolution)."""
    image_dir: str = ""
    """If set, a camera image is saved there after every step, for a person to look at."""

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise ValueError(f"task must be one of {TASKS}, got {self.task!r}")
        if self.scenario not in SCENARIOS:
            raise ValueError(f"scenario must be one of {SCENARIOS}, got {self.scenario!r}")


class MockRobot:
    """Runs one :class:`Episode` at a time and keeps what a robot would know."""

    def __init__(self, config: MockRobotConfig) -> None:
        self.config = config
        self.sim_config = load_config(SimConfig, config_path("sim.yaml"), config.sim_profile)
        self.episode: Episode | None = None
        self.seed = config.seed
        self.step = 0
        self.observed: dict[str, PointCloud] = {}  # the clouds last handed out, by kind
        self.candidates: dict[str, tuple[list[np.ndarray], int]] = {}  # ranked, chosen
        self.reset(config.seed)

    @property
    def holding(self) -> bool:
        return self.episode is not None and self.episode.holding

    def reset(self, seed: int | None = None) -> int:
        """Start a new episode (the next seed by default); returns its seed."""
        if self.episode is not None:
            self.episode.close()
            self.seed = self.seed + 1 if seed is None else seed
        elif seed is not None:
            self.seed = seed
        self.episode = Episode(self.config.task, self.config.scenario, self.seed, self.sim_config)
        self.step = 0
        self.observed, self.candidates = {}, {}
        return self.seed

    def scene_cloud(self) -> PointCloud:
        self.observed["scene"] = self.episode.observe_scene()
        return self.observed["scene"]

    def grasp_cloud(self) -> PointCloud:
        self.observed["grasp"] = self.episode.observe_grasp()
        return self.observed["grasp"]

    def pick(self, pose: np.ndarray) -> StageResult:
        if self.holding:
            return StageResult(False, "already holding an object")
        if self.episode.pick_result is not None:
            return StageResult(False, "this episode's pick already ran; reset for a new one")
        return self._after(self.episode.execute_pick(pose), "pick")

    def place(self, pose: np.ndarray) -> StageResult:
        if not self.holding:
            return StageResult(False, "not holding an object")
        return self._after(self.episode.execute_place(pose), "place")

    def feasible_index(self, stage: str, poses: list[np.ndarray]) -> int | None:
        """Index of the best-ranked candidate the robot's planner accepts, None if it
        accepts none. The candidates are kept for the stage's picture (the first marked
        as chosen where none is accepted)."""
        index = self.episode.feasible_index(stage, poses)
        self.candidates[stage] = (list(poses), 0 if index is None else index)
        return index

    def _after(self, result: StageResult, stage: str) -> StageResult:
        self.step += 1
        if self.config.image_dir:
            path = Path(self.config.image_dir) / f"seed{self.seed}_{self.step}_{stage}.png"
            self.save_image(path)
            self.save_candidates_image(
                path.with_name(f"{path.stem}_candidates.png"), stage, result
            )
        self.candidates.pop(stage, None)  # a target sent later was not chosen from these
        return result

    def save_candidates_image(self, path: Path, stage: str, result: StageResult) -> Path | None:
        """The candidates the stage chose from, over the cloud the robot last published,
        the executed one thick; None if the pose came as a target, not from candidates."""
        scene = self.observed.get("scene")
        if stage not in self.candidates or scene is None:
            return None
        poses, index = self.candidates[stage]
        grasp = self.observed.get("grasp") if stage == "place" else None
        verdict = "ok" if result.success else f"FAILED: {result.reason}"
        title = f"{self.config.task} seed {self.seed} {stage}, executed rank {index + 1}"
        return plot_poses(
            path, scene, np.stack(poses), None, grasp, f"{title}: {verdict}", highlight=index
        )

    def save_image(self, path: Path) -> Path:
        """The first scene camera's view now, as a PNG."""
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        path.parent.mkdir(parents=True, exist_ok=True)
        _, images = self.episode.render_scene()
        plt.imsave(path, images[0])
        return path

    def close(self) -> None:
        if self.episode is not None:
            self.episode.close()
            self.episode = None
