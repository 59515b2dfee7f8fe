"""The scripted expert solves every task in every scenario (so the tasks are solvable)."""

import pytest

from edf_ros.sim import SCENARIOS, Episode
from edf_ros.sim.demos import run_expert
from edf_ros.sim.tasks import DEMO_MODES


@pytest.mark.parametrize("task", ["mug", "bowl", "bottle"])
def test_expert_upright(ci_config, task):
    record, reason = run_expert(task, "upright", 0, "rim", ci_config, observe=False)
    assert record is not None, reason


@pytest.mark.slow
@pytest.mark.parametrize("task", ["mug", "bowl", "bottle"])
@pytest.mark.parametrize("scenario", SCENARIOS)
def test_expert_succeeds_on_a_sample_of_seeds(ci_config, task, scenario):
    outcomes = [
        run_expert(task, scenario, seed, "rim", ci_config, observe=False) for seed in range(3)
    ]
    successes = sum(record is not None for record, _ in outcomes)
    assert successes >= 2, [reason for _, reason in outcomes]


@pytest.mark.parametrize("mode", DEMO_MODES)
def test_modes_give_feasible_grasps(ci_config, mode):
    with Episode("mug", "upright", 2, ci_config) as episode:
        assert episode.expert_pick_pose(mode) is not None
    with pytest.raises(ValueError, match="mode"):
        with Episode("mug", "upright", 2, ci_config) as episode:
            episode.expert_pick_pose("everywhere")


def test_hung_mug_stays_hung(ci_config):
    with Episode("mug", "upright", 1, ci_config) as episode:
        assert episode.execute_pick(episode.expert_pick_pose("rim"))
        assert episode.execute_place(episode.expert_place_pose())
        # five more simulated seconds: still on the peg, off the table, at rest
        for _ in range(5):
            result = episode.task.check_place(episode.world, ci_config.execution)
            assert result, result.reason
