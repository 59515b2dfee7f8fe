"""``edf record-demo``: one demonstration record from your own robot's clouds and poses.

A demonstration is what ``edf demos`` records in simulation: the scene at pick time,
the gripper pose of the grasp, the grasp cloud (the held object seen in the gripper
frame), the scene at place time and the gripper pose of the place. Record each of
yours with the clouds as files (``.npz`` from ``PointCloud.save_npz``, ``.ply`` or
``.pcd``) and the poses as ``x,y,z,qx,qy,qz,qw`` (metres, quaternion x-y-z-w, as
``edf infer`` prints them; ``T_planning_gripper``; write ``--pick-pose=-0.1,...`` when
the first number is negative) or a ``.npy`` 4x4 matrix, then train with
``edf train --task TASK --demos DIR``.

Before writing, the record is checked the way a frame mix-up shows: the gripper at the
pick pose must be near the pick scene, the grasp cloud must hold points near the
gripper, and the held object at the place pose must be near the place scene, each
within ``--max-gap-m``. A record that fails is not written (an existing file is never
overwritten by a bad one).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from edf_ros.demonstrations import DemoRecord, check_demonstration, recorded_meta, save_record
from edf_ros.geometry import PointCloudError
from edf_ros.geometry.cloud_files import load_cloud

__all__ = ["parse_pose"]


def parse_pose(text: str) -> np.ndarray:
    """(4, 4) from ``x,y,z,qx,qy,qz,qw`` or a ``.npy`` file holding a 4x4 matrix.

    Raises:
        ValueError: not 7 numbers, a quaternion far from unit length, or a bad matrix.
    """
    if text.endswith(".npy"):
        try:
            pose = np.load(text, allow_pickle=False)
        except (OSError, ValueError) as error:
            raise ValueError(f"{text}: not a readable .npy file ({error})") from error
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (4, 4) or not np.isfinite(pose).all():
            raise ValueError(f"{text}: expected a finite 4x4 matrix, got shape {pose.shape}")
        rotation = pose[:3, :3]
        if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-4) or not np.allclose(
            pose[3], [0, 0, 0, 1]
        ):
            raise ValueError(f"{text}: not a rigid transform (rotation block or last row)")
        return pose
    try:
        values = [float(v) for v in text.replace(" ", ",").split(",") if v]
    except ValueError as error:
        raise ValueError(f"pose '{text}': not numbers ({error})") from error
    if len(values) != 7 or not np.isfinite(values).all():
        raise ValueError(f"pose '{text}': expected 7 finite numbers x,y,z,qx,qy,qz,qw")
    quaternion = np.array(values[3:])
    if abs(np.linalg.norm(quaternion) - 1.0) > 1e-3:
        raise ValueError(
            f"pose '{text}': quaternion length {np.linalg.norm(quaternion):.4f}, expected 1"
        )
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    pose[:3, 3] = values[:3]
    return pose


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="edf record-demo",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--task", required=True, help="task name (what edf train --task asks)")
    parser.add_argument("--scene-pick", required=True, type=Path, help="scene cloud at pick")
    parser.add_argument("--pick-pose", required=True, help="x,y,z,qx,qy,qz,qw or a 4x4 .npy")
    parser.add_argument("--grasp", required=True, type=Path, help="grasp cloud, gripper frame")
    parser.add_argument("--scene-place", required=True, type=Path, help="scene cloud at place")
    parser.add_argument("--place-pose", required=True, help="x,y,z,qx,qy,qz,qw or a 4x4 .npy")
    parser.add_argument("--out", required=True, type=Path, help="record to write (.npz)")
    parser.add_argument(
        "--max-gap-m",
        type=float,
        default=0.05,
        help="consistency checks' distance (default 0.05 m: a grasp touches the object)",
    )
    parser.add_argument("--force", action="store_true", help="replace an existing --out")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.out.suffix != ".npz":
        print(f"edf record-demo: --out must end in .npz, got {args.out}", file=sys.stderr)
        return 2
    if args.out.exists() and not args.force:
        print(f"edf record-demo: {args.out} exists (--force to replace it)", file=sys.stderr)
        return 1
    try:
        clouds = {
            name: load_cloud(path, "")
            for name, path in (
                ("scene_pick", args.scene_pick),
                ("grasp", args.grasp),
                ("scene_place", args.scene_place),
            )
        }
        pick_pose, place_pose = parse_pose(args.pick_pose), parse_pose(args.place_pose)
    except (PointCloudError, OSError, ValueError) as error:
        print(f"edf record-demo: {error}", file=sys.stderr)
        return 1
    problems = check_demonstration(
        clouds["scene_pick"], pick_pose, clouds["grasp"], clouds["scene_place"], place_pose,
        args.max_gap_m,
    )  # fmt: skip
    if problems:
        print("edf record-demo: not written:\n  " + "\n  ".join(problems), file=sys.stderr)
        return 1
    # a record's frames are fixed (edf_ros.demonstrations sets them on loading); the files'
    # own names are kept in meta
    meta = recorded_meta(
        args.task,
        {name: cloud.frame_id for name, cloud in clouds.items()},
        sources={
            "scene_pick": str(args.scene_pick),
            "grasp": str(args.grasp),
            "scene_place": str(args.scene_place),
        },
    )
    scene_pick, grasp, scene_place = clouds["scene_pick"], clouds["grasp"], clouds["scene_place"]
    record = DemoRecord(scene_pick, pick_pose, grasp, scene_place, place_pose, meta)
    save_record(record, args.out)
    print(
        f"edf record-demo: wrote {args.out} ({args.task}: {len(scene_pick)} + {len(grasp)} + "
        f"{len(scene_place)} points)"
    )
    return 0
