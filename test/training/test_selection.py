"""Restarts: several training runs of a stage, the one that fits its demonstrations kept."""

import dataclasses
import json

import numpy as np
import pytest

from edf_ros.geometry import PointCloud
from edf_ros.model import EDFModel, load_checkpoint
from edf_ros.sampling import SamplerConfig
from edf_ros.training import (
    NegativeConfig,
    Restarts,
    StageExample,
    TrainConfig,
    selection,
    train_stage,
)
from edf_ros.training.selection import pose_mismatch_cm, train_best_of

from .test_trainer import examples, small_model_config  # noqa: F401  (fixture)


def turned(pose, angle, axis=2, shift=(0.0, 0.0, 0.0)):
    """``pose`` turned by ``angle`` about its own axis ``axis``, then moved by ``shift``."""
    c, s = np.cos(angle), np.sin(angle)
    i, j = [k for k in range(3) if k != axis]
    R = np.eye(4)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    out = pose @ R
    out[:3, 3] += shift
    return out


def test_a_place_mismatch_compares_what_the_held_object_meets():
    """A cylinder held on its axis and stood on a table: turned about its axis, or moved
    along the table, it meets the table as before (no cost); lifted off it meets nothing
    (the radius); tipped onto its side it meets the table along a line (a cost)."""
    rng = np.random.default_rng(0)
    angle, z = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(0.0, 0.1, 3000)
    cylinder = np.c_[0.03 * np.cos(angle), 0.03 * np.sin(angle), z]
    table = np.c_[rng.uniform(-0.3, 0.3, (40000, 2)), np.zeros(40000)]
    demo = np.eye(4)
    demo[:3, :3] = np.diag([1.0, -1.0, -1.0])  # the cylinder's base 10 cm below the gripper
    demo[:3, 3] = (0.0, 0.0, 0.1)
    example = StageExample(PointCloud(table, frame_id="world"), demo,
                           PointCloud(cylinder, frame_id="gripper"))  # fmt: skip

    def mismatch(pose):
        return pose_mismatch_cm(example, pose, "place", 0.02)

    assert mismatch(demo) == 0.0
    assert mismatch(turned(demo, 1.3)) < 0.3
    assert mismatch(turned(demo, 0.0, shift=(0.08, -0.05, 0.0))) < 0.3
    assert mismatch(turned(demo, 0.0, shift=(0.0, 0.0, 0.05))) == pytest.approx(2.0)
    lying = turned(demo, np.pi / 2, axis=0, shift=(0.0, 0.0, -0.07))
    assert mismatch(lying) > 1.0


def test_a_pick_mismatch_compares_what_the_gripper_reaches():
    """On a flat table every top-down grasp reaches the same surface (no cost); one 3 cm
    higher reaches less of it; one in empty space costs the radius."""
    rng = np.random.default_rng(1)
    table = np.c_[rng.uniform(-0.3, 0.3, (20000, 2)), np.zeros(20000)]
    demo = np.eye(4)
    demo[:3, :3] = np.diag([1.0, -1.0, -1.0])
    demo[:3, 3] = (0.0, 0.0, 0.01)
    example = StageExample(PointCloud(table, frame_id="world"), demo)
    elsewhere = turned(demo, 0.7, shift=(0.1, -0.05, 0.0))
    assert pose_mismatch_cm(example, elsewhere, "pick", 0.05) < 0.4
    higher = pose_mismatch_cm(example, turned(demo, 0.0, shift=(0, 0, 0.03)), "pick", 0.05)
    assert higher > 1.0
    in_the_air = turned(demo, 0.0, shift=(0, 0, 0.3))
    assert pose_mismatch_cm(example, in_the_air, "pick", 0.05) == pytest.approx(5.0)


def tiny_restarts_config(count, **restarts):
    return TrainConfig(
        iterations=2, demos_per_iteration=1, checkpoint_every=1,
        negatives=NegativeConfig(num_near=8, num_far=8, num_model=0),
        restarts=Restarts(count=count, **restarts), seed=5,
    )  # fmt: skip


@pytest.fixture
def tiny_sampler(monkeypatch):
    """The fit samples every training scene: a short schedule keeps it quick."""
    schedule = SamplerConfig(
        num_chains=8, mh_steps=4, langevin_steps=2, refine_steps=0, resample=False,
        init_candidates=64,
    )  # fmt: skip
    monkeypatch.setattr(selection, "load_sampler_config", lambda name: schedule)


