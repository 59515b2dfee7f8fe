"""The SE(3) sampler against energies with a known answer."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from edf_ros.geometry import (
    geodesic_angle,
    quaternion_to_matrix,
    random_rotation,
    random_transform,
    so3_exp,
    transform_from_rt,
    transform_to_rt,
)
from edf_ros.sampling import (
    SamplerConfig,
    body_gradients,
    merge_poses,
    pose_box,
    quaternion_rate_matrix,
    sample_poses,
)


def concentrated_energy(rotation0, translation0, kappa, sigma_m):
    """von Mises-Fisher-like rotation term times a Gaussian translation term."""

    def energy(poses):
        rotation, translation = transform_to_rt(poses)
        trace = (rotation0.transpose(-1, -2) @ rotation).diagonal(dim1=-2, dim2=-1).sum(-1)
        return kappa * (3 - trace) / 2 + ((translation - translation0) ** 2).sum(-1) / (
            2 * sigma_m**2
        )

    return energy


def bimodal_energy(modes, weights):
    log_weights = torch.log(torch.tensor(weights, dtype=torch.float64))

    def energy(poses):
        terms = torch.stack(
            [lw - mode(poses) for lw, mode in zip(log_weights, modes, strict=True)], dim=-1
        )
        return -torch.logsumexp(terms, dim=-1)

    return energy


@pytest.fixture
def generator():
    return torch.Generator().manual_seed(5)


def test_quaternion_rate_matrix_is_the_body_frame_derivative():
    q = torch.nn.functional.normalize(torch.randn(10, 4, dtype=torch.float64), dim=-1)
    omega = torch.randn(10, 3, dtype=torch.float64) * 1e-6
    stepped = quaternion_to_matrix(q) @ so3_exp(omega)
    predicted = q + 0.5 * (quaternion_rate_matrix(q) @ omega[..., None])[..., 0]
    assert torch.allclose(quaternion_to_matrix(predicted), stepped, atol=1e-11)
    # L(q)^T L(q) = I: the natural-gradient step is an isometry of the tangent space.
    rate = quaternion_rate_matrix(q)
    assert torch.allclose(
        rate.transpose(-1, -2) @ rate, torch.eye(3, dtype=torch.float64).expand(10, 3, 3)
    )


def test_body_gradients_are_the_quaternion_chain_rule_and_the_body_derivative(generator):
    rotation0 = random_rotation(1, generator, torch.float64)[0]
    translation0 = torch.tensor([0.05, -0.02, 0.1], dtype=torch.float64)
    energy = concentrated_energy(rotation0, translation0, kappa=30.0, sigma_m=0.05)
    q = torch.nn.functional.normalize(torch.randn(8, 4, dtype=torch.float64), dim=-1)
    t = torch.randn(8, 3, dtype=torch.float64) * 0.1
    poses = transform_from_rt(quaternion_to_matrix(q), t)
    energies, grad_omega, grad_t = body_gradients(energy, poses)
    # the appendix's natural gradient: 1/2 L(q)^T dE/dq, through the quaternion
    q_leaf, t_leaf = q.clone().requires_grad_(True), t.clone().requires_grad_(True)
    total = energy(transform_from_rt(quaternion_to_matrix(q_leaf), t_leaf)).sum()
    grad_q, expected_t = torch.autograd.grad(total, (q_leaf, t_leaf))
    rate = quaternion_rate_matrix(q)
    expected_omega = 0.5 * (rate.transpose(-1, -2) @ grad_q[..., None])[..., 0]
    assert torch.allclose(grad_omega, expected_omega, atol=1e-10)
    assert torch.allclose(grad_t, expected_t, atol=1e-10)
    assert torch.allclose(energies, energy(poses))
    # and a finite difference along a body-frame rotation
    h, axis = 1e-6, torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)
    rotation, _ = transform_to_rt(poses)
    turned = transform_from_rt(rotation @ so3_exp(h * axis.expand(8, 3)), t)
    difference = (energy(turned) - energy(poses)) / h
    assert torch.allclose(difference, grad_omega @ axis, atol=1e-4)


def test_sampler_concentrates_on_the_minimum(generator):
    rotation0 = random_rotation(1, generator, torch.float64)[0]
    translation0 = torch.tensor([0.05, -0.02, 0.1], dtype=torch.float64)
    energy = concentrated_energy(rotation0, translation0, kappa=300.0, sigma_m=0.004)
    config = SamplerConfig(num_chains=200, mh_steps=200, langevin_steps=50, refine_steps=50)
    result = sample_poses(energy, config, (-0.2,) * 3, (0.2,) * 3, generator, dtype=torch.float64)
    best_rotation, best_translation = transform_to_rt(result.poses[0])
    assert geodesic_angle(best_rotation, rotation0) < math.radians(2)
    assert (best_translation - translation0).norm() < 0.002
    assert torch.all(result.energies[1:] >= result.energies[:-1])  # ranked
    assert result.counts.sum() == config.num_chains
    assert set(result.timings) == {"init", "mh", "langevin", "refine", "merge"}


def test_sampler_reproduces_both_modes_in_proportion(generator):
    eye = torch.eye(3, dtype=torch.float64)
    # Modes 5 cm and 30 degrees apart: distinct, with a barrier low enough for MH to mix,
    # so the proportions come from the energy and not from where chains started.
    turned = so3_exp(torch.tensor([0.0, 0.0, math.pi / 6], dtype=torch.float64))
    centre_a = torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64)
    centre_b = torch.tensor([0.05, 0.0, 0.0], dtype=torch.float64)
    modes = [
        concentrated_energy(eye, centre_a, kappa=20.0, sigma_m=0.012),
        concentrated_energy(turned, centre_b, kappa=20.0, sigma_m=0.012),
    ]
    energy = bimodal_energy(modes, [0.7, 0.3])
    config = SamplerConfig(
        num_chains=2000,
        mh_steps=600,
        resample=False,
        langevin_steps=0,
        refine_steps=0,
        mh_rotation_std_rad=0.3,
        mh_translation_std_m=0.02,
        merge_translation_m=0.02,
    )
    result = sample_poses(
        energy, config, (-0.05,) * 3, (0.11,) * 3, generator, dtype=torch.float64
    )
    rotation, translation = transform_to_rt(result.chain_poses)
    nearer_a = (translation - centre_a).norm(dim=-1) < (translation - centre_b).norm(dim=-1)
    fraction_a = nearer_a.double().mean().item()
    assert abs(fraction_a - 0.7) < 0.05, fraction_a
    # Both modes come back among the best distinct poses, refined onto the minima.
    refined = sample_poses(
        energy,
        SamplerConfig(num_chains=200, mh_steps=100, refine_steps=60, langevin_steps=10),
        (-0.05,) * 3,
        (0.11,) * 3,
        generator,
        dtype=torch.float64,
    )
    top_rotation, top_translation = transform_to_rt(refined.poses[:2])
    assert sorted(round(float(x), 2) for x in top_translation[:, 0]) == [0.0, 0.05]
    assert geodesic_angle(eye, rotation[nearer_a]).median() < 0.4


def test_sampler_is_reproducible_and_left_equivariant(generator):
    rotation0 = random_rotation(1, generator, torch.float64)[0]
    translation0 = torch.tensor([0.0, 0.0, 0.05], dtype=torch.float64)
    energy = concentrated_energy(rotation0, translation0, kappa=50.0, sigma_m=0.01)
    config = SamplerConfig(
        num_chains=32, mh_steps=30, langevin_steps=10, refine_steps=0, resample=False
    )
    a, b = (
        sample_poses(
            energy,
            config,
            (-0.1,) * 3,
            (0.1,) * 3,
            torch.Generator().manual_seed(3),
            dtype=torch.float64,
        )
        for _ in range(2)
    )
    assert torch.equal(a.chain_poses, b.chain_poses)
    # Moving the energy and the initial distribution by delta moves every chain by delta.
    delta = random_transform(1, (-1,) * 3, (1,) * 3, generator, torch.float64)[0]
    inverse = torch.linalg.inv(delta)
    moved = sample_poses(
        lambda poses: energy(inverse @ poses),
        config,
        (-0.1,) * 3,
        (0.1,) * 3,
        torch.Generator().manual_seed(3),
        init_frame=delta,
        dtype=torch.float64,
    )
    assert torch.allclose(moved.chain_poses, delta @ a.chain_poses, atol=1e-7)


def test_merge_poses_keeps_distinct_modes():
    poses = torch.eye(4, dtype=torch.float64).repeat(5, 1, 1)
    poses[:, 0, 3] = torch.tensor([0.0, 0.001, 0.5, 0.502, 0.0])
    poses[4, :3, :3] = torch.diag(torch.tensor([1.0, -1.0, -1.0]))
    energies = torch.tensor([1.0, 0.5, 2.0, 3.0, 0.1], dtype=torch.float64)
    kept, kept_energies, counts = merge_poses(poses, energies, 0.01, math.radians(15))
    assert kept_energies.tolist() == [0.1, 0.5, 2.0]
    assert counts.tolist() == [1, 2, 2]


def test_basin_ranking_puts_a_wide_well_above_a_slightly_deeper_spike():
    wide, spike = torch.tensor([0.05, 0.0, 0.0]), torch.tensor([-0.05, 0.0, 0.0])

    def energy(poses):
        t = poses[:, :3, 3]
        well = torch.exp(-(t - wide).square().sum(-1) / (2 * 0.02**2))
        narrow = 1.01 * torch.exp(-(t - spike).square().sum(-1) / (2 * 0.001**2))
        return -torch.maximum(well, narrow)

    pool = torch.eye(4, dtype=torch.float64).repeat(2, 1, 1)
    pool[0, :3, 3], pool[1, :3, 3] = wide, spike
    plain = SamplerConfig(
        num_chains=2, init_candidates=1, mh_steps=0, resample=False, langevin_steps=0,
        refine_steps=0,
    )  # fmt: skip
    ranked = {}
    for name, config in (("own", plain), ("basin", dataclasses.replace(plain, basin_samples=64))):
        result = sample_poses(
            energy, config, (-0.1,) * 3, (0.1,) * 3, torch.Generator().manual_seed(0),
            dtype=torch.float64, start_pool=pool,
        )  # fmt: skip
        ranked[name] = result.poses[:, 0, 3].tolist()
        assert torch.all(result.energies[1:] >= result.energies[:1])
    assert ranked["own"] == pytest.approx([-0.05, 0.05])
    assert ranked["basin"] == pytest.approx([0.05, -0.05])


def test_merge_poses_thresholds_are_the_geodesic_angle_and_the_distance():
    # rotations about a random axis by 14 and 16 degrees, offsets of 9 and 11 mm
    axis = torch.tensor([0.3, -0.5, 0.8], dtype=torch.float64)
    axis = axis / axis.norm()
    poses = torch.eye(4, dtype=torch.float64).repeat(5, 1, 1)
    poses[1, :3, :3] = so3_exp(math.radians(14) * axis)
    poses[2, :3, :3] = so3_exp(math.radians(16) * axis)
    poses[3, :3, 3] = 0.009 * axis
    poses[4, :3, 3] = 0.011 * axis
    energies = torch.arange(5, dtype=torch.float64)
    kept, _, counts = merge_poses(poses, energies, 0.01, math.radians(15))
    assert torch.equal(kept, poses[[0, 2, 4]])
    assert counts.tolist() == [3, 1, 1]


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="num_chains"):
        SamplerConfig(num_chains=0)
    with pytest.raises(ValueError, match="temperature"):
        SamplerConfig(temperature=0.0)


def test_shipped_schedules_load():
    from pathlib import Path

    from edf_ros.config import load_config

    path = Path(__file__).parents[2] / "config" / "sampling.yaml"
    default = load_config(SamplerConfig, path, "default")
    paper = load_config(SamplerConfig, path, "paper")
    assert (paper.num_chains, paper.mh_steps, paper.langevin_steps, paper.refine_steps) == (
        100,
        1000,
        300,
        100,
    )
    assert default.mh_steps < paper.mh_steps
    fast = load_config(SamplerConfig, path, "fast")  # the default with cheaper start ranking
    assert fast.start_query_points == 8 and default.start_query_points == 0
    assert dataclasses.replace(fast, start_query_points=0) == default
    basin = load_config(SamplerConfig, path, "basin")  # the default ranked by basins
    assert basin.basin_samples > 0 and default.basin_samples == 0
    assert dataclasses.replace(basin, basin_samples=0) == default


def test_chains_never_leave_the_translation_box(generator):
    """A minimum outside the box pulls chains to the box's face, not beyond it."""
    energy = concentrated_energy(
        torch.eye(3, dtype=torch.float64),
        torch.tensor([0.5, 0.0, 0.0], dtype=torch.float64),
        5.0,
        0.05,
    )
    config = SamplerConfig(num_chains=64, mh_steps=50, langevin_steps=30, refine_steps=30)
    result = sample_poses(energy, config, (-0.1,) * 3, (0.1,) * 3, generator, dtype=torch.float64)
    translation = result.chain_poses[:, :3, 3]
    assert (translation >= -0.1 - 1e-12).all() and (translation <= 0.1 + 1e-12).all()
    assert translation[:, 0].max() > 0.09  # pushed against the face nearest the minimum


