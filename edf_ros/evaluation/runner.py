"""The evaluation runner: where the policy meets the simulator.

One trial is the paper's protocol: observe the scene, sample ranked picks with
the policy, execute the best one the planner accepts (valid, reachable,
collision-free pre-grasp); observe the grasp cloud actually held and the scene, sample
a place, execute it. If the planner accepts none of a stage's poses, it asks the policy
again with another sampler seed, up to ``replans`` times, as a robot's planner would
(the shipped reports before 2026-12-22 had none: 64 of their 2,600 trials then executed
a pose the planner had refused, and failed); after the last, it executes the best-ranked.
Trials run in worker processes (one pybullet client and one single-threaded torch
each), so both cores are used.

Two options serve diagnosis rather than the paper's tables. ``expert_pick``: the
scripted demonstrator picks, so the place rate measures the place model alone.
``diagnose``: each stage the model ran also records the model's energy of the pose
it executed and the lowest it gives any feasible demonstrator pose for that scene
(every grasp the demonstrator could choose; every goal yaw); a failure where that is
lower was lost by the sampler, one where it is not was lost by the model.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

__all__ = ["StageOutcome", "TrialResult", "gripper_points", "run_trial", "run_trials"]


@dataclass
class TrialResult:
    """What happened in one seeded trial."""

    seed: int
    pick_success: bool
    pick_reason: str
    place_success: bool
    place_reason: str
    pick_time_s: float
    place_time_s: float
    pick_pose: list
    place_pose: list
    pick_by: str = "model"
    """'model', or 'expert' (the scripted demonstrator picked)."""
    pick_energy: float | None = None
    """``diagnose``: the model's energy of the executed pose (None: not recorded)."""
    pick_expert_energy: float | None = None
    """``diagnose``: the lowest energy the model gives a feasible demonstrator pose
    (None: none feasible)."""
    place_energy: float | None = None
    place_expert_energy: float | None = None
    place_detail: str = ""
    """Where the executed place pose put the held object against the fixture's goal (with
    the grasp as observed; Task.describe_place), success or not: '' if no place ran."""
    pick_replans: int = 0
    """How many times the planner asked for new pick poses (it accepted none before)."""
    place_replans: int = 0
    """The same for the place."""
    start_tilt_deg: float | None = None
    """The target's axis from straight up as the scene settled, before the pick (0:
    upright, 90: on its side; None: not recorded, as in reports before 2026-12-22)."""
    on_support: bool | None = None
    """Whether the target started on a support block rather than on the table."""

    @property
    def success(self) -> bool:
        return self.pick_success and self.place_success

    def to_dict(self) -> dict:
        return {**asdict(self), "success": self.success}


@dataclass
class StageOutcome:
    """One stage of a trial, as :func:`run_trial` records it."""

    success: bool
    reason: str
    time_s: float = float("nan")
    pose: np.ndarray | None = None
    energy: float | None = None
    expert_energy: float | None = None
    detail: str = ""
    sampled: tuple | None = None
    """(scene, grasp, candidates, executed index): what the policy saw and returned."""
    replans: int = 0
    """How many times the stage sampled again; its time is that of every sampling."""


