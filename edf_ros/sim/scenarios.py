"""Seeded scene generation for the five evaluation scenarios.

=============  ===========  ================  ===========
scenario       instance     target pose       distractors
=============  ===========  ================  ===========
``upright``    train        upright           none
``pose``       train        lying or tilted,  none
                            maybe on a support
``instance``   unseen       upright           none
``distractor`` train        upright           ``n_distractors``
``full``       unseen       as ``pose``       ``n_distractors``
=============  ===========  ================  ===========

In every scenario the fixture (hanger or plate) is jittered in position and
yaw. Each part of the scene draws from its own child of the seed's
``SeedSequence``, so the same seed gives the same scene bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet_data
from scipy.spatial.transform import Rotation

from edf_ros.sim.config import SCENARIOS, SimConfig
from edf_ros.sim.gripper import Gripper
from edf_ros.sim.meshes import mesh_asset, parse_mesh_spec
from edf_ros.sim.objects import ShapeParams, build_asset, random_rgba, sample_params
from edf_ros.sim.tasks import Task, make_task
from edf_ros.sim.tasks.base import TARGET
from edf_ros.sim.world import SimWorld, matrix_to_pose

__all__ = ["PYBULLET_DISTRACTORS", "Scene", "build_scene"]

TARGET_CENTRE = np.array([0.0, -0.1])
# a lying target's grasp line: from its top end outwards (pre-grasp offset + palm),
# and how far distractor centres keep from it (half a palm + a distractor's radius)
CORRIDOR_LENGTH_M, CORRIDOR_CLEARANCE_M = 0.14, 0.11
CORRIDOR_FOOTPRINT_M = 0.065  # and how far its footprint keeps (half a palm + margin)
FIXTURE_CENTRE = np.array([0.0, 0.14])
# pybullet_data objects used only as distractors (never targets), with a scale
PYBULLET_DISTRACTORS = (
    ("duck_vhacd.urdf", 0.8),
    ("teddy_vhacd.urdf", 0.8),
    ("lego/lego.urdf", 1.5),
    ("jenga/jenga.urdf", 0.7),
    ("cube_small.urdf", 0.8),
    *((f"random_urdfs/{i:03d}/{i:03d}.urdf", 0.7) for i in range(12)),
)


@dataclass
class Scene:
    """A built world and what the episode needs to know about it."""

    world: SimWorld
    gripper: Gripper
    task: Task
    task_name: str
    scenario: str
    seed: int
    target: ShapeParams
    fixture: dict
    distractors: list[str] = field(default_factory=list)
    support_height_m: float = 0.0


def _yaw_matrix(yaw: float, xyz) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", yaw).as_matrix()
    T[:3, 3] = xyz
    return T


def _drop_onto(world: SimWorld, name: str, surface_z: float) -> None:
    """Shift a body down (or up) so its lowest point is 3 mm above ``surface_z``."""
    low, _ = world.aabb(name)
    T = world.object_pose(name)
    T[2, 3] += surface_z + 0.003 - low[2]
    world.set_object_pose(name, T)


def _target_orientation(task: Task, lying: bool, rng: np.random.Generator) -> np.ndarray:
    yaw = rng.uniform(0, 2 * np.pi)
    if lying:
        spin = rng.uniform(0, 2 * np.pi)
        return Rotation.from_euler("zxz", [spin, np.pi / 2, yaw], degrees=False).as_matrix()
    tilt = rng.uniform(0, np.radians(30)) if task.lying_probability() == 0 else 0.0
    return (Rotation.from_euler("z", yaw) * Rotation.from_euler("x", tilt)).as_matrix()


def build_scene(task_name: str, scenario: str, seed: int, config: SimConfig) -> Scene:
    """Build and settle the scene of ``(task, scenario, seed)``."""
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; choose from {SCENARIOS}")
    task = make_task(task_name)
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(5)]
    rng_instance, rng_fixture, rng_pose, rng_place, rng_distractor = streams
    cache = Path(config.cache_dir) if config.cache_dir else None
    world = SimWorld()
    world.add_box("table", [0.5, 0.5, 0.025], _yaw_matrix(0, [0, 0, -0.025]), [0.82, 0.78, 0.7, 1])

    jitter, yaw_jitter = (
        config.fixture_position_jitter_m,
        np.radians(config.fixture_yaw_jitter_deg),
    )
    fixture_xy = FIXTURE_CENTRE + rng_fixture.uniform(-jitter, jitter, 2)
    T_fixture = _yaw_matrix(rng_fixture.uniform(-yaw_jitter, yaw_jitter), [*fixture_xy, 0])
    fixture = task.build_fixture(world, T_fixture, rng_fixture, cache)

    split = "unseen" if scenario in ("instance", "full") else "train"
    params = sample_params(task_name, split, rng_instance)
    posed = scenario in ("pose", "full")
    lying = posed and rng_pose.random() < task.lying_probability()
    support = posed and rng_pose.random() < 0.5
    support_h = float(rng_pose.uniform(0.02, 0.1)) if support else 0.0
    T_target = np.eye(4)
    T_target[:3, :3] = _target_orientation(task, lying, rng_pose) if posed else np.eye(3)
    if not posed:
        T_target[:3, :3] = Rotation.from_euler("z", rng_pose.uniform(0, 2 * np.pi)).as_matrix()
    xy = TARGET_CENTRE + rng_place.uniform(-0.05, 0.05, 2)
    if support:
        world.add_box(
            "support",
            [0.1, 0.1, support_h / 2],
            _yaw_matrix(0, [*xy, support_h / 2]),
            [0.45, 0.5, 0.55, 1],
        )
    T_target[:3, 3] = [*xy, 0.3]
    world.add_asset(TARGET, build_asset(params, cache), T_target)
    # the target's centre (not its frame origin) goes over the chosen spot
    centre = world.body_pose(TARGET)[:2, 3]
    T_target = world.object_pose(TARGET)
    T_target[:2, 3] += xy - centre
    world.set_object_pose(TARGET, T_target)
    _drop_onto(world, TARGET, support_h)

    names = []
    if scenario in ("distractor", "full"):
        corridor = _grasp_corridor(world.object_pose(TARGET), params)
        names = _add_distractors(world, config, rng_distractor, xy, fixture_xy, cache, corridor)
    gripper = Gripper(world, config.gripper, _park_pose(config))
    world.step(world.steps_for(1.5))
    if names:  # a lying target may have rolled while settling: clear its grasp line again
        corridor = _grasp_corridor(world.object_pose(TARGET), params)
        blocking = [name for name in names if _blocks(world, name, corridor)]
        for name in blocking:
            world.remove(name)
            names.remove(name)
        if blocking:
            world.step(world.steps_for(0.3))
    return Scene(
        world, gripper, task, task_name, scenario, seed, params, fixture, names, support_h
    )


def _park_pose(config: SimConfig) -> np.ndarray:
    """Out of every camera's crop box, pointing down."""
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.0, 0.0, config.execution.observe_height_m]
    return T


