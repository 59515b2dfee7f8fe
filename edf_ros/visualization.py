"""Pictures of sampled gripper poses over the cloud they were sampled on (no ROS).

The gripper's wireframe and the energy colours are shared with the RViz markers
of ``infer_node`` (:mod:`edf_ros.ros.markers`), so a pose looks the same in
both. Matplotlib is imported only when a picture is drawn.
"""

from __future__ import annotations

import os
import textwrap
from pathlib import Path

import numpy as np

from edf_ros.geometry import PointCloud

__all__ = ["GRIPPER_SEGMENTS_M", "energy_badness", "gripper_lines", "plot_poses"]

# Gripper frame (edf_ros.sim.gripper): origin between the fingertips, +z approach,
# fingers at y = +/- opening / 2 reaching back along -z to the palm, then the stem.
_OPENING_M, _FINGER_M, _STEM_M = 0.08, 0.05, 0.04
GRIPPER_SEGMENTS_M = np.array(
    [
        ((0, -_OPENING_M / 2, 0), (0, -_OPENING_M / 2, -_FINGER_M)),
        ((0, _OPENING_M / 2, 0), (0, _OPENING_M / 2, -_FINGER_M)),
        ((0, -_OPENING_M / 2, -_FINGER_M), (0, _OPENING_M / 2, -_FINGER_M)),
        ((0, 0, -_FINGER_M), (0, 0, -_FINGER_M - _STEM_M)),
    ]
)
"""(4, 2, 3) line segments of the gripper's outline in its own frame, metres."""

_MAX_SCENE_POINTS = 20_000  # more only slows the drawing: the points overlap at this size
# Scene points drawn without antialiasing, in 16 shades per channel: each blended edge
# pixel is a new colour to the PNG coder (a bowl scene from above: 239 KB antialiased,
# 21 KB without, 15 KB with the shades), and at this size the eye sees no difference.
_COLOUR_LEVELS = 16
_MARGIN_M = 0.12  # scene shown around the drawn poses (and the placed object)


def energy_badness(energies: np.ndarray) -> np.ndarray:
    """(K,) in [0, 1]: 0 for the lowest energy, 1 for the highest (all 0 if equal)."""
    energies = np.asarray(energies, dtype=np.float64)
    span = float(np.ptp(energies)) if len(energies) > 1 else 0.0
    if span <= 0:
        return np.zeros(len(energies))
    return (energies - energies.min()) / span


def gripper_lines(poses: np.ndarray) -> np.ndarray:
    """(K, 4, 2, 3) the gripper outline's segments at each pose ``(K, 4, 4)``."""
    poses = np.asarray(poses, dtype=np.float64)
    return (
        GRIPPER_SEGMENTS_M @ poses[:, None, :3, :3].transpose(0, 1, 3, 2)
        + poses[:, None, None, :3, 3]
    )


def plot_poses(
    path: str | os.PathLike,
    scene: PointCloud,
    poses: np.ndarray,
    energies: np.ndarray | None,
    grasp: PointCloud | None = None,
    title: str = "",
    highlight: int = 0,
) -> Path:
    """Write a PNG: the scene from above and from the side, with each pose's gripper.

    Args:
        path: the PNG to write (its folder must exist).
        scene: the cloud the poses were sampled on (its frame is the poses' frame).
        poses: (K, 4, 4) gripper poses, best first; K >= 1.
        energies: (K,) their energies: green is the lowest, red the highest; None (a
            ranked list without energies, as a PoseArray): coloured by rank.
        grasp: for place, the grasp cloud in the gripper frame: drawn where the
            highlighted pose puts the held object.
        title: the figure's title.
        highlight: index of the pose drawn thick (the best; or the one executed).

    Returns:
        ``path``.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 3 or poses.shape[1:] != (4, 4) or len(poses) == 0:
        raise ValueError(f"poses must have shape (K, 4, 4) with K >= 1, got {poses.shape}")
    ranked = energies is None
    energies = np.arange(len(poses), dtype=np.float64) if ranked else np.asarray(energies, float)
    if energies.shape != (len(poses),):
        raise ValueError(f"energies must have shape ({len(poses)},), got {energies.shape}")
    if not 0 <= highlight < len(poses):
        raise ValueError(f"highlight {highlight} is not a pose index (0..{len(poses) - 1})")
    lines = gripper_lines(poses)
    held = grasp.transformed(poses[highlight]).xyz if grasp is not None and len(grasp) else None
    drawn = lines.reshape(-1, 3) if held is None else np.concatenate((lines.reshape(-1, 3), held))
    low, high = drawn.min(0) - _MARGIN_M, drawn.max(0) + _MARGIN_M
    inside = np.all((scene.xyz >= low) & (scene.xyz <= high), axis=1)
    xyz, rgb = scene.xyz[inside], scene.rgb[inside]
    if len(xyz) > _MAX_SCENE_POINTS:  # evenly thinned, the same picture every time
        keep = np.linspace(0, len(xyz) - 1, _MAX_SCENE_POINTS).astype(int)
        xyz, rgb = xyz[keep], rgb[keep]
    shades = np.round(rgb * (_COLOUR_LEVELS - 1)) / (_COLOUR_LEVELS - 1)
    badness = energy_badness(energies)
    colour_of = np.c_[badness, 1.0 - badness, np.full(len(poses), 0.1)]  # green to red
    frame = scene.frame_id or "scene frame"
    figure, axes = plt.subplots(1, 2, figsize=(11, 5.4), layout="constrained")
    views = (((0, 1), "from above"), ((0, 2), "from the side"))
    for axis, ((u, v), name) in zip(axes, views, strict=True):
        axis.scatter(xyz[:, u], xyz[:, v], c=shades, s=2, linewidths=0, antialiased=False)
        if held is not None:
            axis.scatter(
                held[:, u], held[:, v], c="#d95f02", s=1.5, alpha=0.3, linewidths=0,
                antialiased=False,
            )  # fmt: skip
        others = [i for i in range(len(poses) - 1, -1, -1) if i != highlight]
        for group, width, alpha in ((others, 1.2, 0.7), ([highlight], 3.0, 1.0)):
            # one artist per group, the highlighted drawn last (on top)
            segments = lines[group][..., [u, v]].reshape(-1, 2, 2)
            colours = np.repeat(colour_of[group], lines.shape[1], axis=0)
            axis.add_collection(
                LineCollection(segments, colors=colours, linewidths=width, alpha=alpha)
            )
        axis.set_aspect("equal")
        axis.set_xlim(low[u], high[u])
        axis.set_ylim(low[v], high[v])
        axis.set_xlabel(f"{'xyz'[u]} (m, {frame})")
        axis.set_ylabel(f"{'xyz'[v]} (m)")
        axis.set_title(name, fontsize=10)
    if ranked:
        caption = f"{len(poses)} poses, ranked from the first (green) to the last (red)"
    else:
        caption = f"{len(poses)} poses, energy {energies.min():.2f} (green) to "
        caption += f"{energies.max():.2f} (red)"
    caption += f"; thick: rank {highlight + 1}"
    if held is not None:
        caption += ", orange: the held object there"
    title = textwrap.fill(title, 120)  # a failure's reason can be long
    figure.suptitle(f"{title}\n{caption}" if title else caption, fontsize=10)
    path = Path(path)
    figure.savefig(path, dpi=80)
    plt.close(figure)
    return path
