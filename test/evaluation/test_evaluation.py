"""The evaluation runner and its report, with stand-in policies (no trained model needed)."""

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

from edf_ros.evaluation import TrialResult, run_trial, summarize, wilson_interval, write_report
from edf_ros.policy import PolicyError, PoseCandidates


class FixedPosePolicy:
    """Answers every request with one fixed pose, as a broken model might."""

    def __init__(self, pose):
        self.pose = pose
        self.calls = []

    def infer(self, stage, scene, grasp=None, num_samples=None, seed=None, reach_box=None):
        self.calls.append((stage, len(scene), None if grasp is None else len(grasp)))
        self.reach_box = reach_box
        return PoseCandidates(
            self.pose[None], np.zeros(1), np.ones(1, int), scene.frame_id, {"total": 0.01}
        )


class ScoringPolicy(FixedPosePolicy):
    """A fixed pose at energy 0; poses it is asked about score from ``expert`` + 1 down to
    ``expert`` (the last lowest)."""

    def __init__(self, pose, expert):
        super().__init__(pose)
        self.expert = expert
        self.scored = []

    def score(self, stage, scene, grasp, poses):
        self.scored.append((stage, poses.shape))
        return np.linspace(self.expert + 1, self.expert, len(poses))


class SequencePolicy(FixedPosePolicy):
    """Answers call k with ``poses[min(k, last)]``, and records the seeds it was given."""

    def __init__(self, poses):
        super().__init__(poses[0])
        self.poses, self.seeds = poses, []

    def infer(self, stage, scene, grasp=None, num_samples=None, seed=None, reach_box=None):
        self.pose = self.poses[min(len(self.seeds), len(self.poses) - 1)]
        self.seeds.append(seed)
        return super().infer(stage, scene, grasp, num_samples, seed, reach_box)


class RefusingPolicy:
    def infer(self, *args, **kwargs):
        raise PolicyError("no pick model loaded")


def test_wilson_interval_brackets_the_rate():
    low, high = wilson_interval(95, 100)
    assert 0.88 < low < 0.95 < high < 0.99
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == pytest.approx(1.0)
    assert wilson_interval(0, 10)[1] == pytest.approx(0.2775, abs=1e-4)  # textbook value
    assert wilson_interval(0, 0) == (0.0, 1.0)


@pytest.mark.slow
def test_a_useless_pick_is_recorded_as_a_failure_with_a_reason(tmp_path):
    far_away = np.eye(4)
    far_away[:3, 3] = [5.0, 5.0, 5.0]
    policy = FixedPosePolicy(far_away)
    result = run_trial(policy, "mug", "upright", seed=3, image_path=tmp_path / "trial.png")
    assert not result.pick_success and result.pick_reason
    assert not result.place_success and result.place_reason == "pick failed"
    assert result.place_detail == ""  # no place ran
    assert [c[0] for c in policy.calls] == ["pick"] and policy.calls[0][1] > 100
    assert policy.reach_box is not None  # the robot's reach limits where poses are sampled
    assert (tmp_path / "trial.png").exists()
    # beside it, the pick's sampled poses over the cloud it saw; no place was sampled
    assert (tmp_path / "trial_pick_poses.png").read_bytes()[:4] == b"\x89PNG"
    assert not (tmp_path / "trial_place_poses.png").exists()
    refused = run_trial(RefusingPolicy(), "mug", "upright", seed=3)
    assert refused.pick_reason == "policy: no pick model loaded"


@pytest.mark.slow
def test_expert_pick_isolates_the_place_and_diagnose_scores_the_demonstrators_poses(tmp_path):
    far_away = np.eye(4)
    far_away[:3, 3] = [5.0, 5.0, 5.0]
    policy = ScoringPolicy(far_away, expert=-1.0)
    result = run_trial(policy, "mug", "upright", seed=3, expert_pick=True, diagnose=True)
    assert result.pick_by == "expert" and result.pick_success and result.pick_energy is None
    assert [c[0] for c in policy.calls] == ["place"] and policy.calls[0][2] > 100
    assert not result.place_success and result.place_reason
    # where the refused pose would have put the mug, in the trial and in its reason
    assert result.place_detail.startswith("with the handle's hole")
    assert result.place_reason.endswith(f"(the place pose put the object {result.place_detail})")
    # the best of every feasible demonstrator pose (the mug hangs at two), by the model
    assert result.place_energy == 0.0 and result.place_expert_energy == -1.0
    [(stage, shape)] = policy.scored
    assert stage == "place" and shape[0] >= 2 and shape[1:] == (4, 4)
    summary = summarize([result])
    assert summary["pick_by"] == ["expert"]
    assert summary["diagnosis"] == {
        "place": {"failures": 1, "sampler": 1, "model": 0, "no_expert": 0}
    }
    plain = run_trial(FixedPosePolicy(far_away), "mug", "upright", seed=3)
    assert plain.pick_by == "model" and plain.pick_energy is None
    assert summarize([plain])["diagnosis"] == {}


