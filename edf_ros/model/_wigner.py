"""Real Wigner D-matrices as polynomials in the rotation matrix.

``e3nn.o3.Irreps.D_from_matrix`` goes through Euler angles: its gradient is
singular at the identity (gimbal lock), exactly where Langevin chains end up,
and in float64 it is only accurate to about 1e-7. Here the defining property
of the (real, e3nn-convention) spherical harmonics is used instead:
``Y_l(R v) = D^l(R) Y_l(v)``. For a fixed set V of n >= 2l+1 directions with
a full-rank ``Y_l(V)`` (2l+1, n), ``D^l(R) = Y_l(R V) Y_l(V)^+``. Since
e3nn's unnormalized harmonics are homogeneous polynomials, every entry of
``D^l`` is a polynomial of degree l in R: exact to rounding, smooth
everywhere, and cheap (one harmonics call on B x n points, then small
matmuls), forward and backward. ``D^1 = R`` (e3nn 0.6 orders l = 1
components as x, y, z).
"""

from __future__ import annotations

import math

import torch
from e3nn import o3
from torch import Tensor, nn

from edf_ros.model._harmonics import PolynomialHarmonics

__all__ = ["WignerD", "rotate_irreps"]


def _directions(n: int) -> Tensor:
    """``n`` well-spread unit vectors (golden-angle spiral), float64."""
    k = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (3 - math.sqrt(5)) * k
    rho = torch.sqrt(1 - z * z)
    return torch.stack((rho * torch.cos(phi), rho * torch.sin(phi), z), dim=1)


class WignerD(nn.Module):
    """Block Wigner D-matrices ``D^l(R)`` for l = 0..lmax from rotation matrices.

    Args:
        lmax: highest degree.
    """

    def __init__(self, lmax: int) -> None:
        super().__init__()
        if lmax < 0:
            raise ValueError(f"lmax must be >= 0, got {lmax}")
        self.lmax = lmax
        self._harmonics = PolynomialHarmonics(2, lmax) if lmax >= 2 else None
        # Plain float64 attributes, not buffers: Module.to(float64) on a float32 buffer
        # would keep float32 rounding; these are cast on first use per dtype (cached).
        self._dirs = _directions(2 * lmax + 3)
        self._right_inverses = []  # degrees 2..lmax, (n, 2l+1) each
        self._cast: dict = {}
        if lmax >= 2:
            sh = self._harmonics(self._dirs)
            for sl in self._harmonics.irreps.slices():
                self._right_inverses.append(torch.linalg.pinv(sh[:, sl].T))

    def forward(self, rotation: Tensor) -> list[Tensor]:
        """Matrices for each degree.

        Args:
            rotation: (..., 3, 3) rotation matrices.

        Returns:
            ``lmax + 1`` tensors, the l-th of shape (..., 2l+1, 2l+1).
        """
        batch = rotation.shape[:-2]
        out = [torch.ones(batch + (1, 1), dtype=rotation.dtype, device=rotation.device)]
        if self.lmax >= 1:
            out.append(rotation)
        if self.lmax >= 2:
            dirs, inverses = self._constants(rotation.dtype, rotation.device)
            rotated = dirs @ rotation.transpose(-1, -2)  # (..., n, 3): rows R v_i
            sh = self._harmonics(rotated)
            for sl, inverse in zip(self._harmonics.irreps.slices(), inverses, strict=True):
                out.append(sh[..., sl].transpose(-1, -2) @ inverse)
        return out

    def _constants(self, dtype: torch.dtype, device: torch.device) -> tuple:
        """The directions and right inverses cast once per (dtype, device), not per call."""
        key = (dtype, device)
        if key not in self._cast:
            self._cast[key] = (
                self._dirs.to(dtype=dtype, device=device),
                [inverse.to(dtype=dtype, device=device) for inverse in self._right_inverses],
            )
        return self._cast[key]


def rotate_irreps(irreps: o3.Irreps, wigner: list[Tensor], features: Tensor) -> Tensor:
    """Apply ``D(R)`` block by block to features of ``irreps``.

    Args:
        irreps: the features' irreps (degrees up to ``len(wigner) - 1``).
        wigner: output of :class:`WignerD` for a batch of rotations, (B, 2l+1, 2l+1) each.
        features: (K, irreps.dim) features shared by all rotations, or (B, K, irreps.dim).

    Returns:
        (B, K, irreps.dim) rotated features.
    """
    batch = wigner[0].shape[0]
    parts = []
    for (mul, ir), sl in zip(irreps, irreps.slices(), strict=True):
        block = features[..., sl].reshape(features.shape[:-1] + (mul, ir.dim))
        if ir.l == 0:
            rotated = block.expand((batch,) + block.shape[-3:]) if block.dim() == 3 else block
        elif block.dim() == 3:
            rotated = torch.einsum("bmn,kcn->bkcm", wigner[ir.l], block)
        else:
            rotated = torch.einsum("bmn,bkcn->bkcm", wigner[ir.l], block)
        parts.append(rotated.reshape(rotated.shape[:-2] + (mul * ir.dim,)))
    return torch.cat(parts, dim=-1)
