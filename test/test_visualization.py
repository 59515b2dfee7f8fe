"""Pictures of sampled poses (edf_ros.visualization) and ``edf infer`` end to end."""

import json

import numpy as np
import pytest
import torch

from edf_ros.cli import main
from edf_ros.geometry import PointCloud
from edf_ros.model import EDFConfig, EDFModel, save_checkpoint
from edf_ros.model._config import EncoderConfig
from edf_ros.visualization import GRIPPER_SEGMENTS_M, energy_badness, gripper_lines, plot_poses

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_gripper_lines_move_the_outline_with_each_pose():
    turn = np.eye(4)
    turn[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]  # 90 deg about z
    turn[:3, 3] = [0.1, 0.2, 0.3]
    lines = gripper_lines(np.stack((np.eye(4), turn)))
    assert lines.shape == (2, len(GRIPPER_SEGMENTS_M), 2, 3)
    np.testing.assert_allclose(lines[0], GRIPPER_SEGMENTS_M)
    # the first finger's tip, at y = -opening / 2 in the gripper frame, goes to +x
    np.testing.assert_allclose(lines[1, 0, 0], [0.1 + 0.04, 0.2, 0.3], atol=1e-12)


def test_energy_badness_runs_from_the_best_to_the_worst():
    np.testing.assert_allclose(energy_badness(np.array([3.0, 1.0, 2.0])), [1.0, 0.0, 0.5])
    np.testing.assert_array_equal(energy_badness(np.array([2.0, 2.0])), [0.0, 0.0])
    np.testing.assert_array_equal(energy_badness(np.array([5.0])), [0.0])


def table_with_block(rng) -> PointCloud:
    table = np.c_[rng.uniform(-0.3, 0.3, (3000, 2)), np.zeros(3000)]
    block = rng.uniform([-0.02, -0.02, 0.0], [0.02, 0.02, 0.05], (400, 3))
    rgb = np.r_[np.full((3000, 3), 0.6), np.tile([0.8, 0.1, 0.1], (400, 1))]
    return PointCloud(np.r_[table, block], rgb, "world")


def test_plot_poses_draws_pick_and_place_pictures(tmp_path):
    rng = np.random.default_rng(0)
    scene = table_with_block(rng)
    poses = np.tile(np.eye(4), (3, 1, 1))
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])  # approach pointing down
    poses[:, :3, 3] = [[0, 0, 0.06], [0.05, 0, 0.06], [0, 0.05, 0.08]]
    pick = plot_poses(tmp_path / "pick.png", scene, poses, np.array([1.0, 2.0, 3.0]))
    grasp = PointCloud(rng.normal(0, 0.02, (300, 3)), None, "gripper")
    place = plot_poses(tmp_path / "place.png", scene, poses, np.zeros(3), grasp, "x" * 300, 2)
    ranked = plot_poses(tmp_path / "ranked.png", scene, poses, None)  # a PoseArray's order
    for path in (pick, place, ranked):
        assert path.read_bytes()[:8] == PNG_SIGNATURE and path.stat().st_size > 10_000
    with pytest.raises(ValueError, match=r"\(K, 4, 4\)"):
        plot_poses(tmp_path / "bad.png", scene, poses[:0], np.zeros(0))
    with pytest.raises(ValueError, match="energies"):
        plot_poses(tmp_path / "bad.png", scene, poses, np.zeros(2))
    with pytest.raises(ValueError, match="highlight 3"):
        plot_poses(tmp_path / "bad.png", scene, poses, np.zeros(3), highlight=3)
    assert not (tmp_path / "bad.png").exists()


def tiny_pick_checkpoint(folder) -> None:
    encoder = EncoderConfig(irreps_hidden="4x0e+2x1o", lmax=1, num_layers=1, radial_hidden=8)
    torch.manual_seed(0)
    model = EDFModel(EDFConfig(mode="pick", descriptor_irreps="4x0e+2x1o", scene_encoder=encoder))
    folder.mkdir()
    save_checkpoint(model, folder / "pick.pt")


def infer_argv(tmp_path, checkpoint: str, seed: int) -> list[str]:
    """``edf infer`` arguments for a scene saved in ``tmp_path`` and a checkpoint folder."""
    table_with_block(np.random.default_rng(seed)).save_npz(tmp_path / "scene.npz")
    return [
        "infer",
        "--checkpoint",
        str(tmp_path / checkpoint),
        "--scene",
        str(tmp_path / "scene.npz"),
    ]


@pytest.mark.slow
def test_infer_cli_prints_ranked_poses_and_draws_them(tmp_path, capsys):
    tiny_pick_checkpoint(tmp_path / "ckpt")
    common = infer_argv(tmp_path, "ckpt", seed=1)
    image = tmp_path / "poses.png"
    assert main([*common, "--num", "3", "--seed", "0", "--json", "--image", str(image)]) == 0
    printed = json.loads(capsys.readouterr().out)
    assert printed["task"] == "pick" and printed["frame_id"] == "world"
    energies = [row["energy"] for row in printed["poses"]]
    assert 1 <= len(energies) <= 3 and energies == sorted(energies)
    assert printed["image"] == str(image) and image.read_bytes()[:8] == PNG_SIGNATURE
    assert main([*common, "--num", "2", "--seed", "0"]) == 0
    table = capsys.readouterr().out
    assert "pick poses in frame 'world'" in table and "timings:" in table
    # a sensor's PLY file reads as well (frame 'world' unless the file says otherwise)
    import trimesh

    trimesh.PointCloud(PointCloud.load_npz(tmp_path / "scene.npz").xyz).export(tmp_path / "s.ply")
    ply = [*common[:-1], str(tmp_path / "s.ply"), "--num", "1", "--json"]
    assert main(ply) == 0 and json.loads(capsys.readouterr().out)["frame_id"] == "world"
    # no place model in the folder: a message and exit code 1, no picture
    grasp = tmp_path / "grasp.npz"
    PointCloud(np.zeros((10, 3)), None, "gripper").save_npz(grasp)
    assert main([*common, "--grasp", str(grasp), "--image", str(tmp_path / "no.png")]) == 1
    assert "no place model" in capsys.readouterr().err
    assert not (tmp_path / "no.png").exists()


def test_infer_cli_reports_a_missing_checkpoint(tmp_path, capsys):
    assert main(infer_argv(tmp_path, "none", seed=2)) == 1
    assert "does not exist" in capsys.readouterr().err
