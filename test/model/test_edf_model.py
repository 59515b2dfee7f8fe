"""Numerical tests of the EDF model: equivariance, locality, gradients, checkpoints.

Float64 unless stated; small clouds so the file runs in well under a minute.
Equivariance under SE(3) is checked by one helper (:func:`assert_rel_close`
on both sides of the symmetry); e3nn's ``assert_equivariant`` covers the
encoder, where only rotations (and parity) act.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch
from e3nn import o3
from e3nn.util.test import assert_equivariant

from edf_ros.config import config_from_dict, config_to_dict
from edf_ros.geometry import (
    PointCloud,
    random_rotation,
    random_transform,
    se3_exp,
    so3_exp,
    transform_inverse,
    transform_points,
    voxel_downsample,
)
from edf_ros.model import (
    CheckpointError,
    EDFConfig,
    EDFModel,
    SceneEncoding,
    WignerD,
    _encoder,
    load_checkpoint,
    load_model_config,
    rotate_irreps,
    save_checkpoint,
)
from edf_ros.model._edf import grid_offsets
from edf_ros.model._harmonics import PolynomialHarmonics
from edf_ros.model._neighbors import CellGrid

REPO = Path(__file__).resolve().parents[2]
F64 = torch.float64


def small_config(mode: str, descriptor: str = "3x0e+2x1o+2x2e+1x3o", **extra) -> EDFConfig:
    encoder = {
        "irreps_hidden": "4x0e+3x1o+2x2e+1x3o",
        "radius_cm": 2.0,
        "num_layers": 2,
        "num_basis": 6,
        "radial_hidden": 8,
        "num_neighbors": 8.0,
    }
    field = {"radius_cm": 1.5, "directional_channels": 2}
    data = {
        "mode": mode,
        "descriptor_irreps": descriptor,
        "scene_encoder": encoder,
        "grasp_encoder": encoder,
        "key_field": field,
        "query_field": field,
        "num_query_points": 3,
        **extra,
    }
    return config_from_dict(EDFConfig, data)


def make_model(config: EDFConfig, dtype=F64) -> EDFModel:
    """Build under ``dtype`` as default, so e3nn's constant buffers get its precision."""
    torch.manual_seed(1)
    previous = torch.get_default_dtype()
    torch.set_default_dtype(dtype)
    try:
        model = EDFModel(config)
    finally:
        torch.set_default_dtype(previous)
    with torch.no_grad():  # nonzero vacuum and channel weights, so they are exercised
        for field in [model.key_field] + ([model.query_field] if config.mode == "place" else []):
            field.vacuum.normal_()
        model.channel_logits.normal_(std=0.3)
    return model


@pytest.fixture(scope="module")
def pick_model() -> EDFModel:
    return make_model(small_config("pick"))


@pytest.fixture(scope="module")
def pick_multi_model() -> EDFModel:
    points = ((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, -0.5))
    return make_model(small_config("pick", pick_query_points_cm=points))


@pytest.fixture(scope="module")
def place_model() -> EDFModel:
    return make_model(small_config("place"))


@pytest.fixture(scope="module")
def place_fps_model() -> EDFModel:
    return make_model(small_config("place", query_selection="farthest_points", num_query_points=5))


@pytest.fixture(scope="module")
def type0_model() -> EDFModel:
    return make_model(small_config("place", descriptor="8x0e"))


def ball(n: int, radius_m: float, generator: torch.Generator, dtype=F64) -> torch.Tensor:
    direction = torch.randn(n, 3, generator=generator, dtype=dtype)
    direction = direction / direction.norm(dim=1, keepdim=True)
    return direction * radius_m * torch.rand(n, 1, generator=generator, dtype=dtype) ** (1 / 3)


def clouds(seed: int = 0, dtype=F64):
    g = torch.Generator().manual_seed(seed)
    scene = ball(80, 0.03, g, dtype), torch.rand(80, 3, generator=g, dtype=dtype)
    grasp = ball(40, 0.02, g, dtype), torch.rand(40, 3, generator=g, dtype=dtype)
    poses = random_transform(16, (-0.01,) * 3, (0.01,) * 3, g, dtype)
    delta = random_transform(1, (-0.2,) * 3, (0.2,) * 3, g, dtype)[0]
    return scene, grasp, poses, delta


def energy(model, scene, grasp, poses):
    return model.energy(
        poses, model.encode_scene_points(*scene), model.encode_grasp_points(*grasp)
    )


