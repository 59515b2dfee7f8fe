import math

import numpy as np
import pytest
import torch
from scipy import stats

from edf_ros.geometry import (
    geodesic_angle,
    matrix_to_quaternion,
    perturb_rotation,
    quaternion_apply,
    quaternion_conjugate,
    quaternion_multiply,
    quaternion_to_matrix,
    random_quaternion,
    random_rotation,
    random_transform,
    se3_exp,
    se3_log,
    so3_exp,
    so3_log,
    transform_from_pose7,
    transform_inverse,
    transform_points,
    transform_to_pose7,
)

TOLERANCE = {torch.float64: 1e-10, torch.float32: 5e-5}
DTYPES = [torch.float64, torch.float32]


@pytest.fixture
def generator():
    return torch.Generator().manual_seed(1234)


@pytest.mark.parametrize("dtype", DTYPES)
def test_exp_log_round_trip(dtype, generator):
    rotations = random_rotation(500, generator, dtype)
    assert torch.allclose(so3_exp(so3_log(rotations)), rotations, atol=TOLERANCE[dtype])
    omega = torch.randn(500, 3, generator=generator, dtype=dtype)
    omega = omega / omega.norm(dim=-1, keepdim=True) * torch.rand(500, 1, dtype=dtype) * 3.1
    assert torch.allclose(so3_log(so3_exp(omega)), omega, atol=10 * TOLERANCE[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
def test_exp_log_near_identity_and_near_pi(dtype):
    tiny = torch.tensor([[1e-9, 0, 0], [0, 3e-6, 0], [0, 0, 0]], dtype=dtype)
    assert torch.allclose(so3_log(so3_exp(tiny)), tiny, atol=TOLERANCE[dtype])
    axis = torch.tensor([[0.6, 0.0, 0.8]], dtype=dtype)
    near_pi = axis * (math.pi - 1e-7)
    assert torch.allclose(so3_exp(so3_log(so3_exp(near_pi))), so3_exp(near_pi), atol=1e-5)


@pytest.mark.parametrize("dtype", DTYPES)
def test_rotations_are_orthonormal(dtype, generator):
    rotations = random_rotation(200, generator, dtype)
    eye = torch.eye(3, dtype=dtype).expand(200, 3, 3)
    assert torch.allclose(rotations.transpose(-1, -2) @ rotations, eye, atol=TOLERANCE[dtype])
    assert torch.allclose(torch.linalg.det(rotations), torch.ones(200, dtype=dtype), atol=1e-4)


@pytest.mark.parametrize("dtype", DTYPES)
def test_quaternion_sign_and_matrix_round_trip(dtype, generator):
    q = random_quaternion(300, generator, dtype)
    rotations = quaternion_to_matrix(q)
    assert torch.allclose(quaternion_to_matrix(-q), rotations, atol=TOLERANCE[dtype])
    back = matrix_to_quaternion(rotations)
    assert torch.allclose(back, q, atol=10 * TOLERANCE[dtype])  # both standardized, w >= 0
    assert (back[:, 3] >= 0).all()


def test_quaternion_order_is_xyzw():
    # 90 degrees about z: (x, y, z, w) = (0, 0, sin 45, cos 45)
    q = torch.tensor([0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)], dtype=torch.float64)
    expected = torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 1]], dtype=torch.float64)
    assert torch.allclose(quaternion_to_matrix(q), expected, atol=1e-12)


@pytest.mark.parametrize("dtype", DTYPES)
def test_composition_matches_matrices(dtype, generator):
    a, b = random_quaternion(100, generator, dtype), random_quaternion(100, generator, dtype)
    product = quaternion_to_matrix(quaternion_multiply(a, b))
    matrices = quaternion_to_matrix(a) @ quaternion_to_matrix(b)
    assert torch.allclose(product, matrices, atol=TOLERANCE[dtype])
    identity = quaternion_to_matrix(quaternion_multiply(a, quaternion_conjugate(a)))
    assert torch.allclose(identity, torch.eye(3, dtype=dtype).expand(100, 3, 3), atol=1e-5)
    v = torch.randn(100, 3, generator=generator, dtype=dtype)
    rotated = (quaternion_to_matrix(a) @ v[..., None])[..., 0]
    assert torch.allclose(quaternion_apply(a, v), rotated, atol=TOLERANCE[dtype])


@pytest.mark.parametrize("dtype", DTYPES)
def test_se3_inverse_exp_log_and_pose7(dtype, generator):
    transforms = random_transform(200, (-1, -1, -1), (1, 1, 1), generator, dtype)
    eye = torch.eye(4, dtype=dtype).expand(200, 4, 4)
    assert torch.allclose(transforms @ transform_inverse(transforms), eye, atol=TOLERANCE[dtype])
    assert torch.allclose(se3_exp(se3_log(transforms)), transforms, atol=10 * TOLERANCE[dtype])
    assert torch.allclose(
        transform_from_pose7(transform_to_pose7(transforms)), transforms, atol=TOLERANCE[dtype]
    )
    points = torch.randn(200, 7, 3, generator=generator, dtype=dtype)
    homogeneous = torch.cat((points, torch.ones(200, 7, 1, dtype=dtype)), dim=-1)
    expected = (homogeneous @ transforms.transpose(-1, -2))[..., :3]
    assert torch.allclose(transform_points(transforms, points), expected, atol=TOLERANCE[dtype])


def test_se3_exp_of_pure_translation_and_small_twists():
    xi = torch.tensor([[0.1, -0.2, 0.3, 0, 0, 0], [0.1, 0, 0, 1e-8, 0, 0]], dtype=torch.float64)
    transforms = se3_exp(xi)
    assert torch.allclose(transforms[0, :3, 3], xi[0, :3])
    assert torch.allclose(se3_log(transforms), xi, atol=1e-12)


def test_geodesic_angle_and_perturbation(generator):
    rotations = random_rotation(100, generator, torch.float64)
    angle = torch.rand(100, 1, generator=generator, dtype=torch.float64) * 3.0
    axis = torch.nn.functional.normalize(
        torch.randn(100, 3, generator=generator, dtype=torch.float64), dim=-1
    )
    rotated = rotations @ so3_exp(axis * angle)
    assert torch.allclose(geodesic_angle(rotations, rotated), angle[:, 0], atol=1e-9)
    perturbed = perturb_rotation(rotations, 0.05, generator)
    assert geodesic_angle(rotations, perturbed).max() < 0.5


def test_random_rotations_are_haar_uniform(generator):
    """The rotation angle of a Haar-uniform rotation has CDF (t - sin t) / pi."""
    rotations = random_rotation(20000, generator, torch.float64)
    angles = so3_log(rotations).norm(dim=-1).numpy()
    result = stats.kstest(angles, lambda t: (t - np.sin(t)) / math.pi)
    assert result.pvalue > 1e-3
    # The mean of Haar-uniform rotation matrices is zero, and axes are isotropic.
    assert rotations.mean(dim=0).abs().max() < 0.03
    first_columns = rotations[:, :, 0]
    assert first_columns.mean(dim=0).abs().max() < 0.03


def test_non_uniform_rotations_fail_the_uniformity_check(generator):
    """The statistical test above can fail: concentrated rotations are rejected."""
    rotations = perturb_rotation(
        torch.eye(3, dtype=torch.float64).expand(5000, 3, 3), 1.0, generator
    )
    angles = so3_log(rotations).norm(dim=-1).numpy()
    result = stats.kstest(angles, lambda t: (t - np.sin(t)) / math.pi)
    assert result.pvalue < 1e-6