def _top_height(params: ShapeParams) -> float:
    """Height of the target's open end or cap above its base, object frame."""
    d = params.dims
    if params.kind == "bottle":
        return d["body_height"] + d["shoulder"] + d["neck_height"]
    return d["depth"] if params.kind == "bowl" else d["height"]


def _grasp_corridor(T_target: np.ndarray, params: ShapeParams):
    """Segment ``(start, end)`` in xy a gripper needs free to grasp a lying target, or None.

    A lying target is grasped at its top end (rim or cap) along its axis: the
    pre-grasp pose sits ``pregrasp_offset_m`` beyond it, with the palm behind.
    Distractors ringed round the centre blocked that line (bottle ``full``
    scenes with no feasible expert grasp), so they keep clear of it.
    """
    axis = T_target[:3, 2]
    if abs(axis[2]) > 0.7:  # upright or nearly: grasped from above
        return None
    direction = axis[:2] / np.linalg.norm(axis[:2])
    top = (T_target @ np.array([0, 0, _top_height(params), 1.0]))[:2]
    return top, top + CORRIDOR_LENGTH_M * direction


def _segment_distance(point: np.ndarray, start: np.ndarray, end: np.ndarray) -> float:
    d = end - start
    t = np.clip(np.dot(point - start, d) / np.dot(d, d), 0.0, 1.0)
    return float(np.linalg.norm(point - (start + t * d)))


def _blocks(world: SimWorld, name: str, corridor) -> bool:
    """Whether body ``name``'s footprint comes within ``CORRIDOR_FOOTPRINT_M`` of ``corridor``."""
    if corridor is None:
        return False
    low, high = world.aabb(name)
    reach = float(np.max(high[:2] - low[:2])) / 2
    return _segment_distance((low[:2] + high[:2]) / 2, *corridor) - reach < CORRIDOR_FOOTPRINT_M


def _add_distractors(world, config, rng, target_xy, fixture_xy, cache, corridor=None) -> list[str]:
    pool: list[tuple[str, object]] = [("urdf", entry) for entry in PYBULLET_DISTRACTORS]
    pool += [("primitive", kind) for kind in ("box", "cylinder", "cone")]
    pool += [("mesh", spec) for spec in config.distractor_meshes]
    placed: list[np.ndarray] = []
    names = []
    for i in range(config.n_distractors):
        for _ in range(200):
            angle, radius = rng.uniform(0, 2 * np.pi), rng.uniform(0.12, 0.19)
            xy = target_xy + radius * np.array([np.cos(angle), np.sin(angle)])
            ok = np.all(np.abs(xy) < 0.26) and np.linalg.norm(xy - fixture_xy) > 0.17
            if corridor is not None:
                ok = ok and _segment_distance(xy, *corridor) > CORRIDOR_CLEARANCE_M
            if ok and all(np.linalg.norm(xy - other) > 0.09 for other in placed):
                break
        else:
            continue  # no free spot left: fewer distractors rather than a blocked target
        placed.append(xy)
        kind, entry = pool[int(rng.integers(len(pool)))]
        name = f"distractor{i}"
        T = _yaw_matrix(rng.uniform(0, 2 * np.pi), [*xy, 0.2])
        if kind == "urdf":
            file, scale = entry  # type: ignore[misc]
            pos, quat = matrix_to_pose(T)
            body = world.client.loadURDF(
                str(Path(pybullet_data.getDataPath()) / file), pos, quat, globalScaling=scale
            )
            world.register(name, body)
            world.client.changeVisualShape(body, -1, rgbaColor=list(random_rgba(rng)))
        elif kind == "primitive" and entry == "box":
            half = rng.uniform(0.015, 0.035, 3)
            world.add_box(name, half, T, random_rgba(rng), mass_kg=0.15)
        elif kind == "primitive":
            dims = {"radius": round(float(rng.uniform(0.02, 0.035)), 4)}
            dims["height"] = round(float(rng.uniform(0.04, 0.1)), 4)
            params = ShapeParams(str(entry), dims, random_rgba(rng), 0.15, "distractor")
            world.add_asset(name, build_asset(params, cache), T)
        else:
            path, scale = parse_mesh_spec(str(entry))
            asset = mesh_asset(path, scale, 0.15, random_rgba(rng), cache)
            world.add_asset(name, asset, T)
        _drop_onto(world, name, 0.0)
        if _blocks(world, name, corridor):
            world.remove(name)
            continue
        names.append(name)
    return names
