"""Scripted demonstrations in simulation.

The record format is :mod:`edf_ros.demonstrations`' (re-exported here). Only
demonstrations whose pick and place both succeeded when executed are written.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from edf_ros.demonstrations import (
    RECORD_FORMAT_VERSION,
    DemoRecord,
    RecordError,
    load_record,
    save_record,
)
from edf_ros.geometry import PointCloud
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