def assert_rel_close(actual: torch.Tensor, expected: torch.Tensor, rtol: float) -> None:
    scale = expected.abs().max().clamp_min(1e-12)
    error = (actual - expected).abs().max() / scale
    assert error <= rtol, f"relative error {error:.3e} > {rtol:.0e}"


def moved(cloud, transform):
    return transform_points(transform, cloud[0]), cloud[1]


# ---------------------------------------------------------------- building blocks


def test_wigner_is_e3nn_representation():
    rotations = random_rotation(5, torch.Generator().manual_seed(0), F64)
    wigner = WignerD(3).to(F64)
    ours, products = wigner(rotations), wigner(rotations[:1] @ rotations[1:2])
    for l in range(4):  # noqa: E741
        reference = o3.Irrep(l, (-1) ** l).D_from_matrix(rotations)
        assert torch.allclose(ours[l], reference, atol=1e-6)  # e3nn's own accuracy is ~1e-7
        assert torch.allclose(products[l][0], ours[l][0] @ ours[l][1], atol=1e-12)
        eye = torch.eye(2 * l + 1, dtype=F64)
        assert torch.allclose(ours[l][2] @ ours[l][2].T, eye, atol=1e-12)


def test_wigner_polynomial_is_the_directions_formula_on_any_matrix():
    """One polynomial in R's entries, fitted once: the same function as Y_l(R V) Y_l(V)^+
    on every matrix (so also the same gradient off the rotations), packed as the kernel
    reads it."""
    from edf_ros.model._wigner import _by_directions

    matrices = torch.randn(50, 3, 3, generator=torch.Generator().manual_seed(3), dtype=F64)
    wigner = WignerD(3)
    packed = wigner.packed(matrices)
    assert packed.shape == (50, wigner.packed_size) == (50, 9 + 25 + 49)
    assert torch.equal(packed[:, :9], matrices.flatten(1))
    assert torch.allclose(packed[:, 9:], _by_directions(3, matrices), atol=1e-10)
    blocks = wigner.unpack(packed)
    assert [b.shape[1:] for b in blocks] == [(1, 1), (3, 3), (5, 5), (7, 7)]
    assert WignerD(0).packed(matrices).shape == (50, 0)
    assert torch.equal(WignerD(1).packed(matrices), matrices.flatten(1))


