"""``edf infer``: ranked pick or place poses for a saved cloud, offline (no ROS)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch

from edf_ros.geometry import PointCloudError, matrix_to_quaternion
from edf_ros.geometry.cloud_files import load_cloud
from edf_ros.policy import STAGES, EDFPolicy, PolicyError, load_sampler_config
from edf_ros.visualization import plot_poses


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="edf infer", description=__doc__)
    parser.add_argument(
        "--checkpoint", required=True, type=Path, help="folder with pick.pt/place.pt"
    )
    parser.add_argument(
        "--scene", required=True, type=Path, help="scene cloud (.npz/.ply/.pcd), planning frame"
    )
    parser.add_argument(
        "--grasp", type=Path, help="grasp cloud (.npz/.ply/.pcd), gripper frame: runs place"
    )
    parser.add_argument(
        "--task", choices=STAGES, help="default: place if --grasp is given, else pick"
    )
    parser.add_argument("--num", type=int, default=5, help="how many distinct poses to print")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--sampler", default="default", help="section of config/sampling.yaml")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument(
        "--image", type=Path, help="also draw the poses over the scene (and the held object) here"
    )
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    stage = args.task or ("place" if args.grasp else "pick")
    try:
        policy = EDFPolicy.from_checkpoint_dir(args.checkpoint, load_sampler_config(args.sampler))
        scene = load_cloud(args.scene, "")
        grasp = load_cloud(args.grasp, "") if args.grasp else None
        result = policy.infer(stage, scene, grasp, args.num, args.seed)
        if args.image:
            title = f"edf infer {stage}: {args.checkpoint}, scene {args.scene.name}"
            plot_poses(args.image, scene, result.poses, result.energies, grasp, title)
    except (PolicyError, PointCloudError, OSError, ValueError) as error:
        print(f"edf infer: {error}", file=sys.stderr)
        return 1
    quaternions = matrix_to_quaternion(torch.from_numpy(result.poses[:, :3, :3])).numpy()
    rows = [
        {
            "rank": i + 1,
            "xyz_m": p[:3, 3].tolist(),
            "quat_xyzw": q.tolist(),
            "energy": float(e),
            "chains": int(c),
        }
        for i, (p, q, e, c) in enumerate(
            zip(result.poses, quaternions, result.energies, result.counts, strict=True)
        )
    ]
    if args.json:
        print(
            json.dumps(
                {
                    "task": stage,
                    "frame_id": result.frame_id,
                    "poses": rows,
                    "timings_s": result.timings,
                    "image": str(args.image) if args.image else None,
                },
                indent=2,
            )
        )
        return 0
    print(f"{stage} poses in frame '{result.frame_id}' (best first):")
    header = ["rank", "x", "y", "z", "qx", "qy", "qz", "qw", "energy", "chains"]
    print(" ".join(f"{name:>8}" for name in header))
    for row in rows:
        values = [*row["xyz_m"], *row["quat_xyzw"], row["energy"]]
        numbers = " ".join(f"{v:8.4f}" for v in values)
        print(f"{row['rank']:>8} {numbers} {row['chains']:>8}")
    timing = ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in result.timings.items())
    print(f"timings: {timing}")
    if args.image:
        print(f"picture: {args.image}")
    return 0
