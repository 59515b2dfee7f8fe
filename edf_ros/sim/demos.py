"""Scripted demonstrations and their on-disk record format.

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

Only demonstrations whose pick and place both succeeded when executed are
written.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from edf_ros.geometry import PointCloud, PointCloudError
from edf_ros.sim.config import SimConfig
from edf_ros.sim.episode import Episode

__all__ = [
    "RECORD_FORMAT_VERSION",
    "DemoRecord",
    "RecordError",
    "collect_demos",
    "load_record",
    "run_expert",
    "save_record",
]

RECORD_FORMAT_VERSION = 1
_CLOUDS = ("scene_pick", "grasp", "scene_place")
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
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".npz.tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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


def run_expert(
    task: str, scenario: str, seed: int, mode: str, config: SimConfig, observe: bool = True
) -> tuple[DemoRecord | None, str]:
    """Run the scripted expert on one scene; the record if it succeeded, and a reason if not."""
    with Episode(task, scenario, seed, config) as episode:
        scene_pick = episode.observe_scene() if observe else None
        rng = np.random.default_rng([seed, 17])
        pick = episode.expert_pick_pose(mode, rng)
        if pick is None:
            return None, "pick: no feasible expert grasp"
        result = episode.execute_pick(pick)
        if not result:
            return None, f"pick: {result.reason}"
        grasp = episode.observe_grasp() if observe else None
        scene_place = episode.observe_scene() if observe else None
        place = episode.expert_place_pose()
        if place is None:
            return None, "place: no reachable expert place pose"
        result = episode.execute_place(place)
        if not result:
            return None, f"place: {result.reason}"
        meta = {
            "task": task,
            "scenario": scenario,
            "mode": mode,
            "seed": int(seed),
            "instance": episode.scene.target.to_dict(),
            "fixture": episode.scene.fixture,
            "frames": {"scene": "world", "grasp": "gripper"},
            "gripper_frame": "origin between fingertips, +z approach, +y closing axis",
        }
        if not observe:
            empty = PointCloud(np.zeros((0, 3)))
            return DemoRecord(empty, pick, empty, empty, place, meta), ""
        return DemoRecord(scene_pick, pick, grasp, scene_place, place, meta), ""  # type: ignore[arg-type]


def collect_demos(
    task: str,
    n: int,
    mode: str,
    out_dir: str | os.PathLike,
    config: SimConfig,
    scenario: str = "upright",
    first_seed: int = 0,
    max_attempts: int | None = None,
    on_attempt: Callable[[bool, str], None] | None = None,
) -> list[Path]:
    """Collect ``n`` validated demonstrations into ``out_dir`` (``demo_<seed>.npz``).

    Seeds are tried in order from ``first_seed``; failed attempts are skipped.
    Returns the written paths.
    """
    out_dir = Path(out_dir)
    max_attempts = max_attempts if max_attempts is not None else 3 * n + 10
    written: list[Path] = []
    seed = first_seed
    while len(written) < n and seed < first_seed + max_attempts:
        record, reason = run_expert(task, scenario, seed, mode, config)
        if record is not None:
            path = out_dir / f"demo_{task}_{seed:06d}.npz"
            save_record(record, path)
            written.append(path)
        if on_attempt:
            on_attempt(record is not None, reason)
        seed += 1
    return written
