"""Demonstrations: the on-disk record, its consistency checks, and a recorder.

No simulation and no ROS here: ``edf demos`` (:mod:`edf_ros.sim.demos`) writes these
records from scripted demonstrations, ``edf record-demo`` from files, and
record_node from a live robot; ``edf train`` reads them.

Record format, version 1: one ``.npz`` file per demonstration (numpy's zip of
``.npy`` arrays, loaded with ``allow_pickle=False``), written to a temporary
file in the same folder and renamed into place, so a crash mid-write never
leaves a half record. Arrays:

===================  ===========  =========================================
key                  shape/dtype  content
===================  ===========  =========================================
``format_version``   () int64     ``1``
``meta_json``        () str       JSON: task, scenario, mode, seed, instance
                                  (shape parameters), fixture, frames
``scene_pick_xyz``   (N, 3) f32   scene cloud at pick time, world frame, m
``scene_pick_rgb``   (N, 3) f32   its colours in [0, 1]
``pick_pose``        (4, 4) f64   ``T_world_gripper`` of the executed grasp
``grasp_xyz``        (M, 3) f32   grasp cloud, gripper frame, m
``grasp_rgb``        (M, 3) f32   its colours
``scene_place_xyz``  (K, 3) f32   scene cloud at place time, world frame
``scene_place_rgb``  (K, 3) f32   its colours
``place_pose``       (4, 4) f64   ``T_world_gripper`` of the executed place
===================  ===========  =========================================
"""

from __future__ import annotations

import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from edf_ros.atomic import atomic_open
from edf_ros.geometry import PointCloud, PointCloudError
from edf_ros.perception import CloudProcessor, PerceptionConfig, PerceptionError

__all__ = [
    "DEMO_PARTS",
    "RECORD_FORMAT_VERSION",
    "DemoRecord",
    "DemoRecorder",
    "RecordError",
    "RecorderConfig",
    "check_demonstration",
    "load_record",
    "recorded_meta",
    "save_record",
]

RECORD_FORMAT_VERSION = 1
_CLOUDS = ("scene_pick", "grasp", "scene_place")
_POSES = ("pick_pose", "place_pose")
_FRAMES = {"scene_pick": "world", "grasp": "gripper", "scene_place": "world"}


class RecordError(ValueError):
    """A demonstration file is missing, truncated, malformed or of another version."""


@dataclass(frozen=True)
class DemoRecord:
    """One validated demonstration.

    Attributes:
        scene_pick: scene cloud at pick time (world frame).
        pick_pose: (4, 4) ``T_world_gripper`` of the grasp.
        grasp: grasp cloud (gripper frame) after the pick.
        scene_place: scene cloud at place time (world frame).
        place_pose: (4, 4) ``T_world_gripper`` of the place.
        meta: task, scenario, mode, seed, instance and fixture parameters.
    """

    scene_pick: PointCloud
    pick_pose: np.ndarray
    grasp: PointCloud
    scene_place: PointCloud
    place_pose: np.ndarray
    meta: dict

    @property
    def task(self) -> str:
        return str(self.meta["task"])

    @property
    def seed(self) -> int:
        return int(self.meta["seed"])