def train_tiny_best_of(examples, config, out_dir):  # noqa: F811
    return train_best_of(
        lambda: EDFModel(small_model_config()), examples, config, out_dir, "pick",
        train_stage, progress=False,
    )  # fmt: skip


def test_restarts_keep_the_run_whose_sampled_poses_fit_best(
    examples,  # noqa: F811
    tmp_path,
    tiny_sampler,
    monkeypatch,
):
    """Every run is trained with its own seed and scored; the best-fitting run's
    checkpoint and log are the stage's, and the summary says why."""
    config = tiny_restarts_config(3)
    # the fit is measured for real, then the runs are ranked on fits we choose
    # (seed 6 best), so the choice itself is checked, not the tiny models' luck
    measured = []
    real_fit = selection.demo_fit_cm

    def ranked_fit(model, *args, **kwargs):
        fits = real_fit(model, *args, **kwargs)
        assert len(fits) == len(examples) and all(np.isfinite(fits))
        measured.append(fits)
        return [[3.0, 1.0], [0.5, 1.5], [2.0, 2.0]][len(measured) - 1]

    monkeypatch.setattr(selection, "demo_fit_cm", ranked_fit)
    log, summary = train_tiny_best_of(examples, config, tmp_path)
    assert [run["seed"] for run in summary["runs"]] == [5, 6, 7]
    assert summary["chosen_seed"] == 6 and len(log) == 2
    for seed in (5, 6, 7):
        assert (tmp_path / "pick_restarts" / f"seed{seed}" / "pick.pt").exists()
    chosen = tmp_path / "pick_restarts" / "seed6"
    assert (tmp_path / "pick.pt").read_bytes() == (chosen / "pick.pt").read_bytes()
    assert (tmp_path / "pick_log.jsonl").read_text() == (chosen / "pick_log.jsonl").read_text()
    weights = [
        load_checkpoint(tmp_path / "pick_restarts" / f"seed{seed}" / "pick.pt").state_dict()
        for seed in (5, 6)
    ]
    assert any((weights[0][name] != weights[1][name]).any() for name in weights[0])
    written = json.loads((tmp_path / "pick_restarts.json").read_text())
    assert written["chosen_seed"] == 6
    assert [run["median_cm"] for run in written["runs"]] == [2.0, 1.0, 2.0]
    assert (tmp_path / "pick_restarts.png").stat().st_size > 1000

    # started again, nothing is retrained or sampled again: each fit is read back
    monkeypatch.setattr(selection, "demo_fit_cm", lambda *a, **k: pytest.fail("sampled again"))
    _, again = train_tiny_best_of(examples, config, tmp_path)
    assert again == summary
    # other demonstrations: the cached fits no longer hold
    moved = [dataclasses.replace(e, pose=turned(e.pose, 0.1)) for e in examples]
    with pytest.raises(pytest.fail.Exception, match="sampled again"):
        train_tiny_best_of(moved, config, tmp_path)


def test_restarts_with_a_reach_box_sample_inside_it(examples, tmp_path, tiny_sampler, monkeypatch):  # noqa: F811
    """The configured box reaches the fit's sampler; a scene outside it is a clear error."""
    seen = []
    real_fit = selection.demo_fit_cm

    def recording_fit(model, examples, sampler, reach_box=None, **kwargs):
        seen.append(reach_box)
        return real_fit(model, examples, sampler, reach_box=reach_box, **kwargs)

    monkeypatch.setattr(selection, "demo_fit_cm", recording_fit)
    box = {"reach_min": (-0.5, -0.5, 0.0), "reach_max": (0.5, 0.5, 0.5)}
    train_tiny_best_of(examples, tiny_restarts_config(2, **box), tmp_path / "in")
    assert seen == [((-0.5, -0.5, 0.0), (0.5, 0.5, 0.5))] * 2
    far = {"reach_min": (2.0, 2.0, 2.0), "reach_max": (3.0, 3.0, 3.0)}
    with pytest.raises(ValueError, match="restarts: cannot sample"):
        train_tiny_best_of(examples, tiny_restarts_config(2, **far), tmp_path / "out")


@pytest.mark.parametrize(
    "bad",
    [
        {"count": 0},
        {"reach_min": (0.0, 0.0, 0.0)},
        {"reach_min": (1.0, 0.0, 0.0), "reach_max": (0.0, 1.0, 1.0)},
        {"pick_radius_cm": 0.0},
        {"place_radius_cm": -1.0},
    ],
)
def test_bad_restart_settings_are_refused(bad):
    with pytest.raises(ValueError, match="restarts"):
        Restarts(**bad)
