"""The mock robot's pictures: a camera view after every step, and the candidates it chose from."""

import numpy as np
import pytest

from edf_ros.sim.robot import MockRobot, MockRobotConfig


@pytest.mark.slow
def test_each_step_saves_a_view_and_the_candidates_it_chose_from(tmp_path):
    config = MockRobotConfig(task="mug", scenario="upright", seed=3, sim_profile="ci")
    robot = MockRobot(MockRobotConfig(**{**config.__dict__, "image_dir": str(tmp_path)}))
    try:
        robot.scene_cloud()
        good = robot.episode.expert_pick_pose(rng=np.random.default_rng(0))
        far_away = np.eye(4)
        far_away[:3, 3] = [5.0, 5.0, 5.0]
        candidates = [far_away, good]
        chosen = candidates[robot.feasible_index("pick", candidates)]
        np.testing.assert_array_equal(chosen, good)  # the planner refused the first
        assert robot.pick(chosen).success
        assert (tmp_path / "seed3_1_pick.png").exists()
        picture = tmp_path / "seed3_1_pick_candidates.png"
        assert picture.read_bytes()[:4] == b"\x89PNG"
        # a pose sent as a target, not chosen from candidates: the view only
        robot.place(far_away)
        assert (tmp_path / "seed3_2_place.png").exists()
        assert not (tmp_path / "seed3_2_place_candidates.png").exists()
    finally:
        robot.close()