def save_record(record: DemoRecord, path: str | os.PathLike) -> None:
    """Write ``record`` atomically to ``path`` (an ``.npz`` file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {
        "format_version": np.int64(RECORD_FORMAT_VERSION),
        "meta_json": np.str_(json.dumps(record.meta, sort_keys=True)),
        "pick_pose": np.asarray(record.pick_pose, dtype=np.float64),
        "place_pose": np.asarray(record.place_pose, dtype=np.float64),
    }
    for name in _CLOUDS:
        cloud: PointCloud = getattr(record, name)
        arrays[f"{name}_xyz"], arrays[f"{name}_rgb"] = cloud.xyz, cloud.rgb
    with atomic_open(path, "wb", fsync=True) as stream:
        np.savez_compressed(stream, **arrays)


def load_record(path: str | os.PathLike) -> DemoRecord:
    """Read a record written by :func:`save_record`.

    Raises:
        RecordError: with the file name and what is wrong with it.
    """
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except FileNotFoundError as error:
        raise RecordError(f"{path}: no such demonstration file") from error
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as error:
        raise RecordError(
            f"{path}: not a readable demonstration file (truncated?): {error}"
        ) from error
    if "format_version" not in arrays:
        raise RecordError(f"{path}: no format_version: not an edf_ros demonstration record")
    version = int(arrays["format_version"])
    if version != RECORD_FORMAT_VERSION:
        raise RecordError(
            f"{path}: record format version {version}, expected {RECORD_FORMAT_VERSION}"
        )
    needed = ["meta_json", "pick_pose", "place_pose"]
    needed += [f"{n}_{part}" for n in _CLOUDS for part in ("xyz", "rgb")]
    missing = [key for key in needed if key not in arrays]
    if missing:
        raise RecordError(f"{path}: missing arrays {missing}")
    try:
        meta = json.loads(str(arrays["meta_json"]))
    except json.JSONDecodeError as error:
        raise RecordError(f"{path}: meta_json is not valid JSON: {error}") from error
    for key in ("pick_pose", "place_pose"):
        pose = arrays[key]
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise RecordError(f"{path}: {key} must be a finite (4, 4) matrix, got {pose.shape}")
    clouds = {}
    for name in _CLOUDS:
        try:
            clouds[name] = PointCloud(arrays[f"{name}_xyz"], arrays[f"{name}_rgb"], _FRAMES[name])
        except PointCloudError as error:
            raise RecordError(f"{path}: {name} cloud: {error}") from error
    return DemoRecord(
        clouds["scene_pick"],
        arrays["pick_pose"],
        clouds["grasp"],
        clouds["scene_place"],
        arrays["place_pose"],
        meta,
    )


def _gap(points: np.ndarray, cloud: PointCloud) -> float:
    """Distance from the nearest of ``points`` to the nearest point of ``cloud``."""
    return float(cKDTree(cloud.xyz).query(points)[0].min())


def check_demonstration(
    scene_pick: PointCloud,
    pick_pose: np.ndarray,
    grasp: PointCloud,
    scene_place: PointCloud,
    place_pose: np.ndarray,
    max_gap_m: float,
) -> list[str]:
    """What looks wrong with a demonstration, as messages (empty: it is consistent).

    The checks catch frame mix-ups: the gripper at the pick pose must be near the pick
    scene, the grasp cloud must hold points near the gripper origin, and the held object
    at the place pose must be near the place scene, each within ``max_gap_m``.
    """
    named = (("pick scene", scene_pick), ("grasp", grasp), ("place scene", scene_place))
    problems = [f"the {name} cloud is empty" for name, cloud in named if cloud.is_empty]
    if problems:
        return problems
    gripper = pick_pose[:3, 3][None]
    gap = _gap(gripper, scene_pick)
    if gap > max_gap_m:
        problems.append(
            f"at the pick pose the gripper is {gap:.3f} m from the nearest pick-scene point "
            f"(more than {max_gap_m} m): is the pose in the scene cloud's frame?"
        )
    gap = _gap(np.zeros((1, 3)), grasp)
    if gap > max_gap_m:
        problems.append(
            f"the grasp cloud's nearest point is {gap:.3f} m from the gripper origin (more "
            f"than {max_gap_m} m): is it in the gripper frame?"
        )
    held = grasp.transformed(place_pose).xyz
    gap = _gap(held, scene_place)
    if gap > max_gap_m:
        problems.append(
            f"at the place pose the held object is {gap:.3f} m from the nearest place-scene "
            f"point (more than {max_gap_m} m): is the pose in the scene cloud's frame?"
        )
    return problems


def recorded_meta(task: str, frames: dict, **extra) -> dict:
    """The ``meta`` of a demonstration recorded on a robot, not by the simulator's expert:
    no scenario, mode or seed; ``frames`` names the frames the clouds came in."""
    return {
        "task": task, "scenario": "recorded", "mode": "recorded", "seed": -1,
        "frames": frames, **extra,
    }  # fmt: skip


# what a demonstration is made of, in the order a robot sees them
DEMO_PARTS = ("scene_pick", "pick_pose", "grasp", "scene_place", "place_pose")


@dataclass(frozen=True)
class RecorderConfig:
    """How a live robot's demonstrations are recorded (record_node)."""

    task: str = "mug"
    """Task name written into each record (what ``edf train --task`` asks for)."""
    out_dir: str = "data/demos/recorded"
    """Folder the records go to, as ``demo_<task>_<NNNNNN>.npz``; never overwritten."""
    max_gap_m: float = 0.05
    """Distance of the frame checks (:func:`check_demonstration`)."""
    perception: PerceptionConfig = field(
        default_factory=lambda: PerceptionConfig(
            scene_voxel_size_m=0.004, grasp_voxel_size_m=0.004
        )
    )
    """Frame checks, crop boxes and voxels of the recorded clouds: fine voxels (edf demos
    records 4 mm), since training voxelizes them again on shifted grids."""

    def __post_init__(self) -> None:
        if not self.task or "/" in self.task:
            raise ValueError(f"task must be a non-empty name without '/', got {self.task!r}")
        if not self.out_dir:
            raise ValueError("out_dir must be non-empty")
        if not self.max_gap_m > 0:
            raise ValueError(f"max_gap_m must be > 0, got {self.max_gap_m!r}")


