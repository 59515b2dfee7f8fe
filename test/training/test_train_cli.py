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


def test_restarts_train_every_seed_and_keep_the_best_fitting_one(tmp_path, capsys):
    """A tiny pick stage trained twice from one recorded demonstration: both runs are
    kept aside, the stage's checkpoint is the chosen one's, and the output says which."""
    import json

    import yaml

    from edf_ros.cli import main as edf

    from ..test_record_demo import argv, write_clouds

    write_clouds(tmp_path)
    assert edf(argv(tmp_path)) == 0
    encoder = {"irreps_hidden": "4x0e+2x1o", "lmax": 1, "num_layers": 1, "radial_hidden": 8}
    model = {"mode": "pick", "descriptor_irreps": "4x0e+2x1o", "scene_encoder": encoder}
    (tmp_path / "model.yaml").write_text(yaml.safe_dump({"pick": model}))
    train = {
        "iterations": 2, "checkpoint_every": 1, "seed": 3,
        "negatives": {"num_near": 8, "num_far": 8, "num_model": 0},
        "restarts": {"count": 2, "sampler": "train_negatives"},
    }  # fmt: skip
    (tmp_path / "train.yaml").write_text(yaml.safe_dump({"pick": train}))
    out = tmp_path / "ckpt"
    code = main([
        "--task", "block", "--demos", str(tmp_path / "demos"), "--out", str(out),
        "--stages", "pick", "--model-config", str(tmp_path / "model.yaml"),
        "--train-config", str(tmp_path / "train.yaml"), "--no-progress",
    ])  # fmt: skip
    assert code == 0
    summary = json.loads((out / "pick_restarts.json").read_text())
    assert [run["seed"] for run in summary["runs"]] == [3, 4]
    chosen = out / "pick_restarts" / f"seed{summary['chosen_seed']}" / "pick.pt"
    assert (out / "pick.pt").read_bytes() == chosen.read_bytes()
    printed = capsys.readouterr().out
    assert f"seed {summary['chosen_seed']}: its best sampled poses" in printed
    assert "<- kept" in printed
    assert yaml.safe_load((out / "pick_train.yaml").read_text())["restarts"]["count"] == 2
