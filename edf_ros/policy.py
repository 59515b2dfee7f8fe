"""The EDF policy: checkpoints plus a sampling schedule, answering ranked poses.

``EDFPolicy.infer(stage, scene, grasp)`` is the one call the CLI, the
evaluation runner and the ROS inference node make. Stages are the paper's:
``pick`` samples ``T_scene_gripper`` from the scene alone; ``place`` samples
the gripper pose that puts the observed grasp (gripper frame) into the scene.
"""

from __future__ import annotations

import os
import secrets
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from edf_ros.config import load_config
from edf_ros.geometry import PointCloud
from edf_ros.model import CheckpointError, EDFModel, load_checkpoint
from edf_ros.paths import config_path
from edf_ros.sampling import SamplerConfig, pose_box, sample_poses

__all__ = ["STAGES", "EDFPolicy", "PoseCandidates", "PolicyError", "floor_cost", "sampling_starts"]

STAGES = ("pick", "place")


class PolicyError(ValueError):
    """A request the policy cannot serve (unknown stage, empty cloud, missing model)."""


@dataclass
class PoseCandidates:
    """Distinct candidate poses, lowest energy first.

    Attributes:
        poses: (K, 4, 4) gripper poses in the scene's frame.
        energies: (K,) energies (lower is better), at place with the floor's cost
            added where it applies (``SamplerConfig.floor_weight``).
        counts: (K,) sampler chains that ended at each pose.
        frame_id: the scene's frame.
        timings: seconds per step: encode_scene, encode_grasp, mh, langevin, refine,
            merge, total.
    """

    poses: np.ndarray
    energies: np.ndarray
    counts: np.ndarray
    frame_id: str
    timings: dict[str, float] = field(default_factory=dict)


def load_sampler_config(name: str = "default", path: str | os.PathLike | None = None):
    """A named schedule from ``config/sampling.yaml`` (or ``path``)."""
    return load_config(SamplerConfig, path or config_path("sampling.yaml"), name)


def sampling_starts(model, scene, grasp, sampler: SamplerConfig, generator, pool: bool = True):
    """The candidate starts ``sampler`` asks of ``model`` (for :func:`sample_poses`): its
    ``start_pool`` of ``init_candidates`` poses (None with ``pool=False``), and for place
    with ``matched_anchors`` the best-matching (scene point, query point) pairs (else None).
    The policy and training's model-sample negatives start alike through it."""
    with torch.no_grad():
        starts = None
        if pool:
            starts = model.start_pool(
                scene, grasp, sampler.init_candidates, generator, matched=sampler.matched_starts
            )
        pairs = None
        if model.config.mode == "place" and sampler.matched_anchors:
            pairs = model.matched_pairs(scene, grasp, sampler.matched_anchors)
    return starts, pairs


def floor_cost(poses: torch.Tensor, points_m: torch.Tensor, floor_z: float, weight: float):
    """(B,) ``weight`` times the sum of the squared depths (cm) below ``floor_z`` of
    ``points_m`` (K, 3; the pose's own frame) carried by ``poses`` (B, 4, 4)."""
    heights = poses[:, 2, :3] @ points_m.to(poses.dtype).T + poses[:, 2, 3:4]
    depth_cm = torch.relu(floor_z - heights) * 100.0
    return weight * depth_cm.square().sum(-1)


def _points_array(points, name: str) -> np.ndarray | None:
    if points is None or len(points) == 0:
        return None
    array = np.asarray(points, dtype=np.float64)
    if array.ndim != 2 or array.shape[1] != 3 or not np.isfinite(array).all():
        raise PolicyError(f"{name} must be finite (K, 3) points, got shape {array.shape}")
    return array