class DemoRecorder:
    """Collects the five parts of a demonstration as they are captured, checks, writes.

    A part captured again replaces the earlier capture; :meth:`save` writes only a
    complete, consistent demonstration and then starts the next one.
    """

    def __init__(self, config: RecorderConfig) -> None:
        self.config = config
        self.processor = CloudProcessor(config.perception)
        self.parts: dict[str, PointCloud | np.ndarray] = {}

    def capture_cloud(self, part: str, cloud: PointCloud) -> str:
        """Take ``cloud`` as ``part`` (scene_pick, grasp or scene_place); returns a summary.

        Raises:
            PerceptionError: wrong frame, or too few points once cropped.
        """
        if part not in _CLOUDS:
            raise ValueError(f"{part!r} is not a cloud of a demonstration")
        processed = (self.processor.grasp if part == "grasp" else self.processor.scene)(cloud)
        self.parts[part] = processed
        return f"{part}: {len(processed)} of {len(cloud)} points in '{processed.frame_id}'"

    def capture_pose(self, part: str, pose: np.ndarray, frame_id: str) -> str:
        """Take the gripper pose ``T_planning_gripper (4, 4)`` as ``part`` (pick_pose or
        place_pose); returns a summary.

        Raises:
            PerceptionError: the pose is not in the planning frame.
        """
        if part not in _POSES:
            raise ValueError(f"{part!r} is not a pose of a demonstration")
        planning = self.config.perception.planning_frame
        if frame_id != planning:
            raise PerceptionError(f"pose is in frame '{frame_id}', expected '{planning}'")
        self.parts[part] = np.asarray(pose, dtype=np.float64)
        x, y, z = self.parts[part][:3, 3]
        return f"{part}: gripper at ({x:.3f}, {y:.3f}, {z:.3f}) in '{planning}'"

    @property
    def missing(self) -> list[str]:
        """The parts not captured yet, in order."""
        return [part for part in DEMO_PARTS if part not in self.parts]

    def discard(self) -> None:
        """Forget every captured part."""
        self.parts = {}

    def next_path(self) -> Path:
        """The first free ``demo_<task>_<NNNNNN>.npz`` in ``out_dir``."""
        out, task = Path(self.config.out_dir), self.config.task
        taken = {p.name for p in out.glob(f"demo_{task}_*.npz")} if out.is_dir() else set()
        index = 0
        while f"demo_{task}_{index:06d}.npz" in taken:
            index += 1
        return out / f"demo_{task}_{index:06d}.npz"

    def save(self) -> Path:
        """Check and write the captured demonstration; returns the new record's path.

        Raises:
            RecordError: parts missing or inconsistent (the message lists them); nothing is
                written and the captured parts are kept, to be captured again.
        """
        if self.missing:
            raise RecordError(f"not captured yet: {', '.join(self.missing)}")
        parts = [self.parts[part] for part in DEMO_PARTS]  # DemoRecord's field order
        problems = check_demonstration(*parts, self.config.max_gap_m)
        if problems:
            raise RecordError("not written: " + "; ".join(problems))
        perception = self.config.perception
        frames = {"scene": perception.planning_frame, "grasp": perception.gripper_frame}
        meta = recorded_meta(self.config.task, frames)
        record = DemoRecord(*parts, meta)
        path = self.next_path()
        save_record(record, path)
        self.discard()
        return path