def run_trial(
    policy,
    task: str,
    scenario: str,
    seed: int,
    sim_config=None,
    image_path=None,
    expert_pick: bool = False,
    diagnose: bool = False,
    replans: int = 0,
) -> TrialResult:
    """Run one trial; never raises for a policy or execution failure (it is recorded).

    Args:
        expert_pick: the scripted demonstrator picks (its grasp for this scene), not the
            policy.
        diagnose: record the model's energies of the executed and the demonstrator's
            poses for each stage the policy ran.
        replans: how often a stage samples again when the planner accepts none of its
            poses (see the module's docstring).
    """
    from edf_ros.sim import Episode

    with Episode(task, scenario, seed, sim_config) as episode:
        tilt_deg, on_support = episode.target_tilt_deg(), episode.scene.support_height_m > 0
        if expert_pick:
            pick = _expert_pick(episode, seed)
        else:
            pick = _stage(policy, episode, "pick", None, seed + 1, diagnose, replans)
        place = StageOutcome(False, "pick failed")
        if pick.success:
            grasp = episode.observe_grasp()
            place = _stage(policy, episode, "place", grasp, seed + 2, diagnose, replans)
        if image_path is not None:
            save_trial_image(
                episode,
                image_path,
                f"{task}/{scenario} seed {seed}: "
                f"pick {'ok' if pick.success else 'FAIL'}, "
                f"place {'ok' if place.success else 'FAIL'}",
            )
            path = Path(image_path)
            for stage, outcome in (("pick", pick), ("place", place)):
                if outcome.sampled is not None:
                    save_poses_image(
                        outcome,
                        path.with_name(f"{path.stem}_{stage}_poses.png"),
                        f"{task}/{scenario} seed {seed} {stage}",
                    )
    return TrialResult(
        seed,
        bool(pick.success),
        pick.reason,
        bool(place.success),
        place.reason,
        pick.time_s,
        place.time_s,
        None if pick.pose is None else np.asarray(pick.pose).tolist(),
        None if place.pose is None else np.asarray(place.pose).tolist(),
        "expert" if expert_pick else "model",
        pick.energy,
        pick.expert_energy,
        place.energy,
        place.expert_energy,
        place.detail,
        pick.replans,
        place.replans,
        tilt_deg,
        on_support,
    )


def _expert_poses_aside(episode, stage: str) -> list[np.ndarray]:
    """Every feasible demonstrator pose for this stage now, found in a twin of the
    episode, so that the trial goes on exactly as it would have without the diagnosis."""
    with episode.twin() as twin:
        return twin.expert_pick_poses() if stage == "pick" else twin.expert_place_poses()


def _expert_pick(episode, seed: int) -> StageOutcome:
    pose = episode.expert_pick_pose(rng=np.random.default_rng(seed))
    if pose is None:
        return StageOutcome(False, "expert: no feasible grasp of the target")
    result = episode.execute_pick(pose)
    return StageOutcome(result.success, result.reason, pose=pose)


def replan_seed(seed: int, attempt: int) -> int:
    """The sampler seed of a stage's ``attempt``-th replan: apart from every trial's own
    stage seeds (which are consecutive integers)."""
    return int(np.random.SeedSequence([seed, attempt]).generate_state(1)[0])


def _stage(
    policy, episode, stage: str, grasp, seed: int, diagnose: bool, replans: int = 0
) -> StageOutcome:
    """Sample ranked poses for ``stage``, execute the best feasible one (sampling again,
    up to ``replans`` times, while the planner accepts none)."""
    from edf_ros.policy import PolicyError

    scene = episode.observe_scene()
    reach = (episode.config.execution.reach_min, episode.config.execution.reach_max)
    time_s = 0.0
    for attempt in range(replans + 1):
        try:
            candidates = policy.infer(
                stage,
                scene,
                grasp,
                seed=seed if attempt == 0 else replan_seed(seed, attempt),
                reach_box=reach,
            )
        except PolicyError as error:
            return StageOutcome(False, f"policy: {error}")
        time_s += candidates.timings["total"]
        index = episode.feasible_index(stage, candidates.poses)
        if index is not None:
            break
    index = 0 if index is None else index  # none accepted: the best-ranked, refused
    pose = candidates.poses[index]
    outcome = StageOutcome(False, "", time_s, pose, replans=attempt)
    outcome.sampled = (scene, grasp, candidates, index)
    if diagnose:  # before executing: the demonstrator's pose for the scene the model saw
        outcome.energy = float(candidates.energies[index])
        experts = _expert_poses_aside(episode, stage)
        if experts:  # the best of them by the model's measure
            scores = policy.score(stage, scene, grasp, np.stack(experts))
            outcome.expert_energy = float(scores.min())
    execute = episode.execute_pick if stage == "pick" else episode.execute_place
    result = execute(pose)
    outcome.success, outcome.reason, outcome.detail = result.success, result.reason, result.detail
    return outcome


