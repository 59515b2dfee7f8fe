"""``edf demos`` and ``edf sim show`` end to end, on the CI profile."""

import pytest

from edf_ros.cli import main
from edf_ros.sim.demos import load_record


@pytest.mark.slow
def test_demos_cli_writes_loadable_records(tmp_path, capsys):
    assert (
        main(
            [
                "demos",
                "--task",
                "mug",
                "--n",
                "2",
                "--mode",
                "rim",
                "--out",
                str(tmp_path),
                "--profile",
                "ci",
            ]
        )
        == 0
    )
    files = sorted(tmp_path.glob("demo_*.npz"))
    assert len(files) == 2
    record = load_record(files[0])
    assert record.task == "mug" and record.meta["mode"] == "rim"
    assert len(record.scene_pick) > 500 and len(record.grasp) > 100
    assert record.scene_pick.frame_id == "world" and record.grasp.frame_id == "gripper"


def test_sim_show_writes_a_picture(tmp_path):
    out = tmp_path / "scene.png"
    assert (
        main(
            [
                "sim",
                "show",
                "--task",
                "bottle",
                "--scenario",
                "distractor",
                "--seed",
                "3",
                "--out",
                str(out),
                "--profile",
                "ci",
            ]
        )
        == 0
    )
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_bad_config_is_reported(tmp_path, capsys):
    bad = tmp_path / "sim.yaml"
    bad.write_text("ci:\n  cameras:\n    scene_width: 2\n")
    with pytest.raises(SystemExit):
        main(
            [
                "sim",
                "show",
                "--out",
                str(tmp_path / "x.png"),
                "--config",
                str(bad),
                "--profile",
                "ci",
            ]
        )
    assert "scene_width" in capsys.readouterr().err


def test_sweep_reports_per_cell_with_reasons(ci_config):
    from edf_ros.sim.sweep import format_table, parse_seeds, sweep

    assert parse_seeds("3:6") == [3, 4, 5] and parse_seeds("1,4") == [1, 4]
    with pytest.raises(ValueError, match="seeds"):
        parse_seeds("a:b")
    seen = []
    report = sweep(["mug"], ["upright"], [0], ci_config, on_result=lambda *r: seen.append(r))
    (cell,) = report["cells"]
    assert (cell["task"], cell["scenario"], cell["n"]) == ("mug", "upright", 1)
    assert cell["successes"] == 1, cell["failed_seeds"]
    assert len(seen) == 1 and "mug" in format_table(report)
