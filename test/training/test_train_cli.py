"""edf train's command line: bad arguments fail before any work, with a clear message."""

from edf_ros.cli.train import main


def test_bad_model_section_is_refused_with_a_message(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["--task", "mug", "--demos", str(tmp_path), "--out", str(out)]
    assert main([*args, "--model-section", "place"]) == 1
    assert "STAGE=SECTION" in capsys.readouterr().err
    assert main([*args, "--model-section", "grasp=place"]) == 1
    assert main([*args, "--train-section", "place"]) == 1
    assert "--train-section takes STAGE=SECTION" in capsys.readouterr().err
    assert not out.exists()  # nothing written


def test_missing_demonstrations_are_reported(tmp_path, capsys):
    assert main(["--task", "mug", "--demos", str(tmp_path), "--out", str(tmp_path / "o")]) == 1
    assert "no demonstration records" in capsys.readouterr().err