def test_polynomial_harmonics_equal_e3nn():
    harmonics = PolynomialHarmonics(1, 3)
    x = torch.randn(100, 3, dtype=F64) * 2
    expected = o3.spherical_harmonics(harmonics.irreps, x, False, normalization="component")
    assert torch.allclose(harmonics(x), expected, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_monomial_rows_are_the_monomials_bit_for_bit(dtype):
    harmonics = PolynomialHarmonics(1, 3)
    x = torch.randn(1000, 3, dtype=dtype) * 2
    rows = harmonics.monomial_rows(x.t().contiguous())
    assert rows.shape == (19, 1000)
    assert torch.equal(rows.t(), harmonics.monomials(x))


def test_cell_grid_pairs_are_exactly_the_radius_neighbours():
    g = torch.Generator().manual_seed(0)
    points = torch.rand(300, 3, generator=g, dtype=F64) * 10
    queries = torch.rand(500, 3, generator=g, dtype=F64) * 14 - 2
    grid = CellGrid(points, 1.3)
    query_idx, point_idx = grid.pairs(queries)
    expected = (torch.cdist(queries, points) < 1.3).nonzero()
    found = torch.stack((query_idx, point_idx), 1)
    assert found.tolist() == expected.tolist()


def test_encoder_is_rotation_equivariant(place_model):
    encoder = place_model.scene_encoder
    g = torch.Generator().manual_seed(2)
    points = ball(40, 3.0, g)
    features = torch.rand(40, 4, generator=g, dtype=F64)
    assert_equivariant(
        encoder,
        args_in=[points, features],
        irreps_in=["1o", "4x0e"],
        irreps_out=[encoder.irreps_out],
        tolerance=1e-5,  # e3nn's D_from_matrix (Euler angles) is itself only ~1e-7 accurate
    )


def test_encoder_edge_blocks_give_the_one_call_result(place_model, monkeypatch):
    encoder = place_model.scene_encoder
    g = torch.Generator().manual_seed(3)
    points = ball(60, 3.0, g).requires_grad_(True)
    features = torch.rand(60, 4, generator=g, dtype=F64)
    monkeypatch.setattr(_encoder, "EDGE_BLOCK", 10**9)
    whole = encoder(points, features)
    (grad_whole,) = torch.autograd.grad(whole.square().sum(), points)
    monkeypatch.setattr(_encoder, "EDGE_BLOCK", 7)  # many blocks, the last one partial
    blocked = encoder(points, features)
    (grad_blocked,) = torch.autograd.grad(blocked.square().sum(), points)
    assert torch.allclose(blocked, whole, rtol=1e-12, atol=1e-14)
    assert torch.allclose(grad_blocked, grad_whole, rtol=1e-12, atol=1e-14)


# ---------------------------------------------------------------- equivariance


@pytest.mark.parametrize(
    "name", ["pick_model", "pick_multi_model", "place_model", "place_fps_model", "type0_model"]
)
def test_left_equivariance(name, request):
    model = request.getfixturevalue(name)
    scene, grasp, poses, delta = clouds()
    reference = energy(model, scene, grasp, poses)
    assert reference.std() > 1e-3 * reference.abs().mean()  # poses see different fields
    moved_energy = energy(model, moved(scene, delta), grasp, delta @ poses)
    assert_rel_close(moved_energy, reference, 1e-6)


@pytest.mark.parametrize("name", ["place_model", "place_fps_model", "type0_model"])
def test_right_equivariance(name, request):
    model = request.getfixturevalue(name)
    scene, grasp, poses, delta = clouds(seed=1)
    reference = energy(model, scene, grasp, poses)
    moved_energy = energy(model, scene, moved(grasp, delta), poses @ transform_inverse(delta))
    assert_rel_close(moved_energy, reference, 1e-6)


@pytest.mark.parametrize("name", ["pick_multi_model", "place_fps_model"])
def test_aligned_poses_move_with_the_scene(name, request):
    model = request.getfixturevalue(name)
    scene, grasp, _, delta = clouds(seed=2)
    anchors = scene[0][:12]

    def aligned(scene_cloud, points):
        encoded = model.encode_scene_points(*scene_cloud)
        return model.aligned_poses(encoded, model.encode_grasp_points(*grasp), points)

    reference = aligned(scene, anchors)
    moved_poses = aligned(moved(scene, delta), transform_points(delta, anchors))
    assert_rel_close(moved_poses, delta @ reference, 1e-6)
    assert_rel_close(reference[:, :3, :3].det(), torch.ones(12, dtype=F64), 1e-9)


@pytest.mark.parametrize("name", ["pick_multi_model", "place_fps_model"])
def test_matched_poses_move_with_the_scene(name, request):
    model = request.getfixturevalue(name)
    scene, grasp, _, delta = clouds(seed=4)
    grasp_encoding = model.encode_grasp_points(*grasp)

    def matched(scene_cloud):
        return model.matched_poses(model.encode_scene_points(*scene_cloud), grasp_encoding, 10)

    reference = matched(scene)
    assert reference.shape == (10, 4, 4)
    assert_rel_close(matched(moved(scene, delta)), delta @ reference, 1e-6)


def test_matched_pairs_are_the_lowest_bounds_and_move_with_the_scene(place_fps_model):
    """``matched_pairs`` returns the (observed point, heavy query point) pairs of lowest
    rotation-invariant mismatch bound: the scene points move with the scene, the query
    points (gripper frame) stay."""
    model = place_fps_model
    scene, grasp, _, delta = clouds(seed=5)
    grasp_encoding = model.encode_grasp_points(*grasp)
    encoded = model.encode_scene_points(*scene)
    points_m, body_m = model.matched_pairs(encoded, grasp_encoding, 7)
    assert points_m.shape == body_m.shape == (7, 3)
    heaviest = grasp_encoding.heaviest_indices(model.config.aligned_queries)
    phi = model.key_field(encoded.key, encoded.key.points_cm)
    bound = model.alignment_mismatch_bound(phi, grasp_encoding.descriptors[heaviest])
    point_of = {tuple(p.tolist()): i for i, p in enumerate(encoded.points_m)}
    query_of = {tuple(q.tolist()): i for i, q in enumerate(grasp_encoding.query_points_m)}
    column = {int(q): c for c, q in enumerate(heaviest)}
    chosen = torch.stack(
        [
            bound[point_of[tuple(p.tolist())], column[query_of[tuple(q.tolist())]]]
            for p, q in zip(points_m, body_m, strict=True)
        ]
    )
    assert chosen.max() <= torch.topk(bound.reshape(-1), 7, largest=False).values.max() + 1e-12
    moved_points, moved_body = model.matched_pairs(
        model.encode_scene_points(*moved(scene, delta)), grasp_encoding, 7
    )
    assert_rel_close(moved_points, transform_points(delta, points_m), 1e-6)
    assert_rel_close(moved_body, body_m, 1e-12)


def test_matched_shortlist_bound_never_exceeds_a_pairs_aligned_mismatch(place_fps_model):
    """The invariant bound that shortlists pairs for the SVD is a lower bound of every
    pair's mismatch after alignment, so it never ranks a pair out for looking worse than
    its alignment can make it."""
    model = place_fps_model
    scene, grasp, _, _ = clouds(seed=8)
    encoded, grasp_encoding = model.encode_scene_points(*scene), model.encode_grasp_points(*grasp)
    points = encoded.key.points_cm
    phi = model.key_field(encoded.key, points)
    bound = model.alignment_mismatch_bound(phi, grasp_encoding.descriptors)  # (N, Q)
    num_points, num_queries = bound.shape
    point_index = torch.arange(num_points).repeat_interleave(num_queries)
    query_index = torch.arange(num_queries).repeat(num_points)
    _, mismatch = model._aligned(
        phi[point_index], points[point_index], grasp_encoding, query_index
    )
    exact = mismatch.reshape(num_points, num_queries)
    assert torch.all(bound <= exact + 1e-9)
    assert (exact - bound).max() > 1e-6  # the bound is not the mismatch itself


def test_matched_poses_are_the_best_matching_pairs(pick_multi_model):
    """The returned poses are the best-scoring of all (point, query) alignments: the best
    one matches its query point's descriptors at its anchor better than the alignment at
    any other observed point."""
    model = pick_multi_model
    scene, _, _, _ = clouds(seed=3)
    encoded, grasp = model.encode_scene_points(*scene), model.encode_grasp_points(None)
    k = int(grasp.weights.argmax())
    best = model.matched_poses(encoded, grasp, 1)[0]
    everywhere = model.aligned_poses(encoded, grasp, encoded.points_m)  # query k at each point
    lam = model.channel_weights()

    def mismatch(pose):
        anchor = transform_points(pose, grasp.query_points_m[k : k + 1])
        key = model.key_descriptors(encoded, anchor)[0]
        wigner = model.wigner(pose[None, :3, :3])
        query = rotate_irreps(model.irreps_descriptor, wigner, grasp.descriptors[k : k + 1])
        query = query.reshape(-1)
        low = slice(0, model.irreps_descriptor[:2].dim)  # the 0e and 1o blocks
        return ((key[low] - query[low]).square() * lam[low]).sum()

    scores = torch.stack([mismatch(pose) for pose in everywhere])
    assert mismatch(best) <= scores.min() + 1e-9
    assert scores.max() > scores.min() + 1e-6  # not trivially flat


def test_aligned_rotation_is_the_best_type1_fit(pick_multi_model):
    """The Kabsch rotation: no nearby rotation maps the query's type-1 descriptors closer
    to the key field's at the anchor (weighted by the channel weights)."""
    model = pick_multi_model
    scene, _, _, _ = clouds(seed=3)
    encoded, grasp = model.encode_scene_points(*scene), model.encode_grasp_points(None)
    anchor = scene[0][:1]
    pose = model.aligned_poses(encoded, grasp, anchor)[0]
    k = int(grasp.weights.argmax())
    key = model.key_descriptors(encoded, anchor)[0]
    lam = model.channel_weights()
    start = model.irreps_descriptor[:1].dim  # the 0e block, then 2x1o
    block = slice(start, start + 6)

    def misfit(rotation):
        key_vectors = key[block].reshape(2, 3)
        query_vectors = grasp.descriptors[k, block].reshape(2, 3)
        weights = lam[block].reshape(2, 3)[:, 0]
        return (weights * (key_vectors - query_vectors @ rotation.T).square().sum(1)).sum()

    best = misfit(pose[:3, :3])
    flipped = so3_exp(torch.tensor([3.0, 0.0, 0.0], dtype=F64)) @ pose[:3, :3]
    assert misfit(flipped) > best + 1e-3 * best.abs()  # the fit is not trivially flat
    generator = torch.Generator().manual_seed(0)
    for _ in range(20):
        turn = so3_exp(0.2 * torch.randn(3, generator=generator, dtype=F64))
        assert misfit(turn @ pose[:3, :3]) >= best - 1e-12


def test_type0_model_has_no_aligned_poses(type0_model):
    scene, grasp, _, _ = clouds()
    encoded = type0_model.encode_scene_points(*scene)
    assert (
        type0_model.aligned_poses(encoded, type0_model.encode_grasp_points(*grasp), scene[0])
        is None
    )


def test_left_equivariance_float32():
    model = make_model(small_config("place"), torch.float32)
    scene, grasp, poses, delta = clouds(dtype=torch.float32)
    reference = energy(model, scene, grasp, poses)
    assert_rel_close(energy(model, moved(scene, delta), grasp, delta @ poses), reference, 1e-3)


def test_key_field_equivariance_per_type(place_model):
    model = place_model
    scene, _, _, delta = clouds(seed=3)
    positions = ball(50, 0.03, torch.Generator().manual_seed(4))
    phi = model.key_descriptors(model.encode_scene_points(*scene), positions)
    phi_moved = model.key_descriptors(
        model.encode_scene_points(*moved(scene, delta)), transform_points(delta, positions)
    )
    irreps = model.irreps_descriptor
    rotated = rotate_irreps(irreps, model.wigner(delta[None, :3, :3]), phi)[0]
    for (_, ir), sl in zip(irreps, irreps.slices(), strict=True):
        assert phi[:, sl].abs().max() > 1e-3, f"type {ir} is identically zero"
        assert_rel_close(phi_moved[:, sl], rotated[:, sl], 1e-6)


def test_key_field_is_its_documented_formula(place_model):
    """phi(x) = (sum_j a_j h_j(x) + kappa v) / (sum_j a_j + kappa), pair by pair with
    e3nn's harmonics: the fast path (monomials summed per position, one matrix) is the
    same function."""
    model = place_model
    field = model.key_field
    scene, *_ = clouds(seed=5)
    encoded = model.encode_scene_points(*scene).key
    positions_cm = ball(30, 0.03, torch.Generator().manual_seed(6)) * 100
    irreps, radius = field.irreps_out, field.radius_cm
    channels = field.directional_channels
    kappa = torch.exp(field.log_kappa)
    weight_of_point, directional = encoded.scalars[:, 0], encoded.scalars[:, 1:]
    expected = []
    for x in positions_cm:
        numerator, total = kappa * field.vacuum_vector(F64), kappa.clone()
        for j, p in enumerate(encoded.points_cm):
            offset = (x - p) / radius
            if offset.norm() >= 1:
                continue
            a = (1 - offset.square().sum()) ** 3 * weight_of_point[j]
            sh = o3.spherical_harmonics(
                o3.Irreps.spherical_harmonics(3), offset, False, normalization="component"
            )
            parts, mix = [], iter(field.mix)
            for mul, ir in irreps:
                if ir.l == 0:
                    parts.append(torch.zeros(mul, dtype=F64))
                    continue
                y = sh[ir.l * ir.l : (ir.l + 1) ** 2]  # (2l+1,)
                mixed = next(mix) @ directional[j][:, None] * y[None, :] / channels**0.5
                parts.append(mixed.reshape(-1))
            numerator = numerator + a * (encoded.descriptors[j] + torch.cat(parts))
            total = total + a
        expected.append(numerator / total)
    expected = torch.stack(expected)
    assert channels > 0 and (expected - field.vacuum_vector(F64)).abs().max() > 1e-3
    actual = field(encoded, positions_cm)
    assert torch.allclose(actual, expected, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_key_field_without_autograd_is_the_same_bit_for_bit(dtype, monkeypatch):
    """The torch path's no-grad branch (index_select gathers, monomials over rows)
    changes speed only. (The compiled kernel is compared in test_field_kernel.py.)"""
    monkeypatch.setenv("EDF_FIELD_KERNEL", "torch")
    model = make_model(small_config("place"), dtype)
    scene, *_ = clouds(seed=5, dtype=dtype)
    encoded = model.encode_scene_points(*scene).key
    positions_cm = ball(2000, 0.04, torch.Generator().manual_seed(7), dtype) * 100
    with_grad = model.key_field(encoded, positions_cm.clone().requires_grad_(True))
    with torch.no_grad():
        without = model.key_field(encoded.detached(), positions_cm)
    assert (without - model.key_field.vacuum_vector(dtype)).abs().max() > 1e-3
    assert torch.equal(with_grad.detach(), without)


def test_key_field_is_vacuum_far_away(place_model):
    model = place_model
    scene, *_ = clouds()
    far = torch.tensor([[0.5, 0.0, 0.0], [0.0, -0.2, 0.3]], dtype=F64)
    phi = model.key_descriptors(model.encode_scene_points(*scene), far)
    vacuum = model.key_field.vacuum_vector(F64)
    assert vacuum.abs().max() > 0
    assert torch.equal(phi, vacuum.expand_as(phi))


# ---------------------------------------------------------------- locality and gradients


@pytest.mark.parametrize("name", ["pick_model", "place_model"])
def test_locality(name, request):
    model = request.getfixturevalue(name)
    g = torch.Generator().manual_seed(5)
    near = ball(60, 0.03, g)
    far = ball(30, 0.03, g) + torch.tensor([0.3, 0.0, 0.0], dtype=F64)
    xyz = torch.cat((near, far))
    rgb = torch.rand(len(xyz), 3, generator=g, dtype=F64)
    grasp = ball(40, 0.02, g), torch.rand(40, 3, generator=g, dtype=F64)
    poses = random_transform(8, (-0.005,) * 3, (0.005,) * 3, g, F64)
    grasp_reach = model.encode_grasp_points(*grasp).query_points_m.detach().norm(dim=1).max()
    gap = 0.3 - 0.03 - 0.03 - 0.005 * 3**0.5 - float(grasp_reach)
    assert gap > model.receptive_radius_m  # the far cluster is out of reach
    reference = energy(model, (xyz, rgb), grasp, poses)
    shifted = xyz.clone()
    shifted[60:] += torch.tensor([0.0, 0.05, 0.02], dtype=F64)
    rgb_far = rgb.clone()
    rgb_far[60:] = 1 - rgb_far[60:]
    assert torch.equal(energy(model, (shifted, rgb_far), grasp, poses), reference)
    # a nearby point moved by 5 mm changes the energy
    nudged = xyz.clone()
    closest = (near - poses[0, :3, 3]).norm(dim=1).argmin()
    nudged[closest] += torch.tensor([0.005, 0.0, 0.0], dtype=F64)
    assert (energy(model, (nudged, rgb), grasp, poses) - reference).abs().max() > 1e-6


@pytest.mark.parametrize("name", ["pick_model", "place_model"])
def test_pose_gradient_matches_finite_differences(name, request):
    model = request.getfixturevalue(name)
    scene, grasp, poses, _ = clouds(seed=6)
    scene_enc = model.encode_scene_points(*scene)
    grasp_enc = model.encode_grasp_points(*grasp)
    grasp_enc = type(grasp_enc)(
        grasp_enc.query_points_cm.detach(),
        grasp_enc.descriptors.detach(),
        grasp_enc.weights.detach(),
    )
    twist = torch.zeros(len(poses), 6, dtype=F64, requires_grad=True)
    e = model.energy(se3_exp(twist) @ poses, scene_enc, grasp_enc)
    (grad,) = torch.autograd.grad(e.sum(), twist)
    assert torch.isfinite(grad).all() and grad.abs().max() > 0
    direction = torch.randn(len(poses), 6, generator=torch.Generator().manual_seed(7), dtype=F64)
    step = 1e-6
    with torch.no_grad():
        plus = model.energy(se3_exp(step * direction) @ poses, scene_enc, grasp_enc)
        minus = model.energy(se3_exp(-step * direction) @ poses, scene_enc, grasp_enc)
    numeric = (plus - minus) / (2 * step)
    assert_rel_close((grad * direction).sum(1), numeric, 1e-5)


def test_parameter_gradients_reach_encoders(place_model):
    scene, grasp, poses, _ = clouds(seed=8)
    place_model.zero_grad()
    energy(place_model, scene, grasp, poses).sum().backward()
    for part in (place_model.scene_encoder, place_model.grasp_encoder, place_model.key_field):
        grads = [p.grad for p in part.parameters() if p.grad is not None]
        assert grads and all(torch.isfinite(g).all() for g in grads)
        assert max(g.abs().max() for g in grads) > 0
    place_model.zero_grad()


def test_type0_ablation_has_the_same_interface(type0_model, place_model):
    scene, grasp, poses, _ = clouds()
    e0, e = energy(type0_model, scene, grasp, poses), energy(place_model, scene, grasp, poses)
    assert e0.shape == e.shape == (len(poses),)
    assert type0_model.irreps_descriptor.lmax == 0
    assert len(type0_model.key_field.mix) == 0


# ---------------------------------------------------------------- configs and checkpoints


def test_yaml_configs_load_and_build():
    for path, section in [
        ("model.yaml", "pick"),
        ("model.yaml", "place"),
        ("model.yaml", "place_colour"),
        ("model.yaml", "pick_type0"),
        ("model.yaml", "place_type0"),
        ("model.yaml", "place_colour_type0"),
        ("model.yaml", "place_peg"),
        ("model.yaml", "place_peg_type0"),
    ]:
        config = load_model_config(REPO / "config" / path, section)
        assert config.mode == section.split("_")[0]
    assert load_model_config(REPO / "config/model.yaml", "place_type0").irreps_descriptor.lmax == 0
    assert load_model_config(REPO / "config/model.yaml", "place_colour").use_colour
    # the peg section differs from place only in its key field's radius; its ablation
    # only in the descriptor types
    place, peg, peg_type0 = (
        load_model_config(REPO / "config/model.yaml", section)
        for section in ("place", "place_peg", "place_peg_type0")
    )
    assert peg.key_field.radius_cm < place.key_field.radius_cm
    assert dataclasses.replace(peg, key_field=place.key_field) == place
    assert dataclasses.replace(peg_type0, descriptor_irreps=peg.descriptor_irreps) == peg


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="mode"):
        EDFConfig(mode="stack")
    with pytest.raises(ValueError, match="descriptor_irreps"):
        EDFConfig(descriptor_irreps="ten vectors")


def test_checkpoint_round_trip(tmp_path, place_model):
    path = tmp_path / "model.pt"
    digest = save_checkpoint(place_model, path)
    loaded = load_checkpoint(path, expected_config=place_model.config)
    assert len(digest) == 64 and loaded.dtype == F64
    scene, grasp, poses, _ = clouds()
    assert_rel_close(
        energy(loaded, scene, grasp, poses), energy(place_model, scene, grasp, poses), 1e-12
    )
    assert all(
        torch.equal(a, b)
        for a, b in zip(
            loaded.state_dict().values(), place_model.state_dict().values(), strict=True
        )
    )
    payload = torch.load(path, weights_only=True)
    assert payload["format_version"] == 1 and payload["content_hash"] == digest


def test_checkpoint_refuses_mismatched_config(tmp_path, place_model):
    path = tmp_path / "model.pt"
    save_checkpoint(place_model, path)
    other = config_to_dict(place_model.config)
    other["key_field"]["radius_cm"] = 3.0
    with pytest.raises(CheckpointError, match=r"key_field\.radius_cm: expected 3\.0"):
        load_checkpoint(path, expected_config=config_from_dict(EDFConfig, other))


def test_checkpoint_refuses_corrupt_files(tmp_path, pick_model):
    path = tmp_path / "model.pt"
    save_checkpoint(pick_model, path)
    payload = torch.load(path, weights_only=True)
    payload["state_dict"]["pick_descriptor"] += 1.0
    torch.save(payload, tmp_path / "edited.pt")
    with pytest.raises(CheckpointError, match="hash"):
        load_checkpoint(tmp_path / "edited.pt")
    (tmp_path / "truncated.pt").write_bytes(path.read_bytes()[:1000])
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "truncated.pt")
    for name, content in (("tiny.pt", b"junk"), ("empty.pt", b""), ("text.pt", b"not a model")):
        (tmp_path / name).write_bytes(content)
        with pytest.raises(CheckpointError, match="not a readable checkpoint"):
            load_checkpoint(tmp_path / name)
    payload["format_version"] = 99
    torch.save(payload, tmp_path / "future.pt")
    with pytest.raises(CheckpointError, match="format version 99"):
        load_checkpoint(tmp_path / "future.pt")