def test_chains_continue_from_given_poses(generator):
    """``initial_poses`` (persistent chains): no fresh starts; a translation outside the box
    is projected onto it, and the chains then move as usual."""
    energy = concentrated_energy(
        torch.eye(3, dtype=torch.float64), torch.zeros(3, dtype=torch.float64), 5.0, 0.05
    )
    initial = random_transform(6, (-0.1,) * 3, (0.1,) * 3, generator, torch.float64)
    initial[0, :3, 3] = torch.tensor([0.3, 0.0, -0.05], dtype=torch.float64)
    still = SamplerConfig(
        num_chains=64, mh_steps=0, langevin_steps=0, refine_steps=0, resample=False
    )
    result = sample_poses(
        energy, still, (-0.1,) * 3, (0.1,) * 3, generator, dtype=torch.float64,
        initial_poses=initial,
    )  # fmt: skip
    assert result.chain_poses.shape == (6, 4, 4)  # as many chains as given, not num_chains
    expected = initial.clone()
    expected[0, 0, 3] = 0.1
    torch.testing.assert_close(result.chain_poses, expected, rtol=0, atol=1e-12)
    moving = dataclasses.replace(still, mh_steps=20, langevin_steps=10)
    moved = sample_poses(
        energy, moving, (-0.1,) * 3, (0.1,) * 3, generator, dtype=torch.float64,
        initial_poses=initial,
    ).chain_poses  # fmt: skip
    assert not torch.allclose(moved, expected)
    assert energy(moved).mean() < energy(expected).mean()


