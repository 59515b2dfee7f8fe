"""edf publish-cloud: publishing a saved cloud on loopback DDS (reading files:
test/geometry/test_cloud_files.py)."""

import json
import signal
import sys

import numpy as np
import pytest

from edf_ros.geometry import PointCloud


@pytest.mark.ros
def test_publish_cloud_reaches_a_subscriber(start_process, script_command, tmp_path):
    rng = np.random.default_rng(1)
    PointCloud(rng.uniform(size=(20000, 3)), np.full((20000, 3), 0.25), "world").save_npz(
        tmp_path / "scene.npz"
    )
    listener = start_process(script_command("cloud_listener.py") + ["recorded_cloud"], "listener")
    listener.wait_for("LISTENING", timeout=60)
    publisher = start_process(
        [
            sys.executable,
            "-m",
            "edf_ros.cli",
            "publish-cloud",
            str(tmp_path / "scene.npz"),
            "--topic",
            "recorded_cloud",
            "--rate",
            "5",
        ],
        "publisher",
    )
    result = json.loads(listener.wait_for(r"^RESULT (.*)$", timeout=60).group(1))
    assert result["points"] == 20000 and result["frame"] == "world"
    np.testing.assert_allclose(result["mean_rgb"], 0.25, atol=0.01)
    assert publisher.stop(signal.SIGINT) == 0, publisher.output