# ---------------------------------------------------------------- grasp grids


def test_grid_offsets_are_distinct_fractions_of_a_voxel_the_first_zero():
    offsets = grid_offsets(8)
    assert offsets.shape == (8, 3)
    assert np.all(offsets[0] == 0) and np.all(offsets[1:] > 0) and np.all(offsets < 1)
    assert len(np.unique(offsets.round(6), axis=0)) == 8
    np.testing.assert_array_equal(grid_offsets(3), offsets[:3])  # a prefix: stable


def test_pooled_grids_energy_is_the_mean_of_the_grids_energies():
    config = small_config(
        "place", query_selection="farthest_points", num_query_points=4, grasp_voxel_size_m=0.006
    )
    pooled_model = make_model(dataclasses.replace(config, grasp_grids=3))
    scene, grasp, poses, _ = clouds(seed=5)
    cloud = PointCloud(grasp[0].numpy(), grasp[1].numpy())
    scene_encoding = pooled_model.encode_scene_points(*scene)
    pooled = pooled_model.encode_grasp(cloud)
    assert len(pooled.weights) == 12 and pooled.first_grid_size == 4
    assert torch.isclose(pooled.weights.sum(), torch.tensor(1.0, dtype=F64))
    per_grid = []
    for offset in grid_offsets(3) * 0.006:
        xyz, rgb = voxel_downsample(cloud.xyz + offset, cloud.rgb, 0.006)
        one = pooled_model.encode_grasp_points(xyz - offset, rgb)
        per_grid.append(pooled_model.energy(poses, scene_encoding, one))
    expected = torch.stack(per_grid).mean(0)
    assert_rel_close(pooled_model.energy(poses, scene_encoding, pooled), expected, 1e-10)
    first = pooled_model.energy(poses, scene_encoding, pooled.first_grid())
    assert_rel_close(first, per_grid[0], 1e-10)
    # the grids differ, so pooling is not a no-op
    assert (per_grid[0] - per_grid[1]).abs().max() > 1e-6