def test_anchored_start_puts_chains_at_low_energy_points(generator):
    """Importance-resampled starts: chains begin at the observed points where E is low."""
    rotation0 = random_rotation(1, generator, torch.float64)[0]
    target = torch.tensor([0.05, -0.03, 0.02], dtype=torch.float64)
    energy = concentrated_energy(rotation0, target, kappa=2.0, sigma_m=0.02)
    others = random_transform(200, (-0.1,) * 3, (0.1,) * 3, generator, torch.float64)
    anchors = torch.cat((target[None], others[:, :3, 3]))
    start_only = dict(mh_steps=0, langevin_steps=0, refine_steps=0, resample=False)
    anchored, uniform = (
        sample_poses(
            energy,
            SamplerConfig(num_chains=32, init_candidates=candidates, **start_only),
            (-0.1,) * 3,
            (0.1,) * 3,
            torch.Generator().manual_seed(1),
            dtype=torch.float64,
            anchor_points=anchors,
        )
        for candidates in (2000, 0)
    )
    assert anchored.chain_energies.median() < 0.5 * uniform.chain_energies.median()
    near = (anchored.chain_poses[:, :3, 3] - target).norm(dim=-1) < 0.05
    assert near.float().mean() > 0.5


def _anchored_starts(count: int, seed: int, anchor_query_points=False, **anchors):
    """The chains' anchored starts alone (flat energy, no MCMC): (rotations, translations)."""
    config = SamplerConfig(
        num_chains=count, init_candidates=count, init_offset_std_m=1e-9,
        anchor_query_points=anchor_query_points,
        mh_steps=0, langevin_steps=0, refine_steps=0, resample=False,
    )  # fmt: skip
    result = sample_poses(
        lambda poses: torch.zeros(len(poses), dtype=poses.dtype),
        config,
        (-1.0,) * 3,
        (1.0,) * 3,
        torch.Generator().manual_seed(seed),
        dtype=torch.float64,
        **anchors,
    )
    return transform_to_rt(result.chain_poses)