def save_trial_image(episode, path, title: str) -> None:
    """The first scene camera's view at the end of the trial."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    _, images = episode.render_scene()
    figure, axis = plt.subplots(figsize=(4.8, 3.8))
    axis.imshow(images[0])
    axis.set_title(title, fontsize=9)
    axis.axis("off")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)


def save_poses_image(outcome: StageOutcome, path: Path, title: str) -> None:
    """A stage's sampled poses over the cloud the policy saw, the executed one thick (beside
    the trial's picture: ``trial_<seed>_<stage>_poses.png``)."""
    from edf_ros.visualization import plot_poses

    scene, grasp, candidates, index = outcome.sampled
    verdict = "ok" if outcome.success else f"FAIL: {outcome.reason}"
    plot_poses(
        path,
        scene,
        candidates.poses,
        candidates.energies,
        grasp,
        f"{title}, executed rank {index + 1}: {verdict}",
        highlight=index,
    )


# ------------------------------------------------------------------ worker processes

_WORKER = {}


def gripper_points(sim_config=None) -> np.ndarray:
    """The simulated gripper's body points, which the policy keeps above the reach box's
    floor at place (as infer_node takes them from its parameters)."""
    from edf_ros.sim import SimConfig
    from edf_ros.sim.gripper import body_points

    return body_points((sim_config or SimConfig()).gripper)


def _init_worker(checkpoint_dir, sampler_name, sim_config):
    """Load the worker's policy. A failure is kept and raised by the first trial, so the
    pool reports it to the caller: an initializer that raises gets its worker replaced,
    forever."""
    import torch

    from edf_ros.policy import EDFPolicy, PolicyError, load_sampler_config

    torch.set_num_threads(1)
    _WORKER.clear()  # in-process runs reuse this module's state
    _WORKER["sim_config"] = sim_config
    try:
        sampler = load_sampler_config(sampler_name)
        _WORKER["policy"] = EDFPolicy.from_checkpoint_dir(
            checkpoint_dir, sampler, gripper_points_m=gripper_points(sim_config)
        )
    except PolicyError as error:
        _WORKER["error"] = error
    except ValueError as error:  # the schedule's config
        _WORKER["error"] = PolicyError(f"sampling schedule {sampler_name!r}: {error}")


def _run_in_worker(job):
    if "error" in _WORKER:
        raise _WORKER["error"]
    task, scenario, seed, image_path, expert_pick, diagnose, replans = job
    return run_trial(
        _WORKER["policy"],
        task,
        scenario,
        seed,
        _WORKER["sim_config"],
        image_path,
        expert_pick,
        diagnose,
        replans,
    )


def run_trials(
    checkpoint_dir: str | os.PathLike,
    task: str,
    scenario: str,
    seeds: list[int],
    workers: int = 2,
    sampler_name: str = "default",
    sim_config=None,
    image_dir=None,
    num_images: int = 4,
    expert_pick: bool = False,
    diagnose: bool = False,
    replans: int = 0,
) -> Iterator[TrialResult]:
    """Yield trial results as they finish (in seed order), from ``workers`` processes
    (``expert_pick``, ``diagnose`` and ``replans`` as in :func:`run_trial`).

    Raises:
        PolicyError: the checkpoints or the schedule cannot be loaded (at the first result).
    """
    jobs = [
        (
            task,
            scenario,
            seed,
            None
            if image_dir is None or i >= num_images
            else os.path.join(image_dir, f"trial_{seed}.png"),
            expert_pick,
            diagnose,
            replans,
        )
        for i, seed in enumerate(seeds)
    ]
    if workers <= 1:
        _init_worker(checkpoint_dir, sampler_name, sim_config)
        for job in jobs:
            yield _run_in_worker(job)
        return
    context = multiprocessing.get_context("spawn")  # no forked torch/pybullet state
    pool = context.Pool(workers, _init_worker, (str(checkpoint_dir), sampler_name, sim_config))
    try:
        yield from pool.imap(_run_in_worker, jobs)
        # let the workers exit on their own: a terminated worker leaves its semaphores to
        # the resource tracker, which then warns about leaks at shutdown
        pool.close()
        pool.join()
    finally:
        pool.terminate()
