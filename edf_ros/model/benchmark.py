"""Speed of the EDF model on synthetic clouds: encoders, energy, energy + pose gradient.

``python -m edf_ros.model.benchmark [--config config/model.yaml] [--threads 2]``.
Prints a table of medians (and optionally writes JSON); ``edf bench`` builds on
:func:`run_benchmark`. The synthetic scene is a table plane with a few
upright cylinders, voxelized like a real scene and cut to ``--scene-points``;
the grasp cloud is a closed cylinder around the gripper origin. Poses are
timed in two regimes: ``uniform`` (random over the scene's box, as at the
start of sampling: most query points see few or no neighbours) and
``surface`` (query points within 1 cm of scene points, as when chains have
converged: every query point sees a full neighbourhood, the worst case).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from edf_ros.geometry import PointCloud, random_rotation, transform_from_rt
from edf_ros.model._config import EDFConfig
from edf_ros.model._edf import EDFModel

__all__ = ["main", "run_benchmark", "synthetic_grasp", "synthetic_scene"]

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "config" / "model.yaml"


def synthetic_scene(num_points: int, voxel_size_m: float, seed: int = 0) -> PointCloud:
    """A voxelized table (plane) with four upright cylinders, cut to ``num_points``."""
    rng = np.random.default_rng(seed)
    side = 1.1 * np.sqrt(num_points) * voxel_size_m
    plane = np.column_stack(
        (rng.uniform(-side / 2, side / 2, (2, 40 * num_points)).T, np.zeros(40 * num_points))
    )
    parts = [plane]
    for cx, cy in rng.uniform(-side / 3, side / 3, (4, 2)):
        angle = rng.uniform(0, 2 * np.pi, 20000)
        height = rng.uniform(0, 0.12, 20000)
        parts.append(
            np.column_stack((cx + 0.04 * np.cos(angle), cy + 0.04 * np.sin(angle), height))
        )
    xyz = np.concatenate(parts).astype(np.float32)
    cloud = PointCloud(xyz, rng.uniform(0, 1, xyz.shape).astype(np.float32), "world")
    cloud = cloud.voxel_downsampled(voxel_size_m)
    keep = rng.permutation(len(cloud))[:num_points]
    return cloud.subset(np.sort(keep))


def synthetic_grasp(num_points: int, voxel_size_m: float, seed: int = 1) -> PointCloud:
    """A voxelized closed cylinder below the gripper origin, cut to ``num_points``."""
    rng = np.random.default_rng(seed)
    radius = 0.75 * np.sqrt(num_points) * voxel_size_m / np.pi
    angle = rng.uniform(0, 2 * np.pi, 50 * num_points)
    height = rng.uniform(-2 * radius, 0.0, 50 * num_points)
    wall = np.column_stack((radius * np.cos(angle), radius * np.sin(angle), height))
    disc = rng.uniform(-radius, radius, (50 * num_points, 2))
    disc = disc[(disc**2).sum(1) < radius**2]
    caps = [np.column_stack((disc, np.full(len(disc), z))) for z in (-2 * radius, 0.0)]
    xyz = np.concatenate([wall, *caps]).astype(np.float32)
    cloud = PointCloud(xyz, rng.uniform(0, 1, xyz.shape).astype(np.float32), "gripper")
    cloud = cloud.voxel_downsampled(voxel_size_m)
    return cloud.subset(np.sort(rng.permutation(len(cloud))[:num_points]))


def _time_ms(fn: Callable[[], Any], repeats: int, warmup: int = 2) -> tuple[float, float]:
    """(median, minimum) wall time in ms; on a shared machine the minimum is the better
    estimate of the uncontended cost, the median of what a user will see."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times), 1000 * min(times)


def _poses(scene: PointCloud, num: int, regime: str, generator: torch.Generator) -> torch.Tensor:
    rotation = random_rotation(num, generator)
    xyz = torch.from_numpy(scene.xyz)
    if regime == "uniform":
        low, high = xyz.min(0).values, xyz.max(0).values + torch.tensor([0, 0, 0.1])
        translation = low + (high - low) * torch.rand(num, 3, generator=generator)
    else:
        anchor = xyz[torch.randint(len(xyz), (num,), generator=generator)]
        translation = anchor + 0.01 * torch.randn(num, 3, generator=generator)
    return transform_from_rt(rotation, translation)


