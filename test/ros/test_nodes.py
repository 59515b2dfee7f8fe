"""The three nodes as real processes on loopback DDS."""

import json
import signal
import time

import pytest
import torch
import yaml

from edf_ros.model import EDFConfig, EDFModel, save_checkpoint
from edf_ros.model._config import EncoderConfig
from edf_ros.ros import demo

pytestmark = [pytest.mark.ros, pytest.mark.slow]

FAST_SCHEDULE = {
    "num_chains": 48,
    "mh_steps": 10,
    "langevin_steps": 3,
    "refine_steps": 3,
}


def node_command(module, *parameters):
    return demo.node_command(module, list(parameters))


@pytest.fixture(scope="module")
def tiny_models(tmp_path_factory):
    """Random-weight pick and place checkpoints of a small model, and a fast schedule."""
    folder = tmp_path_factory.mktemp("models")
    encoder = EncoderConfig(irreps_hidden="8x0e+4x1o+2x2e", lmax=2, num_layers=1, radial_hidden=16)
    for mode in ("pick", "place"):
        torch.manual_seed(0)
        config = EDFConfig(
            mode=mode,
            descriptor_irreps="8x0e+4x1o+2x2e",
            scene_encoder=encoder,
            grasp_encoder=encoder,
            num_query_points=2,
        )
        save_checkpoint(EDFModel(config), folder / f"{mode}.pt")
    (folder / "sampling.yaml").write_text(yaml.safe_dump({"test": FAST_SCHEDULE}))
    return folder


def infer_node(start_process, models, *extra):
    process = start_process(
        node_command(
            "edf_ros.ros.infer_node",
            f"checkpoint_dir:={models}",
            f"sampling_file:={models / 'sampling.yaml'}",
            "sampler:=test",
            *extra,
        ),
        "infer_node",
    )
    process.wait_for(r"\[infer_node\]: ready", timeout=60)
    return process


def test_sample_poses_service_answers_good_and_bad_requests(
    start_process, script_command, tiny_models
):
    node = infer_node(start_process, tiny_models)
    client = start_process(
        script_command("sample_poses_cases_client.py") + ["infer_node"], "client"
    )
    result = json.loads(client.wait_for(r"^RESULT (.*)$", timeout=400).group(1))
    assert client.wait() == 0

    assert not result["no_scene_yet"]["success"]
    assert "no scene cloud" in result["no_scene_yet"]["message"]
    pick = result["pick"]
    assert pick["success"], pick["message"]
    assert pick["count"] == 5 and pick["frames"] == ["world"]
    assert pick["energies"] == sorted(pick["energies"]) and pick["inference_time"] > 0
    assert result["pick_latest"]["success"] and result["pick_latest"]["count"] == 3
    assert result["place"]["success"] and result["place"]["count"] == 4, result["place"]
    assert (
        not result["malformed"]["success"]
        and "expected row_step" in result["malformed"]["message"]
    )
    assert (
        not result["wrong_frame"]["success"] and "camera_link" in result["wrong_frame"]["message"]
    )
    assert not result["unknown_task"]["success"]
    assert "unknown task 'juggle'" in result["unknown_task"]["message"]
    assert not result["out_of_workspace"]["success"]
    assert "after cropping" in result["out_of_workspace"]["message"]
    assert result["huge"]["success"] and result["huge"]["count"] == 2, result["huge"]
    assert result["good_after_errors"]["success"]

    concurrent = result["concurrent"]
    assert all(c["done"] for c in concurrent)
    served = [c for c in concurrent if c["success"]]
    busy = [c for c in concurrent if not c["success"]]
    assert served, concurrent
    assert all(c["count"] == c["asked"] for c in served), served  # each answer is its own
    assert all(c["message"].startswith("busy") for c in busy), busy
    assert node.process.poll() is None
    assert node.stop(signal.SIGTERM) == 0, node.output


def test_missing_checkpoint_is_reported_and_the_node_exits_non_zero(start_process, tmp_path):
    process = start_process(
        node_command("edf_ros.ros.infer_node", f"checkpoint_dir:={tmp_path / 'nowhere'}"), "infer"
    )
    assert process.wait(timeout=60) != 0
    assert f"{tmp_path / 'nowhere'}" in process.output and "does not exist" in process.output


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_nodes_stop_cleanly_on_signals(start_process, tiny_models, sig):
    perception = start_process(node_command("edf_ros.ros.perception_node"), "perception")
    perception.wait_for(r"\[perception_node\]: ready", timeout=60)
    robot = start_process(
        node_command("edf_ros.ros.mock_robot_node", "sim_profile:=ci", "scenario:=upright"),
        "robot",
    )
    robot.wait_for(r"\[mock_robot_node\]: ready", timeout=90)
    infer = infer_node(start_process, tiny_models)
    for process in (perception, robot, infer):
        assert process.stop(sig) == 0, process.output


