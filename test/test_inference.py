"""The inference service's settings and policy loading, without ROS."""

import pytest
import torch

from edf_ros.inference import InferenceConfig, default_torch_threads, load_policy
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
