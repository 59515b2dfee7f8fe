"""record_node as a real process on loopback DDS: a demonstration played to it part by
part is written as a record that trains; bad parts are refused and the node goes on."""

import re
import signal

import numpy as np
import pytest

from edf_ros.cli.train import load_records, stage_examples
from edf_ros.ros import demo

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_a_demonstration_played_to_the_node_is_recorded(
    start_process, script_command, tmp_path, block_demo
):
    for name in ("scene_pick", "grasp", "scene_place"):
        block_demo[name].save_npz(tmp_path / f"{name}.npz")
    for name in ("pick_pose", "place_pose"):
        np.save(tmp_path / f"{name}.npy", block_demo[name])
    out = tmp_path / "demos"
    node = start_process(
        demo.node_command(
            "edf_ros.ros.record_node",
            [
                "task:=block",
                f"out_dir:={out}",
                "input_qos:=latched",
                "pose_qos:=latched",
                "max_message_age_s:=1.0",
            ],  # fmt: skip
        ),
        "record_node",
    )
    node.wait_for(r"\[record_node\]: ready", timeout=60)
    client = start_process(script_command("record_client.py") + [str(tmp_path)], "client")
    assert client.wait(timeout=120) == 0, client.output
    answers = re.findall(r"^RESULT (\S+) (True|False) (.*)$", client.output, re.MULTILINE)
    verdicts = [(service, ok) for service, ok, _ in answers]
    assert verdicts == [
        ("save", "False"),
        ("capture_pick_scene", "True"),
        ("capture_pick_pose", "True"),
        ("capture_grasp", "True"),
        ("capture_place_scene", "True"),
        ("capture_place_pose", "False"),
        ("capture_place_pose", "True"),
        ("save", "True"),
        ("capture_pick_pose", "False"),
    ], client.output
    assert "not captured yet: scene_pick" in answers[0][2]
    assert "expected 'world'" in answers[5][2]
    assert answers[6][2].endswith("still to capture: nothing")
    (record,) = load_records(out, "block")
    np.testing.assert_allclose(record.pick_pose, block_demo["pick_pose"], atol=1e-9)
    np.testing.assert_allclose(record.place_pose, block_demo["place_pose"], atol=1e-9)
    assert len(record.grasp) > 100 and len(stage_examples([record], "place")) == 1
    assert str(out / "demo_block_000000.npz") in answers[7][2]
    assert "has its source stopped?" in answers[8][2]
    assert node.stop(signal.SIGINT) == 0, node.output