def test_one_episode_runs_to_an_execution_result(start_process, script_command, tiny_models):
    start_process(node_command("edf_ros.ros.perception_node", "input_qos:=latched"), "perception")
    infer_node(start_process, tiny_models, "continuous:=true")
    listener = start_process(script_command("execution_result_listener.py"), "listener")
    listener.wait_for("LISTENING", timeout=60)
    start_process(
        node_command("edf_ros.ros.mock_robot_node", "sim_profile:=ci", "scenario:=upright"),
        "robot",
    )
    result = json.loads(listener.wait_for(r"^RESULT (.*)$", timeout=180).group(1))
    assert result["task"] == "pick"
    assert result["success"] or result["reason"], result
    assert result["frame_id"] == "world"


def test_continuous_mode_answers_a_scene_and_grasp_burst_with_one_place(
    start_process, script_command, tiny_models
):
    infer = infer_node(start_process, tiny_models, "continuous:=true")
    burst = start_process(script_command("cloud_burst.py"), "burst")
    burst.wait_for("PUBLISHED", timeout=60)
    infer.wait_for(r"place_target published", timeout=120)
    time.sleep(1.0)  # a pick started by the scene cloud would be logged by now
    assert "pick_target published" not in infer.output, infer.output
    assert "continuous" not in infer.output, infer.output  # no warning either


def test_a_monitor_that_joins_late_still_gets_the_result(start_process, script_command):
    # CI saw the robot report a pick before DDS had matched a listener started earlier;
    # results are transient-local so the match delivers them. Joining after the report
    # is the same race, made certain.
    robot = start_process(
        node_command("edf_ros.ros.mock_robot_node", "sim_profile:=ci", "scenario:=upright"),
        "robot",
    )
    robot.wait_for(r"\[mock_robot_node\]: ready", timeout=90)
    start_process(script_command("pose_publisher.py") + ["pick_target", "camera_link"], "pose")
    robot.wait_for(r"pick failed: pose in frame 'camera_link'", timeout=60)
    listener = start_process(script_command("execution_result_listener.py"), "listener")
    result = json.loads(listener.wait_for(r"^RESULT (.*)$", timeout=60).group(1))
    assert result["task"] == "pick" and not result["success"]
    assert "camera_link" in result["reason"], result


FAR_AWAY = ["5.0", "5.0", "5.0"]  # outside the gripper's reach: the planner refuses it


def candidates_robot(start_process, *parameters):
    robot = start_process(
        node_command(
            "edf_ros.ros.mock_robot_node",
            "sim_profile:=ci",
            "scenario:=upright",
            "input:=candidates",
            *parameters,
        ),
        "robot",
    )
    robot.wait_for(r"\[mock_robot_node\]: ready", timeout=90)
    return robot


def listen_and_send_far_candidates(start_process, script_command):
    """Start a result listener, then publish one unreachable pick candidate."""
    listener = start_process(script_command("execution_result_listener.py"), "listener")
    listener.wait_for("LISTENING", timeout=60)
    start_process(
        script_command("pose_array_publisher.py") + ["pick_candidates", "world", *FAR_AWAY],
        "candidates",
    )
    return listener


def test_a_robot_whose_planner_accepts_no_candidate_asks_for_new_ones(
    start_process, script_command, tiny_models
):
    perception = start_process(
        node_command("edf_ros.ros.perception_node", "input_qos:=latched"), "perception"
    )
    infer_node(start_process, tiny_models)
    robot = candidates_robot(start_process, "replans:=2")
    perception.wait_for(r"scene cloud: \d+ -> \d+ points", timeout=60)
    time.sleep(2.0)  # the processed scene reaches infer_node, the sampling's latest cloud
    listener = listen_and_send_far_candidates(start_process, script_command)
    robot.wait_for(r"pick: the planner accepts none of 1 candidates; sampling again \(1 of 2\)")
    result = json.loads(listener.wait_for(r"^RESULT (.*)$", timeout=180).group(1))
    assert result["task"] == "pick" and result["frame_id"] == "world", result
    assert result["position"] != [5.0, 5.0, 5.0], (result, robot.output)  # a new sample's


def test_without_a_sampling_service_the_robot_executes_the_best_ranked(
    start_process, script_command
):
    robot = candidates_robot(start_process, "sample_service:=/no_such_service")
    listener = listen_and_send_far_candidates(start_process, script_command)
    robot.wait_for(r"service /no_such_service is not available: executing the best-ranked")
    result = json.loads(listener.wait_for(r"^RESULT (.*)$", timeout=60).group(1))
    assert result["position"] == [5.0, 5.0, 5.0] and not result["success"], result
    assert "unreachable" in result["reason"], result