class EDFPolicy:
    """Pick and/or place models with the schedule that samples them.

    Args:
        models: ``{"pick": EDFModel, "place": EDFModel}`` (either may be absent); they are
            put in eval mode and frozen (no parameter gradients).
        sampler: the sampling schedule.
        init_margin_m: poses are sampled in the scene's bounding box grown by this (and, for
            place, by the grasp cloud's reach from the gripper origin: see ``pose_box``).
        reach_box: optional (low, high) corners of the box the robot can reach with the
            gripper origin (planning frame, metres): poses are only sampled inside it
            (intersected with the scene's grown box). The energy of a flat surface cannot
            tell its two sides apart (a rotation maps a flat patch onto itself with its
            normal flipped), so without it chains can settle under the table. Its floor
            (``low[2]``) also bounds the held object and the gripper's body at place
            (``SamplerConfig.floor_weight``).
        gripper_points_m: (K, 3) points of the gripper's body in its own frame (metres),
            kept above the reach box's floor at place with the held object's query points;
            None: the held object's only.
    """

    def __init__(
        self,
        models: dict[str, EDFModel],
        sampler: SamplerConfig,
        init_margin_m: float = 0.05,
        reach_box: tuple | None = None,
        gripper_points_m=None,
    ) -> None:
        unknown = set(models) - set(STAGES)
        if unknown:
            raise PolicyError(f"unknown stage(s) {sorted(unknown)}; stages are {STAGES}")
        for stage, model in models.items():
            if model.config.mode != stage:
                raise PolicyError(f"the {stage} model was built for mode {model.config.mode!r}")
            # the policy only samples: no parameter gradients, so a pose gradient
            # computes nothing else (and the energy runs on the compiled kernel)
            model.eval().requires_grad_(False)
        self.models, self.sampler, self.init_margin_m = models, sampler, init_margin_m
        self.reach_box = reach_box
        self.gripper_points_m = _points_array(gripper_points_m, "gripper_points_m")

    @classmethod
    def from_checkpoint_dir(
        cls,
        directory: str | os.PathLike,
        sampler: SamplerConfig | None = None,
        reach_box: tuple | None = None,
        gripper_points_m=None,
    ) -> EDFPolicy:
        """Load ``pick.pt`` and ``place.pt`` from ``directory`` (at least one must exist).

        Raises:
            PolicyError: no checkpoint in the folder, or one is unreadable (path and reason).
        """
        directory = Path(directory)
        if not directory.is_dir():
            raise PolicyError(f"checkpoint folder {directory} does not exist")
        models = {}
        for stage in STAGES:
            path = directory / f"{stage}.pt"
            if path.exists():
                try:
                    models[stage] = load_checkpoint(path)
                except CheckpointError as error:
                    raise PolicyError(f"cannot load {path}: {error}") from error
        if not models:
            raise PolicyError(f"{directory} holds neither pick.pt nor place.pt")
        return cls(
            models,
            sampler or load_sampler_config(),
            reach_box=reach_box,
            gripper_points_m=gripper_points_m,
        )

    def _floor_term(self, stage: str, reach, grasp_encoding):
        """``(poses, energies) -> energies`` plus the floor's cost (see
        ``SamplerConfig.floor_weight``): place with a reach box only, else unchanged."""
        weight = self.sampler.floor_weight
        if stage != "place" or reach is None or weight == 0:
            return lambda poses, energies: energies
        floor_z = float(reach[0][2])
        points = grasp_encoding.query_points_m.detach()
        if self.gripper_points_m is not None:
            points = torch.cat((points, torch.as_tensor(self.gripper_points_m).to(points)))

        def with_floor(poses: torch.Tensor, energies: torch.Tensor) -> torch.Tensor:
            return energies + floor_cost(poses, points, floor_z, weight)

        return with_floor

    def _model_for(self, stage: str, scene: PointCloud, grasp: PointCloud | None):
        if stage not in STAGES:
            raise PolicyError(f"unknown task '{stage}'; expected one of {STAGES}")
        if stage not in self.models:
            raise PolicyError(f"no {stage} model loaded")
        if scene.is_empty:
            raise PolicyError("the scene cloud is empty")
        if stage == "place" and (grasp is None or grasp.is_empty):
            raise PolicyError("place needs a non-empty grasp cloud")
        return self.models[stage]

    def score(
        self, stage: str, scene: PointCloud, grasp: PointCloud | None, poses: np.ndarray
    ) -> np.ndarray:
        """The model's energies of given gripper poses ``(B, 4, 4)`` (planning frame,
        metres): its verdict on poses from elsewhere (a demonstration, a planner), on the
        same scale as the energies :meth:`infer` returns. Lower is better.

        Raises:
            PolicyError: as :meth:`infer`, or poses not of shape (B, 4, 4).
        """
        model = self._model_for(stage, scene, grasp)
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise PolicyError(f"poses must have shape (B, 4, 4), got {poses.shape}")
        with torch.no_grad():
            scene_encoding = model.encode_scene(scene)
            grasp_encoding = model.encode_grasp(grasp if stage == "place" else None)
            energies = model.energy(torch.as_tensor(poses), scene_encoding, grasp_encoding)
        return energies.double().numpy()

    def infer(
        self,
        stage: str,
        scene: PointCloud,
        grasp: PointCloud | None = None,
        num_samples: int | None = None,
        seed: int | None = None,
        reach_box: tuple | None = None,
    ) -> PoseCandidates:
        """Sample distinct gripper poses for ``stage``, best first.

        Args:
            stage: 'pick' or 'place'.
            scene: scene cloud in the planning frame (metres).
            grasp: grasp cloud in the gripper frame (place only).
            num_samples: how many distinct poses to return (None: all found).
            seed: sampler seed (None: a fresh random one).
            reach_box: (low, high) reachable box for this call (None: ``self.reach_box``).

        Raises:
            PolicyError: unknown stage, missing model, empty cloud.
        """
        model = self._model_for(stage, scene, grasp)
        timings = {}
        start = time.perf_counter()
        with torch.no_grad():
            scene_encoding = model.encode_scene(scene)
            timings["encode_scene"] = time.perf_counter() - start
            grasp_encoding = model.encode_grasp(grasp if stage == "place" else None)
            timings["encode_grasp"] = time.perf_counter() - start - timings["encode_scene"]
        if scene_encoding.num_points == 0:
            raise PolicyError("the scene cloud has no points after downsampling")

        reach = reach_box if reach_box is not None else self.reach_box
        floor = self._floor_term(stage, reach, grasp_encoding)

        def energy(poses: torch.Tensor) -> torch.Tensor:
            return floor(poses, model.energy(poses, scene_encoding, grasp_encoding))

        # the candidate starts are ranked on a cheaper query set: the first grid's, and of
        # it only the heaviest start_query_points (0: all)
        ranking_grasp = grasp_encoding.first_grid().heaviest(self.sampler.start_query_points)

        def start_energy(poses: torch.Tensor) -> torch.Tensor:
            return floor(poses, model.energy(poses, scene_encoding, ranking_grasp))

        low, high = pose_box(
            scene.xyz, self.init_margin_m, grasp.xyz if stage == "place" else None
        )
        if reach is not None:
            low = np.maximum(low, np.asarray(reach[0], dtype=float))
            high = np.minimum(high, np.asarray(reach[1], dtype=float))
            if np.any(low > high):
                raise PolicyError("the scene lies outside the reachable box")
        generator = torch.Generator().manual_seed(secrets.randbits(63) if seed is None else seed)
        pool, pairs = sampling_starts(
            model, scene_encoding, grasp_encoding, self.sampler, generator
        )
        result = sample_poses(
            energy,
            self.sampler,
            tuple(low),
            tuple(high),
            generator,
            anchor_points=scene_encoding.points_m,
            start_pool=pool,
            anchor_body_points=grasp_encoding.query_points_m if stage == "place" else None,
            start_energy_fn=start_energy,
            anchor_pairs=pairs,
        )
        timings.update(result.timings)
        timings["total"] = time.perf_counter() - start
        keep = slice(None) if num_samples is None else slice(0, num_samples)
        return PoseCandidates(
            poses=result.poses[keep].double().numpy(),
            energies=result.energies[keep].double().numpy(),
            counts=result.counts[keep].numpy(),
            frame_id=scene.frame_id,
            timings=timings,
        )
