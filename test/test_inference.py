"""The inference service's settings and policy loading, without ROS."""

import pytest
import torch

from edf_ros import inference
from edf_ros.inference import (
    ContinuousTrigger,
    InferenceConfig,
    default_torch_threads,
    load_policy,
)
from edf_ros.policy import PolicyError


@pytest.mark.parametrize("cores, threads", [({0}, 1), ({0, 1}, 1), ({0, 1, 2, 3}, 3)])
def test_default_torch_threads_leave_a_core_to_the_rest(monkeypatch, cores, threads):
    monkeypatch.setattr("os.sched_getaffinity", lambda pid: cores)
    assert default_torch_threads() == threads


def test_load_policy_sets_the_thread_count_and_reports_a_missing_checkpoint(tmp_path):
    previous = torch.get_num_threads()
    torch.set_num_threads(2)  # so that setting 1 is seen
    try:
        with pytest.raises(PolicyError, match="does not exist"):
            load_policy(InferenceConfig(checkpoint_dir=str(tmp_path / "absent"), torch_threads=1))
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(previous)


@pytest.mark.parametrize("path, builds", [("kernel", True), ("torch", False)])
def test_load_policy_loads_the_kernels_before_any_request(monkeypatch, path, builds):
    """A node must not build the kernels (~30 s each the first time) inside a request."""
    monkeypatch.setenv("EDF_FIELD_KERNEL", path)
    loaded = []
    monkeypatch.setattr(inference, "load_kernels", lambda: loaded.append(1))
    previous = torch.get_num_threads()
    try:
        policy = load_policy(InferenceConfig(task="mug", torch_threads=1))
    finally:
        torch.set_num_threads(previous)
    assert set(policy.models) == {"pick", "place"}
    assert loaded == ([1] if builds else [])


def test_a_burst_with_a_grasp_cloud_asks_for_one_place():
    """After a pick the robot publishes the scene, then the grasp cloud: one place, no pick."""
    trigger = ContinuousTrigger()
    assert trigger.arrived("scene") is True  # opens the burst: its callback decides
    assert trigger.arrived("grasp") is False  # joins it
    assert trigger.decide() == "place"
    with pytest.raises(RuntimeError, match="open burst"):
        trigger.decide()  # decided once


def test_a_lone_cloud_asks_for_its_own_stage_and_a_stream_is_never_starved():
    trigger = ContinuousTrigger()
    assert trigger.arrived("scene") and trigger.decide() == "pick"
    assert trigger.arrived("grasp") and trigger.decide() == "place"
    # scene clouds faster than the settle time: one pick per burst, not none
    stages = []
    for _ in range(3):
        assert trigger.arrived("scene") and not trigger.arrived("scene")
        stages.append(trigger.decide())
    assert stages == ["pick"] * 3
    with pytest.raises(ValueError, match="kind"):
        trigger.arrived("camera")


def test_a_negative_settle_time_is_refused():
    with pytest.raises(ValueError, match="continuous_settle_s"):
        InferenceConfig(continuous_settle_s=-0.1)


def test_num_samples_zero_serves_every_pose_found_and_negatives_are_refused():
    """The mock robot executes the first feasible candidate, as ``edf eval``'s planner
    does over every distinct pose; a default of ten left it none on some places."""
    assert InferenceConfig().num_samples == 0
    with pytest.raises(ValueError, match="num_samples"):
        InferenceConfig(num_samples=-1)
