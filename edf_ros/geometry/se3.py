"""Rotations and rigid transforms in torch, batched over leading dimensions.

Conventions (used everywhere in edf_ros):

- Quaternions are ``(..., 4)`` tensors in **(x, y, z, w)** order, the order of
  ROS ``geometry_msgs/Quaternion`` and of scipy. They are unit norm; ``q`` and
  ``-q`` denote the same rotation.
- Rotation matrices are ``(..., 3, 3)``; rigid transforms are homogeneous
  ``(..., 4, 4)`` matrices ``T = [[R, t], [0, 1]]`` that map points from the
  child frame to the parent frame: ``x_parent = R @ x_child + t``.
- Tangent vectors: ``omega (..., 3)`` is a rotation vector (axis times angle,
  radians); an se(3) twist ``xi (..., 6)`` is ``(rho, omega)`` with the
  translational part first.

Every function works in float32 and float64 and keeps the input's dtype and
device. Random functions take an explicit ``torch.Generator``.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = [
    "geodesic_angle",
    "hat",
    "matrix_to_quaternion",
    "perturb_rotation",
    "perturb_transform",
    "quaternion_apply",
    "quaternion_conjugate",
    "quaternion_multiply",
    "quaternion_to_matrix",
    "random_quaternion",
    "random_rotation",
    "random_transform",
    "se3_exp",
    "se3_log",
    "so3_exp",
    "so3_log",
    "standardize_quaternion",
    "transform_compose",
    "transform_from_rt",
    "transform_inverse",
    "transform_points",
    "transform_to_rt",
    "transform_from_pose7",
    "transform_to_pose7",
]

# Below this angle (radians) the closed-form exp/log use Taylor expansions.
_SMALL_ANGLE = 1e-4


def _eps(dtype: torch.dtype) -> float:
    return torch.finfo(dtype).eps


# --------------------------------------------------------------------------- quaternions


def standardize_quaternion(q: Tensor) -> Tensor:
    """Normalize ``q (..., 4)`` and pick the sign with ``w >= 0``."""
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., 3:4] < 0, -q, q)


def quaternion_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product ``a * b`` of (x, y, z, w) quaternions: rotate by b, then a."""
    ax, ay, az, aw = a.unbind(-1)
    bx, by, bz, bw = b.unbind(-1)
    return torch.stack(
        (
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ),
        dim=-1,
    )


def quaternion_conjugate(q: Tensor) -> Tensor:
    """Inverse of a unit quaternion ``q (..., 4)``."""
    return torch.cat((-q[..., :3], q[..., 3:]), dim=-1)


def quaternion_apply(q: Tensor, v: Tensor) -> Tensor:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    q, v = torch.broadcast_tensors(q, torch.cat((v, torch.zeros_like(v[..., :1])), dim=-1))
    u, w, v = q[..., :3], q[..., 3:], v[..., :3]
    uv = torch.cross(u, v, dim=-1)
    return v + 2.0 * (w * uv + torch.cross(u, uv, dim=-1))