def test_diagnosis_tells_sampler_misses_from_model_preferences(tmp_path):
    def trial(seed, place, energy, expert):
        return TrialResult(
            seed, True, "", place, "" if place else "fell", 0.2, 0.3, None, None,
            place_energy=energy, place_expert_energy=expert,
        )  # fmt: skip

    results = [
        trial(0, True, 10.0, 11.0),  # a success is nobody's loss
        trial(1, False, 10.0, 9.0),  # the demonstrator's pose was better: the sampler
        trial(2, False, 10.0, 12.0),  # the model prefers its failing choice
        trial(3, False, 10.0, 10.0),  # a tie is the model's
        trial(4, False, 10.0, None),  # no demonstrator pose for this scene
    ]
    summary = summarize(results)
    assert "pick" not in summary["diagnosis"]
    assert summary["diagnosis"]["place"] == {
        "failures": 4, "sampler": 1, "model": 2, "no_expert": 1
    }  # fmt: skip
    header = {"task": "bottle", "scenario": "upright", "checkpoint": "c", "sampler": "default"}
    write_report(tmp_path, {**header, "seeds": list(range(5))}, results)
    assert "| place | 4 | 1 | 2 | 1 |" in (tmp_path / "report.md").read_text()


def test_report_counts_rates_and_reasons(tmp_path):
    def trial(seed, pick, place, reason=""):
        return TrialResult(
            seed,
            pick,
            "" if pick else reason,
            place,
            "" if place else reason,
            0.2,
            0.3 if pick else float("nan"),
            None,
            None,
        )

    results = [
        trial(0, True, True),
        trial(1, True, False, "fell off the peg"),
        trial(2, False, False, "dropped"),
        trial(3, True, True),
    ]
    summary = summarize(results)
    assert summary["pick"]["successes"] == 3 and summary["total"]["successes"] == 2
    assert summary["place"]["trials"] == 3
    assert summary["failure_reasons"] == {"fell off the peg": 1, "dropped": 1}
    assert summary["median_place_time_s"] == pytest.approx(0.3)
    header = {
        "task": "mug",
        "scenario": "full",
        "checkpoint": "c",
        "sampler": "default",
        "seeds": [0, 1, 2, 3],
    }
    write_report(tmp_path, header, results)
    document = json.loads((tmp_path / "report.json").read_text())
    assert document["summary"]["total"]["rate"] == 0.5 and len(document["trials"]) == 4
    assert "| **total** | **0.50" in (tmp_path / "report.md").read_text()
    write_report(tmp_path, {**header, "started_utc": "2026-12-15T04:00:00+00:00"}, results)
    assert "started 2026-12-15T04:00:00+00:00 (UTC)." in (tmp_path / "report.md").read_text()


def test_failure_reasons_of_one_kind_share_a_row_with_their_range():
    from edf_ros.evaluation.report import group_reasons

    reasons = {
        "object is tilted 85 deg (not upright)": 2,
        "object is tilted 120 deg (not upright)": 1,
        "object is tilted 90 deg (not upright)": 1,
        "rose -0.000 m": 1,
        "rose 0.000 m": 2,
        "grasp pose collides with distractor2": 1,
        "grasp pose collides with distractor3": 1,
    }
    assert group_reasons(reasons) == [
        ("object is tilted 85 to 120 deg (not upright)", 4),
        ("rose 0.000 m", 3),
        ("grasp pose collides with distractor2", 1),  # a name's digits are not a measure
        ("grasp pose collides with distractor3", 1),
    ]


