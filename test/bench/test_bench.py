"""``edf bench --quick`` produces a well-formed report (no timing assertions)."""

import json
import subprocess
import sys

import pytest

pytestmark = pytest.mark.slow

TOP_KEYS = {
    "format_version", "mode", "date", "device", "machine", "load_average", "config",
    "peak_memory_method", "observation", "models", "perception", "inference", "schedules",
    "scaling", "training", "ros", "notes", "section_seconds", "total_seconds",
}  # fmt: skip
STAGE_KEYS = {"encode_scene", "encode_grasp", "mh", "langevin", "refine", "merge", "total"}


def test_quick_bench_writes_json_markdown_and_plot(tmp_path):
    # A process of its own: the bench sets torch's thread count and starts ROS children.
    command = "import sys; from edf_ros.cli import main; sys.exit(main(sys.argv[1:]))"
    run = subprocess.run(
        [sys.executable, "-c", command, "bench", "--quick", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    report = json.loads((tmp_path / "bench.json").read_text())
    assert TOP_KEYS <= set(report)
    assert report["mode"] == "quick"
    for key in ("logical_cores", "torch_threads", "torch", "python", "e3nn"):
        assert key in report["machine"]
    assert len(report["load_average"]["start"]) == 3
    for stage in ("pick", "place"):
        timings = report["inference"]["default"][stage]
        assert STAGE_KEYS <= set(timings)
        assert {"median", "min", "max", "q1", "q3", "n"} <= set(timings["total"])
        assert report["schedules"]["ratios_to_default"]["paper_schedule"][stage]["total"] > 0
    assert {"default", "paper_schedule"} <= set(report["schedules"]["configurations"])
    for axis, name in (("scene_size", "raw_points"), ("samples", "samples")):
        rows = report["scaling"][axis]["rows"]
        assert len(rows) >= 2 and all(name in r and r["peak_rss_mb"] > 0 for r in rows)
        assert "loglog_slope" in report["scaling"][axis]["total"]
    assert {r["raw_points"] for r in report["perception"]} == set(report["config"]["scene_sizes"])
    for stage in ("pick", "place"):
        training = report["training"]["stages"][stage]
        assert training["finished_model_s_extrapolated"] > 0
        assert training["recipe"].endswith("models/mug")  # the shipped model's own recipe
    ros = report["ros"]
    assert "error" not in ros, ros.get("error")
    assert ros["startup_until_service_seen_s"] > 0 and ros["peak_rss_mb"] > 0
    assert ros["stages"]["pick"]["successes"] == ros["stages"]["pick"]["calls"]
    assert ros["stages"]["place"]["ros_overhead"]["n"] >= 1
    for name in ("perception_node", "mock_robot_node"):
        node = ros["other_nodes"][name]
        assert "error" not in node, node.get("error")
        assert node["startup_until_ready_log_s"] > 0 and node["peak_rss_mb"] > 0
    markdown = (tmp_path / "bench.md").read_text()
    assert markdown.startswith("# edf bench (quick)") and "| stage |" in markdown
    assert (tmp_path / "bench.png").stat().st_size > 0