def _record(result: dict[str, Any], name: str, times: tuple[float, float]) -> None:
    result[f"{name}_ms"], result[f"{name}_min_ms"] = times


def run_benchmark(
    config: EDFConfig,
    scene_points: int = 3000,
    grasp_points: int = 1000,
    num_poses: int = 1000,
    repeats: int = 7,
    seed: int = 0,
) -> dict[str, Any]:
    """Time one model configuration: ``*_ms`` medians, ``*_min_ms`` minima, milliseconds.

    Args:
        config: the model to build (random weights: speed does not depend on them).
        scene_points: points in the (already voxelized) synthetic scene.
        grasp_points: points in the synthetic grasp cloud (place only).
        num_poses: poses per energy call.
        repeats: timed runs per figure (after two warm-up runs).
        seed: seed of weights, clouds and poses.

    Returns:
        A dict of plain numbers (ms) and sizes.
    """
    torch.manual_seed(seed)
    model = EDFModel(config).eval().requires_grad_(False)  # as the policy samples
    scene = synthetic_scene(scene_points, config.scene_voxel_size_m or 0.017, seed)
    grasp = synthetic_grasp(grasp_points, config.grasp_voxel_size_m or 0.014, seed + 1)
    result: dict[str, Any] = {
        "mode": config.mode,
        "descriptor_irreps": config.descriptor_irreps,
        "threads": torch.get_num_threads(),
        "scene_points": len(scene),
        "num_poses": num_poses,
        "load_average_1min": os.getloadavg()[0],
    }
    with torch.no_grad():
        encode = lambda: model.encode_scene_points(scene.xyz, scene.rgb)  # noqa: E731
        _record(result, "encode_scene", _time_ms(encode, max(3, repeats // 2), warmup=1))
        scene_enc = encode()
        if config.mode == "place":
            result["grasp_points"] = len(grasp)
            grasp_fn = lambda: model.encode_grasp_points(grasp.xyz, grasp.rgb)  # noqa: E731
            _record(result, "encode_grasp", _time_ms(grasp_fn, max(3, repeats // 2), warmup=1))
            grasp_enc = grasp_fn()
        else:
            grasp_enc = model.encode_grasp_points(None)
    result["num_query_points"] = int(grasp_enc.query_points_cm.shape[0])
    result["key_grid_max_candidates"] = scene_enc.key.grid.max_candidates
    generator = torch.Generator().manual_seed(seed)
    for regime in ("uniform", "surface"):
        poses = _poses(scene, num_poses, regime, generator)

        def forward(poses=poses):
            with torch.no_grad():
                return model.energy(poses, scene_enc, grasp_enc)

        def with_grad(poses=poses):
            leaf = poses.clone().requires_grad_(True)
            energy = model.energy(leaf, scene_enc, grasp_enc)
            return torch.autograd.grad(energy.sum(), leaf)[0]

        _record(result, f"energy_{regime}", _time_ms(forward, repeats))
        _record(result, f"energy_grad_{regime}", _time_ms(with_grad, repeats))
    return result


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the exit status."""
    from edf_ros.config import load_config

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="model YAML")
    parser.add_argument("--sections", nargs="+", default=["pick", "place"])
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--scene-points", type=int, default=3000)
    parser.add_argument("--grasp-points", type=int, default=1000)
    parser.add_argument("--poses", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", type=Path, default=None, help="also write results here")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    results = []
    for section in args.sections:
        config = load_config(EDFConfig, args.config, section)
        result = run_benchmark(
            config, args.scene_points, args.grasp_points, args.poses, args.repeats
        )
        result["config"] = f"{args.config.name}:{section}"
        results.append(result)
        print(f"[{result['config']}]")
        for key, value in result.items():
            if key != "config":
                print(
                    f"  {key:28s} {value:.1f}"
                    if isinstance(value, float)
                    else f"  {key:28s} {value}"
                )
    if args.json:
        args.json.write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