def test_tables_print_ours_beside_the_papers_and_say_what_was_not_run(tmp_path):
    from edf_ros.evaluation.tables import report_name, write_tables

    def trial(seed, ok):
        return TrialResult(
            seed,
            ok,
            "" if ok else "dropped",
            ok,
            "" if ok else "pick failed",
            0.4,
            0.6,
            None,
            None,
        )

    header = {
        "task": "mug",
        "scenario": "full",
        "checkpoint": "c",
        "sampler": "default",
        "seeds": [0, 1],
    }
    write_report(tmp_path / report_name("mug", "full"), header, [trial(0, True), trial(1, False)])
    text = write_tables(tmp_path)
    full_row = next(line for line in text.splitlines() if line.startswith("| full |"))
    assert "0.50 [" in full_row and "n = 2" in full_row and "0.95" in full_row  # ours, paper
    assert "not run" in full_row  # bowl and bottle were not evaluated
    assert "0.40 s / 0.60 s" in text and (tmp_path / "tables.md").exists()
    # the same tables as bars, beside the markdown that shows them
    assert "![Tables II-IV as bars](tables.png)" in text
    assert (tmp_path / "tables.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_eval_with_an_unloadable_checkpoint_fails_fast_with_the_reason(tmp_path):
    """Trial workers that cannot load the policy would be respawned by the pool forever;
    ``edf eval`` must instead stop at once and say which file is bad."""
    checkpoint = tmp_path / "broken"
    checkpoint.mkdir()
    (checkpoint / "place.pt").write_bytes(b"junk")
    command = [
        sys.executable, "-m", "edf_ros.cli", "eval", "--task", "mug", "--checkpoint",
        str(checkpoint), "--scenario", "upright", "--trials", "2", "--workers", "2",
        "--out", str(tmp_path / "report"),
    ]  # fmt: skip
    done = subprocess.run(command, capture_output=True, text=True, timeout=120)
    assert done.returncode == 1
    assert "cannot load" in done.stderr and "place.pt" in done.stderr
    assert not (tmp_path / "report" / "report.json").exists()


@pytest.mark.slow
def test_a_stage_samples_again_while_the_planner_accepts_none_of_its_poses():
    from edf_ros.evaluation.runner import replan_seed
    from edf_ros.sim import Episode

    far_away = np.eye(4)
    far_away[:3, 3] = [5.0, 5.0, 5.0]
    with Episode("mug", "upright", 3) as episode:  # the trial's world, built alike
        grasp = episode.expert_pick_pose(rng=np.random.default_rng(0))
    policy = SequencePolicy([far_away, grasp])
    result = run_trial(policy, "mug", "upright", seed=3, replans=2)
    assert result.pick_success and result.pick_replans == 1
    assert policy.seeds[:2] == [4, replan_seed(4, 1)]  # the stage's seed, then a new one
    assert len(set(replan_seed(4, k) for k in range(1, 50)) | set(range(10**6))) == 10**6 + 49
    assert summarize([result])["replanned"] == {"pick": 1, "place": result.place_replans > 0}
    never = SequencePolicy([far_away])
    refused = run_trial(never, "mug", "upright", seed=3, replans=2)
    assert not refused.pick_success and "reach box" in refused.pick_reason
    assert refused.pick_replans == 2 and len(never.seeds) == 3
    at_once = SequencePolicy([far_away, grasp])
    assert run_trial(at_once, "mug", "upright", seed=3).pick_replans == 0
    assert len(at_once.seeds) == 1


def test_report_splits_success_by_the_targets_start_pose(tmp_path):
    def trial(seed, pick, place, tilt, support=False):
        return TrialResult(
            seed, pick, "" if pick else "dropped", place, "" if place else "fell",
            0.2, 0.3, None, None, start_tilt_deg=tilt, on_support=support,
        )  # fmt: skip

    results = [
        trial(0, True, True, 0.4),
        trial(1, True, False, 12.0),
        trial(2, False, False, 88.0),
        trial(3, True, True, 91.0, support=True),
        trial(4, False, False, 93.0),
        trial(5, True, True, 178.0),
    ]
    rows = {row["start_pose"]: row for row in summarize(results)["by_start_pose"]}
    side, stand = "on its side, on the table", "standing, on the table"
    assert list(rows) == [stand, side, "on its side, on a support", "upside down, on the table"]
    assert rows[stand]["pick"]["successes"] == 2 and rows[stand]["total"]["trials"] == 2
    assert rows[side]["pick"]["successes"] == 0 and rows[side]["pick"]["trials"] == 2
    assert rows["on its side, on a support"]["total"]["successes"] == 1
    header = {"task": "bottle", "scenario": "full", "checkpoint": "c", "sampler": "default"}
    write_report(tmp_path, {**header, "seeds": list(range(6))}, results)
    text = (tmp_path / "report.md").read_text()
    assert f"| {side} | 0.00 [0.00, 0.66] (0/2) | 0.00 [0.00, 0.66] (0/2) |" in text
    # trials that did not record their start (reports before the field) give no split
    old = [dataclasses.replace(r, start_tilt_deg=None) for r in results]
    assert summarize(old)["by_start_pose"] == []
    write_report(tmp_path, {**header, "seeds": list(range(6))}, old)
    assert "start pose" not in (tmp_path / "report.md").read_text()


def test_episode_reads_the_targets_tilt_as_the_scene_settled():
    from edf_ros.sim import Episode, SimConfig

    with Episode("bottle", "upright", 100000, SimConfig()) as episode:
        assert episode.target_tilt_deg() < 5.0
    tilts = []
    for seed in range(100000, 100012):
        with Episode("bottle", "pose", seed, SimConfig()) as episode:
            tilts.append(episode.target_tilt_deg())
    assert any(70 < t < 110 for t in tilts)  # some bottles lie on their side
