"""edf_interfaces works across real processes on loopback DDS."""

import json
import signal

import numpy as np
import pytest

pytestmark = pytest.mark.ros


def test_sample_poses_round_trip_between_processes(start_process, script_command):
    server = start_process(script_command("sample_poses_test_server.py"), "server")
    server.wait_for("READY")
    client = start_process(script_command("sample_poses_test_client.py"), "client")
    match = client.wait_for(r"^RESULT (.*)$", timeout=60)
    assert client.wait() == 0, client.output
    result = json.loads(match.group(1))

    from_topic = result["from_topic"]
    assert from_topic["success"], from_topic["message"]
    assert from_topic["message"] == "20000 points"
    assert from_topic["frame_ids"] == ["world"] * 4
    assert (
        from_topic["energies"] == sorted(from_topic["energies"])
        and len(from_topic["energies"]) == 4
    )
    np.testing.assert_allclose(from_topic["positions"][0], result["centroid"], atol=1e-4)
    np.testing.assert_allclose(np.diff(np.array(from_topic["positions"])[:, 2]), 0.01, atol=1e-6)

    assert result["inline"] == {"success": True, "message": "20000 points", "count": 2}
    assert result["unknown_task"]["success"] is False
    assert "unknown task 'juggle'" in result["unknown_task"]["message"]

    assert server.stop(signal.SIGINT) == 0, server.output