def test_scene_grids_pool_every_grid_and_one_grid_is_plain_downsampling():
    config = small_config("place", scene_voxel_size_m=0.006)
    model = make_model(config)
    pooled_model = make_model(dataclasses.replace(config, scene_grids=3))
    scene, grasp, poses, _ = clouds(seed=6)
    cloud = PointCloud(scene[0].numpy(), scene[1].numpy())
    grasp_encoding = model.encode_grasp_points(*grasp)
    single = model.encode_scene(cloud)
    xyz, rgb = voxel_downsample(cloud.xyz, cloud.rgb, 0.006)
    plain = model.encode_scene_points(xyz, rgb)
    assert_rel_close(
        model.energy(poses, single, grasp_encoding), model.energy(poses, plain, grasp_encoding), 0
    )
    # pooling copies of one grid changes nothing: the weights are divided by the count
    points_cm, features = model._encode(model.scene_encoder, model.key_field, xyz, rgb)
    copies = SceneEncoding(
        key=model.key_field.split(torch.cat([points_cm] * 3), torch.cat([features] * 3), stacked=3)
    )
    assert_rel_close(
        model.energy(poses, copies, grasp_encoding),
        model.energy(poses, plain, grasp_encoding),
        1e-10,
    )
    pooled = pooled_model.encode_scene(cloud)
    grids = [
        pooled_model.encode_scene_points(*voxel_downsample(cloud.xyz + o, cloud.rgb, 0.006)).key
        for o in grid_offsets(3) * 0.006
    ]
    assert pooled.num_points == sum(g.points_cm.shape[0] for g in grids)
    grasp_encoding = pooled_model.encode_grasp_points(*grasp)
    first = pooled_model.energy(poses, SceneEncoding(key=grids[0]), grasp_encoding)
    blended = pooled_model.energy(poses, pooled, grasp_encoding)
    assert torch.isfinite(blended).all()
    assert (blended - first).abs().max() > 1e-6  # the grids differ: pooling is not a no-op


def test_config_rejects_zero_grasp_grids():
    with pytest.raises(ValueError, match="grasp_grids"):
        EDFConfig(mode="place", grasp_grids=0)
    with pytest.raises(ValueError, match="scene_grids"):
        EDFConfig(mode="place", scene_grids=0)


def test_heaviest_query_points_keep_the_largest_weights_renormalised():
    from edf_ros.model import GraspEncoding

    weights = torch.tensor([0.1, 0.4, 0.2, 0.3], dtype=F64)
    encoding = GraspEncoding(
        torch.arange(12, dtype=F64).reshape(4, 3), torch.eye(4, dtype=F64), weights
    )
    two = encoding.heaviest(2)
    np.testing.assert_allclose(two.weights.numpy(), [0.4 / 0.7, 0.3 / 0.7])
    np.testing.assert_array_equal(two.query_points_cm.numpy(), [[3, 4, 5], [9, 10, 11]])
    np.testing.assert_array_equal(two.descriptors.numpy(), torch.eye(4)[[1, 3]].numpy())
    assert encoding.heaviest(0) is encoding and encoding.heaviest(4) is encoding
