"""The evaluation runner: where the policy meets the simulator.

One trial is the paper's protocol: observe the scene, sample ranked picks with
the policy, execute the best one the planner accepts (valid, reachable,
collision-free pre-grasp); observe the grasp cloud actually held and the scene, sample
a place, execute it. Trials run in worker processes (one pybullet client and
one single-threaded torch each), so both cores are used.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Iterator
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["TrialResult", "run_trial", "run_trials"]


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

    @property
    def success(self) -> bool:
        return self.pick_success and self.place_success

    def to_dict(self) -> dict:
        return {**asdict(self), "success": self.success}


def run_trial(policy, task: str, scenario: str, seed: int, sim_config=None, image_path=None):
    """Run one trial; never raises for a policy or execution failure (it is recorded)."""
    from edf_ros.sim import Episode

    with Episode(task, scenario, seed, sim_config) as episode:
        pick_success, pick_reason, pick_time, pick_pose = _stage(
            policy, episode, "pick", None, seed + 1
        )
        place_success, place_reason, place_time, place_pose = (
            False,
            "pick failed",
            float("nan"),
            None,
        )
        if pick_success:
            place_success, place_reason, place_time, place_pose = _stage(
                policy, episode, "place", episode.observe_grasp(), seed + 2
            )
        if image_path is not None:
            save_trial_image(
                episode,
                image_path,
                f"{task}/{scenario} seed {seed}: "
                f"pick {'ok' if pick_success else 'FAIL'}, "
                f"place {'ok' if place_success else 'FAIL'}",
            )
    return TrialResult(
        seed,
        bool(pick_success),
        pick_reason,
        bool(place_success),
        place_reason,
        pick_time,
        place_time,
        None if pick_pose is None else np.asarray(pick_pose).tolist(),
        None if place_pose is None else np.asarray(place_pose).tolist(),
    )


def _stage(policy, episode, stage: str, grasp, seed: int):
    """Sample ranked poses for ``stage``, execute the best feasible one.

    Returns (success, reason, inference seconds, executed pose or None).
    """
    from edf_ros.policy import PolicyError

    try:
        reach = (episode.config.execution.reach_min, episode.config.execution.reach_max)
        candidates = policy.infer(
            stage, episode.observe_scene(), grasp, seed=seed, reach_box=reach
        )
    except PolicyError as error:
        return False, f"policy: {error}", float("nan"), None
    precheck = episode.pick_precheck if stage == "pick" else episode.place_precheck
    pose = first_feasible(candidates.poses, precheck)
    execute = episode.execute_pick if stage == "pick" else episode.execute_place
    result = execute(pose)
    return result.success, result.reason, candidates.timings["total"], pose


def first_feasible(poses: np.ndarray, precheck) -> np.ndarray:
    """The best-ranked pose the robot's planner accepts (``precheck`` returns ''), as in the
    paper ("the lowest-energy feasible pose"); the best pose if none is accepted."""
    for pose in poses:
        if not precheck(pose):
            return pose
    return poses[0]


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


# ------------------------------------------------------------------ worker processes

_WORKER = {}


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
        _WORKER["policy"] = EDFPolicy.from_checkpoint_dir(checkpoint_dir, sampler)
    except PolicyError as error:
        _WORKER["error"] = error
    except ValueError as error:  # the schedule's config
        _WORKER["error"] = PolicyError(f"sampling schedule {sampler_name!r}: {error}")


def _run_in_worker(job):
    if "error" in _WORKER:
        raise _WORKER["error"]
    task, scenario, seed, image_path = job
    return run_trial(_WORKER["policy"], task, scenario, seed, _WORKER["sim_config"], image_path)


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
) -> Iterator[TrialResult]:
    """Yield trial results as they finish (in seed order), from ``workers`` processes.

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
