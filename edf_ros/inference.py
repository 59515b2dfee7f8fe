"""Settings of the inference service, and loading its policy (no ROS here)."""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from edf_ros.model import field_kernel_enabled, load_kernels
from edf_ros.paths import models_dir
from edf_ros.policy import EDFPolicy, PolicyError, load_sampler_config

__all__ = ["ContinuousTrigger", "InferenceConfig", "default_torch_threads", "load_policy"]


@dataclass(frozen=True)
class InferenceConfig:
    """What the inference node loads and how it serves."""

    task: str = "mug"
    """Task whose shipped models are loaded when ``checkpoint_dir`` is empty."""
    checkpoint_dir: str = ""
    """Folder with pick.pt / place.pt; '' = the shipped models/<task>."""
    sampler: str = "default"
    """Schedule: a section of ``sampling_file``."""
    sampling_file: str = ""
    """Sampling YAML; '' = the shipped config/sampling.yaml."""
    num_samples: int = 0
    """Distinct poses returned when a request asks for 0, and published as candidates in
    continuous mode; 0: every distinct pose found, best first, as ``edf eval``'s planner
    sees them. Its first feasible pose is often not among the ten best: the mock robot,
    taking the first feasible of ten, failed places ``edf eval`` made (no candidate
    passed its check, so it executed the first)."""
    continuous: bool = False
    """Sample a pick on every new scene cloud and a place on every new grasp cloud, and
    publish the best as pick_target / place_target; clouds that arrive together count
    once (``continuous_settle_s``)."""
    continuous_settle_s: float = 0.1
    """Continuous mode: how long a processed cloud waits for another before its stage
    runs. A robot that has just picked publishes the scene and the grasp cloud together;
    a grasp cloud among them means it holds something, so they start one place and no
    pick (see ContinuousTrigger)."""
    max_pending: int = 4
    """Requests allowed to wait while one runs; more are answered 'busy'."""
    torch_threads: int = 0
    """torch intra-op threads; 0: one per core this process may run on, less one (at least
    one). The node shares the machine with its DDS threads and the other nodes, and a torch
    thread that loses its core stalls the others at every parallel step: on a 2-core
    machine, with the benchmark's client on the same cores, 2 threads took pick 1.03-1.16 s
    and place 1.36-1.62 s per call, 1 thread 0.77-1.15 s and 1.09-1.22 s."""
    reach_min: tuple[float, ...] = ()
    """Lower corner of the box the robot can reach with the gripper origin (planning
    frame, metres); poses are sampled only inside it. Empty: no limit."""
    reach_max: tuple[float, ...] = ()
    """Upper corner of that box."""
    gripper_points_m: tuple[float, ...] = ()
    """Points of the gripper's body in its own frame (metres), flattened x, y, z per
    point: at place they stay above the reach box's floor with the held object
    (``SamplerConfig.floor_weight``). Empty: the held object's points only."""

    def __post_init__(self) -> None:
        if len(self.reach_min) != len(self.reach_max) or len(self.reach_min) not in (0, 3):
            raise ValueError("reach_min and reach_max must both be empty or both [x, y, z]")
        if len(self.gripper_points_m) % 3:
            raise ValueError("gripper_points_m must hold x, y, z for every point")
        if not self.task and not self.checkpoint_dir:
            raise ValueError("set task (for the shipped models) or checkpoint_dir")
        if self.num_samples < 0 or self.max_pending < 0 or self.torch_threads < 0:
            raise ValueError("num_samples, max_pending and torch_threads must be >= 0")
        if not self.continuous_settle_s >= 0:
            raise ValueError(f"continuous_settle_s must be >= 0, got {self.continuous_settle_s}")


class ContinuousTrigger:
    """Which stage a burst of clouds asks for, in continuous mode (thread-safe).

    The first cloud of a burst opens it (:meth:`arrived` returns True); its callback
    waits the settle time, then :meth:`decide` closes the burst: 'place' if a grasp cloud
    arrived in it (the robot holds something), else 'pick'. Clouds that arrive while a
    burst is open join it and start nothing, so a stream faster than the settle time
    still gets one decision per settle time.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._kinds: set[str] = set()

    def arrived(self, kind: str) -> bool:
        """Record a cloud ('scene' or 'grasp'); True if it opened a burst (its caller
        decides), False if it joined the open one."""
        if kind not in ("scene", "grasp"):
            raise ValueError(f"kind must be 'scene' or 'grasp', got {kind!r}")
        with self._lock:
            opened = not self._kinds
            self._kinds.add(kind)
            return opened

    def decide(self) -> str:
        """Close the open burst and name its stage."""
        with self._lock:
            if not self._kinds:
                raise RuntimeError("decide() without an open burst")
            stage = "place" if "grasp" in self._kinds else "pick"
            self._kinds.clear()
            return stage


def default_torch_threads() -> int:
    """One torch thread per core this process may run on, less one, and at least one."""
    return max(1, len(os.sched_getaffinity(0)) - 1)


def load_policy(config: InferenceConfig) -> EDFPolicy:
    """The policy named by ``config``.

    Raises:
        PolicyError: missing or corrupt checkpoint (path and reason), bad schedule.
    """
    torch.set_num_threads(config.torch_threads or default_torch_threads())
    directory = (
        Path(config.checkpoint_dir) if config.checkpoint_dir else models_dir() / config.task
    )
    try:
        sampler = load_sampler_config(config.sampler, config.sampling_file or None)
    except ValueError as error:
        raise PolicyError(f"sampling schedule '{config.sampler}': {error}") from error
    reach_box = (config.reach_min, config.reach_max) if config.reach_min else None
    gripper = np.reshape(config.gripper_points_m, (-1, 3))
    policy = EDFPolicy.from_checkpoint_dir(directory, sampler, reach_box, gripper)
    if field_kernel_enabled():
        load_kernels()  # built now if they must be (once, ~30 s each), not in a request
    return policy