def test_anchored_starts_put_a_body_point_on_an_anchor(generator):
    """With body points (place: the held object's query points), each anchored start puts
    one of them, not the pose's origin, on an observed point; the origin is elsewhere."""
    body = torch.tensor([[0.0, 0.0, -0.1], [0.05, 0.0, -0.12]], dtype=torch.float64)
    anchors = random_transform(50, (-0.1,) * 3, (0.1,) * 3, generator, torch.float64)[:, :3, 3]
    rotation, translation = _anchored_starts(
        64, 2, anchor_query_points=True, anchor_points=anchors, anchor_body_points=body
    )
    posed = translation[:, None] + (rotation[:, None] @ body[None, :, :, None])[..., 0]  # (C,2,3)
    to_anchor = (posed[:, :, None] - anchors[None, None]).norm(dim=-1).amin(dim=(1, 2))
    assert (to_anchor < 1e-6).all()
    origin_to_anchor = (translation[:, None] - anchors[None]).norm(dim=-1).amin(dim=1)
    assert (origin_to_anchor > 1e-3).float().mean() > 0.9


def test_anchor_pairs_put_each_body_point_on_its_own_anchor(generator):
    """With ``anchor_pairs``, a start puts body point i on scene point i, never on another
    pair's point, with rotations spread over SO(3) (not one orientation per pair)."""
    anchors = random_transform(6, (-0.3,) * 3, (0.3,) * 3, generator, torch.float64)[:, :3, 3]
    body = random_transform(6, (-0.1,) * 3, (0.1,) * 3, generator, torch.float64)[:, :3, 3]
    rotation, translation = _anchored_starts(200, 3, anchor_pairs=(anchors, body))
    posed = translation[:, None] + (rotation[:, None] @ body[None, :, :, None])[..., 0]  # (C,6,3)
    on_own_anchor = (posed - anchors[None]).norm(dim=-1) < 1e-6  # (C, 6)
    assert (on_own_anchor.sum(1) == 1).all()
    assert len(set(on_own_anchor.int().argmax(1).tolist())) == 6  # every pair is used
    approach = rotation[:, :, 2]  # Haar: the approach axes cover the sphere
    assert approach.mean(0).norm() < 0.2


def test_pose_box_grows_by_the_grasp_clouds_reach():
    """Place: a held object 20 cm below the gripper touches the scene only with the gripper
    origin 20 cm above it, so the box grows by the grasp cloud's farthest point."""
    scene = np.array([[-0.2, -0.2, 0.0], [0.2, 0.2, 0.01]])
    low, high = pose_box(scene, 0.05)
    assert np.allclose(low, [-0.25, -0.25, -0.05]) and np.allclose(high, [0.25, 0.25, 0.06])
    grasp = np.array([[0.0, 0.0, 0.2], [0.01, 0.0, 0.05]])
    low, high = pose_box(scene, 0.05, grasp)
    assert np.allclose(high, [0.45, 0.45, 0.26]) and np.allclose(low, [-0.45, -0.45, -0.25])
    assert np.allclose(pose_box(scene, 0.05, np.zeros((0, 3)))[1], [0.25, 0.25, 0.06])