def quaternion_to_matrix(q: Tensor) -> Tensor:
    """Rotation matrices ``(..., 3, 3)`` of quaternions ``q (..., 4)`` (normalized first)."""
    q = q / q.norm(dim=-1, keepdim=True)
    x, y, z, w = q.unbind(-1)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    rows = (
        1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
        2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
        2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
    )  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(rotation: Tensor) -> Tensor:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` of rotation matrices ``(..., 3, 3)``.

    Picks, per matrix, the best-conditioned of the four classical formulas
    (largest diagonal term), so accuracy holds near 180 degrees too.
    """
    m = rotation
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4*q_i^2 for i in (x, y, z, w), each from the diagonal.
    squares = torch.stack(
        (1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22, 1 + m00 + m11 + m22),
        dim=-1,
    )
    roots = squares.clamp_min(0).sqrt()  # 2*|q_i|
    # Each candidate is the quaternion scaled by 4*q_i, computed from off-diagonals.
    d21, d02, d10 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    s21, s02, s10 = (
        m[..., 2, 1] + m[..., 1, 2],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 0] + m[..., 0, 1],
    )
    candidates = torch.stack(
        (
            torch.stack((squares[..., 0], s10, s02, d21), dim=-1),
            torch.stack((s10, squares[..., 1], s21, d02), dim=-1),
            torch.stack((s02, s21, squares[..., 2], d10), dim=-1),
            torch.stack((d21, d02, d10, squares[..., 3]), dim=-1),
        ),
        dim=-2,
    )
    best = roots.argmax(dim=-1)
    chosen = torch.gather(candidates, -2, best[..., None, None].expand(best.shape + (1, 4)))
    chosen = chosen.squeeze(-2) / (2.0 * torch.gather(roots, -1, best[..., None])).clamp_min(
        _eps(m.dtype)
    )
    return standardize_quaternion(chosen)


def random_quaternion(
    n: int, generator: torch.Generator | None = None, dtype: torch.dtype = torch.float32
) -> Tensor:
    """``n`` Haar-uniform unit quaternions ``(n, 4)``: normalized 4-D Gaussians."""
    q = torch.randn(n, 4, generator=generator, dtype=dtype)
    return standardize_quaternion(q)


def random_rotation(
    n: int, generator: torch.Generator | None = None, dtype: torch.dtype = torch.float32
) -> Tensor:
    """``n`` Haar-uniform rotation matrices ``(n, 3, 3)``."""
    return quaternion_to_matrix(random_quaternion(n, generator, dtype))


# --------------------------------------------------------------------------- SO(3)


def hat(omega: Tensor) -> Tensor:
    """Skew-symmetric matrices ``(..., 3, 3)`` with ``hat(w) @ v = w x v``."""
    x, y, z = omega.unbind(-1)
    zero = torch.zeros_like(x)
    return torch.stack((zero, -z, y, z, zero, -x, -y, x, zero), dim=-1).reshape(
        omega.shape[:-1] + (3, 3)
    )


def _sinc_terms(theta: Tensor, with_c: bool = True) -> tuple[Tensor, Tensor, Tensor | None]:
    """A = sin(t)/t, B = (1-cos t)/t^2, C = (t - sin t)/t^3 (None unless ``with_c``), with
    small-angle series."""
    small = theta < _SMALL_ANGLE
    t = torch.where(small, torch.ones_like(theta), theta)
    t2 = theta * theta
    sin_t = torch.sin(t)
    a = torch.where(small, 1 - t2 / 6, sin_t / t)
    b = torch.where(small, 0.5 - t2 / 24, (1 - torch.cos(t)) / (t * t))
    if not with_c:
        return a, b, None
    c = torch.where(small, 1.0 / 6 - t2 / 120, (t - sin_t) / (t * t * t))
    return a, b, c


def so3_exp(omega: Tensor) -> Tensor:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``omega (..., 3)`` (Rodrigues)."""
    theta = omega.norm(dim=-1)
    a, b, _ = _sinc_terms(theta, with_c=False)
    k = hat(omega)
    eye = torch.eye(3, dtype=omega.dtype, device=omega.device).expand(k.shape)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def so3_log(rotation: Tensor) -> Tensor:
    """Rotation vectors ``(..., 3)`` with angle in [0, pi] of rotation matrices.

    Goes through the quaternion, which stays accurate near 0 and near pi,
    where the trace-based formula loses precision.
    """
    q = matrix_to_quaternion(rotation)
    vec, w = q[..., :3], q[..., 3]
    sin_half = vec.norm(dim=-1)
    theta = 2.0 * torch.atan2(sin_half, w)
    small = sin_half < _SMALL_ANGLE
    # theta / sin(theta/2) -> 2 (1 + theta^2/24) as theta -> 0
    scale = torch.where(
        small, 2.0 / w.clamp_min(_eps(w.dtype)), theta / sin_half.clamp_min(1e-300)
    )
    return vec * scale[..., None]


def geodesic_angle(rotation_a: Tensor, rotation_b: Tensor) -> Tensor:
    """Angle (radians, in [0, pi]) of the relative rotation ``R_a^T R_b``."""
    return so3_log(rotation_a.transpose(-1, -2) @ rotation_b).norm(dim=-1)


def perturb_rotation(
    rotation: Tensor, scale_rad: float, generator: torch.Generator | None = None
) -> Tensor:
    """Right-multiply by ``exp(scale * N(0, I))``: isotropic Gaussian noise in the body frame."""
    noise = torch.randn(rotation.shape[:-2] + (3,), generator=generator, dtype=rotation.dtype).to(
        rotation.device
    )
    return rotation @ so3_exp(scale_rad * noise)


# --------------------------------------------------------------------------- SE(3)


def transform_from_rt(rotation: Tensor, translation: Tensor) -> Tensor:
    """Homogeneous transforms ``(..., 4, 4)`` from ``R (..., 3, 3)`` and ``t (..., 3)``."""
    batch = torch.broadcast_shapes(rotation.shape[:-2], translation.shape[:-1])
    # two concatenations rather than three slice writes: fewer autograd nodes per call
    top = torch.cat(
        (rotation.expand(batch + (3, 3)), translation.expand(batch + (3,))[..., None]), -1
    )
    bottom = rotation.new_tensor([0.0, 0.0, 0.0, 1.0]).expand(batch + (1, 4))
    return torch.cat((top, bottom), -2)


def transform_to_rt(transform: Tensor) -> tuple[Tensor, Tensor]:
    """Split ``T (..., 4, 4)`` into ``R (..., 3, 3)`` and ``t (..., 3)``."""
    return transform[..., :3, :3], transform[..., :3, 3]


def transform_from_pose7(pose: Tensor) -> Tensor:
    """Transforms from ``(..., 7)`` poses laid out as (qx, qy, qz, qw, tx, ty, tz)."""
    return transform_from_rt(quaternion_to_matrix(pose[..., :4]), pose[..., 4:])


def transform_to_pose7(transform: Tensor) -> Tensor:
    """``(..., 7)`` poses (qx, qy, qz, qw, tx, ty, tz), ``qw >= 0``, from transforms."""
    rotation, translation = transform_to_rt(transform)
    return torch.cat((matrix_to_quaternion(rotation), translation), dim=-1)


def transform_compose(a: Tensor, b: Tensor) -> Tensor:
    """``a @ b``: apply ``b`` first, then ``a``."""
    return a @ b


def transform_inverse(transform: Tensor) -> Tensor:
    """Exact inverse ``[[R^T, -R^T t], [0, 1]]`` of rigid transforms."""
    rotation, translation = transform_to_rt(transform)
    rt = rotation.transpose(-1, -2)
    return transform_from_rt(rt, -(rt @ translation[..., None])[..., 0])


def transform_points(transform: Tensor, points: Tensor) -> Tensor:
    """Apply ``T (..., 4, 4)`` to points ``(..., N, 3)``; batch dims broadcast."""
    rotation, translation = transform_to_rt(transform)
    return points @ rotation.transpose(-1, -2) + translation[..., None, :]


def se3_exp(xi: Tensor) -> Tensor:
    """Transforms ``(..., 4, 4)`` of twists ``xi = (rho, omega) (..., 6)``."""
    rho, omega = xi[..., :3], xi[..., 3:]
    theta = omega.norm(dim=-1)
    _, b, c = _sinc_terms(theta)
    k = hat(omega)
    eye = torch.eye(3, dtype=xi.dtype, device=xi.device).expand(k.shape)
    left_jacobian = eye + b[..., None, None] * k + c[..., None, None] * (k @ k)
    translation = (left_jacobian @ rho[..., None])[..., 0]
    return transform_from_rt(so3_exp(omega), translation)


def se3_log(transform: Tensor) -> Tensor:
    """Twists ``(rho, omega) (..., 6)`` of transforms, inverse of :func:`se3_exp`."""
    rotation, translation = transform_to_rt(transform)
    omega = so3_log(rotation)
    theta = omega.norm(dim=-1)
    a, b, _ = _sinc_terms(theta)
    small = theta < _SMALL_ANGLE
    t2 = torch.where(small, torch.ones_like(theta), theta * theta)
    # Inverse left Jacobian: I - K/2 + (1/t^2)(1 - A/(2B)) K^2
    coeff = torch.where(small, 1.0 / 12 + theta * theta / 720, (1 - a / (2 * b)) / t2)
    k = hat(omega)
    eye = torch.eye(3, dtype=transform.dtype, device=transform.device).expand(k.shape)
    inverse_jacobian = eye - 0.5 * k + coeff[..., None, None] * (k @ k)
    rho = (inverse_jacobian @ translation[..., None])[..., 0]
    return torch.cat((rho, omega), dim=-1)


def random_transform(
    n: int,
    translation_low: Tensor | tuple[float, float, float],
    translation_high: Tensor | tuple[float, float, float],
    generator: torch.Generator | None = None,
    dtype: torch.dtype = torch.float32,
) -> Tensor:
    """``n`` transforms, Haar-uniform rotation, translation uniform in a box."""
    low = torch.as_tensor(translation_low, dtype=dtype)
    high = torch.as_tensor(translation_high, dtype=dtype)
    translation = low + (high - low) * torch.rand(n, 3, generator=generator, dtype=dtype)
    return transform_from_rt(random_rotation(n, generator, dtype), translation)


def perturb_transform(
    transform: Tensor,
    rotation_scale_rad: float,
    translation_scale: float,
    generator: torch.Generator | None = None,
) -> Tensor:
    """Gaussian noise on both parts: body-frame rotation noise, world-frame translation noise."""
    rotation, translation = transform_to_rt(transform)
    noise = torch.randn(translation.shape, generator=generator, dtype=transform.dtype).to(
        transform.device
    )
    return transform_from_rt(
        perturb_rotation(rotation, rotation_scale_rad, generator),
        translation + translation_scale * noise,
    )
