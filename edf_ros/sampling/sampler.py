"""Sampling poses g ~ exp(-E(g) / T) on SE(3) (EDF paper, appendix A.b).

Three stages, all chains batched:

0. the start: Haar-uniform rotations and uniform translations (the paper), or,
   with ``init_candidates > 0``, chains importance-resampled from candidate
   poses scored in one batch: the caller's pool (the model's
   descriptor-aligned poses) and poses anchored at observed points (or at the
   model's best-matching pairs of observed point and query point). Narrow
   grasp modes are rarely hit by random rotations; measured on one mug pick
   model, 10 held-out trials each: upright 7/10 picks from anchored
   random-rotation starts alone, 10/10 with the aligned pool added; `full`
   3/10 and 9/10;
1. Metropolis-Hastings with symmetric body-frame proposals (so the
   acceptance ratio is the energy ratio alone), then resampling by energy;
2. Langevin dynamics in the (quaternion, translation) parametrization: the
   quaternion moves along the natural gradient ``q <- normalize(q + 1/2 L(q) dw)``
   where ``L(q)`` maps body angular velocity to the quaternion derivative;
3. optional noise-free refinement (Adam) of each chain's pose.

Then poses are ranked by energy and near-duplicates merged, so a caller sees
distinct modes with how many chains ended in each.

Proposals and Langevin noise are drawn in the body frame: moving the
chains' initial distribution by a rigid transform moves the whole run by it
for the same random numbers (left equivariance of the sampler itself).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from edf_ros.geometry import (
    matrix_to_quaternion,
    quaternion_to_matrix,
    random_rotation,
    random_transform,
    so3_exp,
    transform_from_rt,
    transform_to_rt,
)
from edf_ros.sampling.config import SamplerConfig

__all__ = [
    "EnergyFn",
    "SampleResult",
    "body_gradients",
    "merge_poses",
    "pose_box",
    "quaternion_rate_matrix",
    "sample_poses",
]

EnergyFn = Callable[[Tensor], Tensor]
"""Maps poses ``(B, 4, 4)`` to energies ``(B,)``; differentiable in the poses."""


@dataclass
class SampleResult:
    """Ranked, merged poses.

    Attributes:
        poses: (K, 4, 4) distinct poses, lowest energy first.
        energies: (K,) their energies (with ``basin_samples``: their basins' mean energies).
        counts: (K,) how many chains were merged into each pose.
        chain_poses: (C, 4, 4) every chain's final pose, before merging.
        chain_energies: (C,) their energies.
        timings: seconds spent per stage ('mh', 'langevin', 'refine', 'merge').
    """

    poses: Tensor
    energies: Tensor
    counts: Tensor
    chain_poses: Tensor
    chain_energies: Tensor
    timings: dict[str, float] = field(default_factory=dict)


class _Box:
    """The translation support: an axis-aligned box in the chains' initial frame.

    The target density is taken as zero outside it (poses off the workspace
    mean nothing), so MH rejects proposals that leave it and the gradient
    steps are projected back onto it. Expressed in ``init_frame``, it moves
    with that frame, which keeps the sampler left-equivariant.
    """

    def __init__(self, low, high, frame: Tensor | None, dtype: torch.dtype) -> None:
        self.low = torch.as_tensor(low, dtype=dtype)
        self.high = torch.as_tensor(high, dtype=dtype)
        self.frame = None if frame is None else frame.to(dtype)

    def _local(self, translation: Tensor) -> Tensor:
        if self.frame is None:
            return translation
        rotation, origin = self.frame[:3, :3], self.frame[:3, 3]
        return (translation - origin) @ rotation

    def contains(self, translation: Tensor) -> Tensor:
        local = self._local(translation)
        return ((local >= self.low) & (local <= self.high)).all(dim=-1)

    def project(self, translation: Tensor) -> Tensor:
        local = torch.maximum(torch.minimum(self._local(translation), self.high), self.low)
        if self.frame is None:
            return local
        return local @ self.frame[:3, :3].T + self.frame[:3, 3]


def pose_box(scene_xyz, margin_m: float, grasp_xyz=None) -> tuple:
    """Corners ``(low, high)`` of the box of gripper origins worth sampling.

    The scene's bounding box grown by ``margin_m`` and, for place, by the grasp cloud's
    reach (its farthest point from the gripper origin): a bottle held by the neck touches
    the plate 20 cm below the gripper, outside the scene's box grown by a few cm.
    """
    scene_xyz = np.asarray(scene_xyz, dtype=float)
    reach = 0.0
    if grasp_xyz is not None and len(grasp_xyz):
        reach = float(np.linalg.norm(np.asarray(grasp_xyz, dtype=float), axis=1).max())
    grow = margin_m + reach
    return scene_xyz.min(axis=0) - grow, scene_xyz.max(axis=0) + grow


def quaternion_rate_matrix(q: Tensor) -> Tensor:
    """``L(q) (..., 4, 3)`` with ``dq/dt = 1/2 L(q) omega`` for body angular velocity omega.

    For (x, y, z, w) quaternions this is the matrix of ``q * (omega, 0)``.
    """
    x, y, z, w = q.unbind(-1)
    rows = (w, -z, y, z, w, -x, -y, x, w, -x, -y, -z)
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (4, 3))


def _randn(shape, generator, like: Tensor) -> Tensor:
    return torch.randn(shape, generator=generator, dtype=like.dtype).to(like.device)


def _chunked_energies(energy_fn, poses: Tensor, chunk: int = 2048) -> Tensor:
    """Energies of many poses without gradient, a bounded batch at a time (memory)."""
    with torch.no_grad():
        return torch.cat([energy_fn(part) for part in poses.split(chunk)])


def _body_perturbed(poses: Tensor, rotation_std: float, translation_std: float, generator):
    """``poses`` moved by Gaussian noise drawn in each pose's own frame: moving all poses by
    a rigid transform moves the results by it too (left equivariance)."""
    rotation, translation = transform_to_rt(poses)
    d_rot = so3_exp(rotation_std * _randn(translation.shape, generator, poses))
    d_trans = translation_std * _randn(translation.shape, generator, poses)
    return transform_from_rt(
        rotation @ d_rot, translation + (rotation @ d_trans[..., None])[..., 0]
    )


def _metropolis_hastings(energy_fn, poses, config, generator, box):
    with torch.no_grad():
        energies = energy_fn(poses)
        for _ in range(config.mh_steps):
            proposal = _body_perturbed(
                poses, config.mh_rotation_std_rad, config.mh_translation_std_m, generator
            )
            proposal_energies = energy_fn(proposal)
            log_accept = (energies - proposal_energies) / config.temperature
            uniform = torch.rand(energies.shape, generator=generator, dtype=poses.dtype)
            accept = torch.log(uniform.to(poses.device)) < log_accept
            accept &= box.contains(proposal[:, :3, 3])
            poses = torch.where(accept[:, None, None], proposal, poses)
            energies = torch.where(accept, proposal_energies, energies)
        if config.resample:
            logits = -(energies - energies.min()) / config.temperature
            probabilities = torch.softmax(logits, dim=0)
            index = torch.multinomial(probabilities, len(poses), True, generator=generator)
            poses, energies = poses[index], energies[index]
    return poses, energies


def _importance_start(
    energy_fn, config, generator, init_frame, box, anchor_points, pool, body_points, pairs
):
    """Chains drawn by importance resampling from candidate starts: the caller's ``pool``
    plus ``init_candidates`` poses with Haar rotations that put a body point (the origin,
    or one of ``body_points`` drawn at random) at an observed point, or, with ``pairs``
    (scene points, body points), body point i on scene point i for i drawn at random.

    Rotations and offsets are drawn in ``init_frame`` and the anchors are observed points,
    so the start moves with the scene like the uniform one (left equivariance).
    """
    dtype = box.low.dtype
    candidates = [] if pool is None else [torch.as_tensor(pool, dtype=dtype)]
    if pairs is not None:
        anchor_points, body_points = pairs
    if anchor_points is not None and len(anchor_points):
        anchors = torch.as_tensor(anchor_points, dtype=dtype)
        count = config.init_candidates
        index = torch.randint(len(anchors), (count,), generator=generator)
        rotation = random_rotation(count, generator, dtype)
        offset = config.init_offset_std_m * torch.randn(count, 3, generator=generator, dtype=dtype)
        if init_frame is not None:
            frame_rotation = init_frame[:3, :3].to(dtype)
            rotation = frame_rotation @ rotation
            offset = offset @ frame_rotation.T
        position = anchors[index] + offset
        if body_points is not None and len(body_points):
            body = torch.as_tensor(body_points, dtype=dtype)
            if pairs is None:
                index = torch.randint(len(body), (count,), generator=generator)
            chosen_body = body[index]
            position = position - (rotation @ chosen_body[..., None])[..., 0]
        candidates.append(transform_from_rt(rotation, position))
    candidates = torch.cat(candidates)
    rotation, translation = transform_to_rt(candidates)
    candidates = transform_from_rt(rotation, box.project(translation))
    energies = _chunked_energies(energy_fn, candidates)
    logits = -(energies - energies.min()) / config.temperature
    take = min(config.num_chains, len(candidates))
    chosen = torch.multinomial(torch.softmax(logits, 0), take, False, generator=generator)
    if take < config.num_chains:  # fewer candidates than chains: repeat some
        extra = torch.randint(take, (config.num_chains - take,), generator=generator)
        chosen = torch.cat((chosen, chosen[extra]))
    return candidates[chosen]


def body_gradients(energy_fn, poses: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Energies, body-frame rotation gradients and translation gradients of ``poses``.

    The rotation gradient is dE/dw of E(R exp(hat w), t) at w = 0, which equals the
    quaternion chain rule 1/2 L(q)^T dE/dq; it is read from one gradient G of the pose
    matrices as the skew part of R^T G, so no quaternion-to-matrix graph is built per
    step (per-op overhead dominates a 50-chain step).

    Returns:
        ((B,) energies, (B, 3) dE/dw, (B, 3) dE/dt), all detached.
    """
    leaf = poses.detach().requires_grad_(True)
    energies = energy_fn(leaf)
    (grad,) = torch.autograd.grad(energies.sum(), leaf)
    a = poses[:, :3, :3].detach().transpose(-1, -2) @ grad[:, :3, :3]
    grad_omega = torch.stack(
        (a[:, 2, 1] - a[:, 1, 2], a[:, 0, 2] - a[:, 2, 0], a[:, 1, 0] - a[:, 0, 1]), dim=-1
    )
    return energies.detach(), grad_omega, grad[:, :3, 3]


def _clip(step: Tensor, max_norm: float) -> Tensor:
    norm = step.norm(dim=-1, keepdim=True)
    return step * (max_norm / norm.clamp_min(max_norm))


def _langevin(energy_fn, poses, config, generator, box):
    rotation, t = transform_to_rt(poses.detach())
    q = matrix_to_quaternion(rotation)
    dt_r, dt_t, temp = (
        config.langevin_rotation_dt,
        config.langevin_translation_dt,
        config.temperature,
    )
    for _ in range(config.langevin_steps):
        rotation = quaternion_to_matrix(q)
        _, grad_omega, grad_t = body_gradients(energy_fn, transform_from_rt(rotation, t))
        d_omega = -dt_r * grad_omega / temp + (2 * dt_r) ** 0.5 * _randn(t.shape, generator, t)
        d_omega = _clip(d_omega, config.langevin_max_rotation_step_rad)
        body_noise = (2 * dt_t) ** 0.5 * _randn(t.shape, generator, t)
        world_noise = (rotation @ body_noise[..., None])[..., 0]
        d_t = _clip(-dt_t * grad_t / temp + world_noise, config.langevin_max_translation_step_m)
        q = q + 0.5 * (quaternion_rate_matrix(q) @ d_omega[..., None])[..., 0]
        q = q / q.norm(dim=-1, keepdim=True)
        t = box.project(t + d_t)
    return transform_from_rt(quaternion_to_matrix(q), t).detach()


def _refine(energy_fn, poses, config, box):
    # Both offsets live in each chain's starting frame: Adam scales coordinates one by one,
    # which in world coordinates would not commute with rotating the scene.
    rotation, translation = transform_to_rt(poses.detach())
    omega = torch.zeros_like(translation, requires_grad=True)
    offset = torch.zeros_like(translation, requires_grad=True)
    optimizer = torch.optim.Adam(
        [
            {"params": [omega], "lr": config.refine_rotation_lr},
            {"params": [offset], "lr": config.refine_translation_lr},
        ],
        fused=True,  # one kernel per step instead of a dozen small ops per parameter
    )

    def world_translation():
        return translation + (rotation @ offset[..., None])[..., 0]

    for _ in range(config.refine_steps):
        energy = energy_fn(transform_from_rt(rotation @ so3_exp(omega), world_translation()))
        # Gradients of the pose only: a model's parameter gradients stay untouched.
        omega.grad, offset.grad = torch.autograd.grad(energy.sum(), (omega, offset))
        optimizer.step()
        with torch.no_grad():
            projected = box.project(world_translation())
            offset.copy_(
                (rotation.transpose(-1, -2) @ (projected - translation)[..., None])[..., 0]
            )
    return transform_from_rt(rotation @ so3_exp(omega), world_translation()).detach()


def _basin_energies(energy_fn, poses: Tensor, config, generator) -> Tensor:
    """(K,) mean energy of ``config.basin_samples`` body-frame perturbations of each pose."""
    count, samples = len(poses), config.basin_samples
    perturbed = _body_perturbed(
        poses.repeat_interleave(samples, 0),
        config.basin_rotation_std_rad,
        config.basin_translation_std_m,
        generator,
    )
    return _chunked_energies(energy_fn, perturbed).reshape(count, samples).mean(1)


def merge_poses(
    poses: Tensor, energies: Tensor, translation_m: float, angle_rad: float
) -> tuple[Tensor, Tensor, Tensor]:
    """Greedy non-maximum suppression: lowest energy first, absorbing close poses.

    Returns:
        Kept poses (K, 4, 4), their energies (K,), and counts (K,) of merged chains.
    """
    order = torch.argsort(energies)
    poses, energies = poses[order], energies[order]
    rotation, translation = transform_to_rt(poses)
    # numpy, row by row: a torch call per chain cost more than the comparisons themselves.
    # The angle test uses cos(angle) = (trace(R_a^T R_b) - 1) / 2, a dot product of rows.
    flat_rotation = rotation.detach().reshape(-1, 9).double().cpu().numpy()
    positions = translation.detach().double().cpu().numpy()
    cos_limit = math.cos(angle_rad)
    unassigned = np.ones(len(poses), dtype=bool)
    kept, counts = [], []
    for i in range(len(poses)):
        if not unassigned[i]:
            continue
        near = np.square(positions - positions[i]).sum(1) < translation_m**2
        aligned = (flat_rotation @ flat_rotation[i] - 1) / 2 > cos_limit
        members = near & aligned & unassigned
        kept.append(i)
        counts.append(int(members.sum()))
        unassigned &= ~members
    index = torch.tensor(kept, dtype=torch.long)
    return poses[index], energies[index], torch.tensor(counts)


def sample_poses(
    energy_fn: EnergyFn,
    config: SamplerConfig,
    translation_low: Tensor | tuple[float, float, float],
    translation_high: Tensor | tuple[float, float, float],
    generator: torch.Generator,
    init_frame: Tensor | None = None,
    dtype: torch.dtype = torch.float32,
    anchor_points: Tensor | None = None,
    start_pool: Tensor | None = None,
    anchor_body_points: Tensor | None = None,
    start_energy_fn: EnergyFn | None = None,
    anchor_pairs: tuple[Tensor, Tensor] | None = None,
    initial_poses: Tensor | None = None,
) -> SampleResult:
    """Sample poses from exp(-E / T) and return distinct modes, best first.

    Args:
        energy_fn: poses (B, 4, 4) -> energies (B,).
        config: the schedule.
        translation_low, translation_high: box (metres) of the translations: chains start
            uniformly in it and never leave it.
        generator: the only source of randomness.
        init_frame: optional (4, 4) transform applied on the left to the initial
            poses (the box is expressed in this frame).
        dtype: float32 for speed, float64 for tests.
        anchor_points: (N, 3) observed points (metres) for ``config.init_candidates``.
        start_pool: (P, 4, 4) further candidate starts (e.g. the model's descriptor-aligned
            poses, :meth:`edf_ros.model.EDFModel.aligned_poses`), resampled with the
            anchored ones when ``config.init_candidates > 0``.
        anchor_body_points: (M, 3) points in the pose's own frame (metres), one of which
            each anchored start puts on its anchor when ``config.anchor_query_points``
            (else, or if None, the origin). For place, the grasp's query points: the held
            object, not the gripper, touches the scene.
        start_energy_fn: the energy that ranks the candidate starts (default
            ``energy_fn``): ranking thousands of candidates is the sampler's largest cost,
            and a cheaper approximation of the same energy picks starts about as well.
        anchor_pairs: (N, 3) scene points and (N, 3) body points (metres): each anchored
            start puts body point i on scene point i, i drawn at random, instead of drawing
            from ``anchor_points`` and ``anchor_body_points`` apart (place: the model's
            best-matching pairs, :meth:`edf_ros.model.EDFModel.matched_pairs`).
        initial_poses: (C, 4, 4) chain states to continue from (persistent chains) instead
            of drawing ``config.num_chains`` starts; translations outside the box are
            projected into it.
    """
    timings = {}
    start = time.perf_counter()
    box = _Box(translation_low, translation_high, init_frame, dtype)
    has_anchors = anchor_points is not None and len(anchor_points) > 0
    has_pool = start_pool is not None and len(start_pool) > 0
    has_pairs = anchor_pairs is not None and len(anchor_pairs[0]) > 0
    if initial_poses is not None:
        poses = initial_poses.to(dtype).clone()
        poses[:, :3, 3] = box.project(poses[:, :3, 3])
    elif config.init_candidates and (has_anchors or has_pool or has_pairs):
        poses = _importance_start(
            start_energy_fn or energy_fn,
            config,
            generator,
            init_frame,
            box,
            anchor_points,
            start_pool if has_pool else None,
            anchor_body_points if config.anchor_query_points else None,
            anchor_pairs if has_pairs else None,
        )
    else:
        poses = random_transform(
            config.num_chains, translation_low, translation_high, generator, dtype
        )
        if init_frame is not None:
            poses = init_frame.to(dtype) @ poses
    timings["init"] = time.perf_counter() - start
    start = time.perf_counter()
    poses, _ = _metropolis_hastings(energy_fn, poses, config, generator, box)
    timings["mh"] = time.perf_counter() - start
    start = time.perf_counter()
    if config.langevin_steps:
        poses = _langevin(energy_fn, poses, config, generator, box)
    timings["langevin"] = time.perf_counter() - start
    start = time.perf_counter()
    if config.refine_steps:
        poses = _refine(energy_fn, poses, config, box)
    timings["refine"] = time.perf_counter() - start
    start = time.perf_counter()
    with torch.no_grad():
        energies = energy_fn(poses)
    kept, kept_energies, counts = merge_poses(
        poses, energies, config.merge_translation_m, config.merge_angle_rad
    )
    if config.basin_samples:
        kept_energies = _basin_energies(energy_fn, kept, config, generator)
        order = torch.argsort(kept_energies)
        kept, kept_energies, counts = kept[order], kept_energies[order], counts[order]
    timings["merge"] = time.perf_counter() - start
    return SampleResult(kept, kept_energies, counts, poses, energies, timings)
