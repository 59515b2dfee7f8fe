"""Real Wigner D-matrices as polynomials in the rotation matrix.

``e3nn.o3.Irreps.D_from_matrix`` goes through Euler angles: its gradient is
singular at the identity (gimbal lock), exactly where Langevin chains end up,
and in float64 it is only accurate to about 1e-7. Here the defining property
of the (real, e3nn-convention) spherical harmonics is used instead:
``Y_l(R v) = D^l(R) Y_l(v)``. For a fixed set V of n >= 2l+1 directions with
a full-rank ``Y_l(V)`` (2l+1, n), ``D^l(R) = Y_l(R V) Y_l(V)^+``. Since
e3nn's unnormalized harmonics are homogeneous polynomials, every entry of
``D^l`` is a homogeneous polynomial of degree l in the nine entries of R:
exact to rounding, smooth everywhere. Its coefficients over the monomials of
R's entries are fitted once (on general matrices, where those monomials are
independent, so the fit is exact and unique), and a batch of D-matrices is
then one monomial expansion and one matmul, forward and backward: a few ops
for a thousand rotations, where the harmonics of rotated directions took
tens. ``D^1 = R`` (e3nn 0.6 orders l = 1 components as x, y, z).
"""

from __future__ import annotations

import math

import torch
from e3nn import o3
from torch import Tensor, nn

from edf_ros.model._harmonics import PolynomialHarmonics, monomial_chains

__all__ = ["WignerD", "rotate_irreps"]

_FIT_SAMPLES = 600  # general 3x3 matrices for the coefficient fit (165 monomials at l = 3)


def _directions(n: int) -> Tensor:
    """``n`` well-spread unit vectors (golden-angle spiral), float64."""
    k = torch.arange(n, dtype=torch.float64) + 0.5
    z = 1 - 2 * k / n
    phi = math.pi * (3 - math.sqrt(5)) * k
    rho = torch.sqrt(1 - z * z)
    return torch.stack((rho * torch.cos(phi), rho * torch.sin(phi), z), dim=1)


def _by_directions(lmax: int, matrices: Tensor) -> Tensor:
    """(S, sum over l = 2..lmax of (2l+1)^2) D^l(M) = Y_l(M V) Y_l(V)^+, row-major,
    for (S, 3, 3) matrices M: the defining formula, used to fit the polynomial."""
    harmonics = PolynomialHarmonics(2, lmax)
    dirs = _directions(2 * lmax + 3)
    reference = harmonics(dirs)
    blocks = []
    for sl in harmonics.irreps.slices():
        inverse = torch.linalg.pinv(reference[:, sl].T)  # (n, 2l+1)
        rotated = harmonics(dirs @ matrices.transpose(-1, -2))[..., sl]  # (S, n, 2l+1)
        blocks.append((rotated.transpose(-1, -2) @ inverse).flatten(1))
    return torch.cat(blocks, dim=1)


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
        # Plain float64 attributes, not buffers: Module.to(float64) on a float32 buffer
        # would keep float32 rounding; these are cast on first use per dtype (cached).
        # monomials of R's entries of degrees 2..lmax (degree 1: the entries themselves)
        self._chains = [
            (torch.tensor([p for p, _ in c]), torch.tensor([a for _, a in c]))
            for c in monomial_chains(9, lmax)[1:]
        ]
        self._coefficients = None  # (monomials of degrees 2..lmax, packed l >= 2 entries)
        self._cast: dict = {}
        if lmax >= 2:
            generator = torch.Generator().manual_seed(0)
            matrices = torch.randn(_FIT_SAMPLES, 3, 3, generator=generator, dtype=torch.float64)
            basis = self._monomials(matrices.flatten(1), self._chains)
            target = _by_directions(lmax, matrices)
            fit = torch.linalg.lstsq(basis, target).solution
            residual = (basis @ fit - target).abs().max()
            if residual > 1e-10:
                raise RuntimeError(f"Wigner polynomial fit is not exact (residual {residual:.2e})")
            # exact zeros where the fit leaves ~1e-17 (cross-degree terms vanish exactly)
            self._coefficients = torch.where(fit.abs() < 1e-12, 0.0, fit)

    @staticmethod
    def _monomials(entries: Tensor, chains) -> Tensor:
        """(B, 9) entries -> (B, T) their monomials of degrees 2..lmax."""
        degree, kept = entries, []
        for parent, axis in chains:
            degree = degree.index_select(-1, parent) * entries.index_select(-1, axis)
            kept.append(degree)
        return torch.cat(kept, dim=-1)

    @property
    def packed_size(self) -> int:
        """Entries of D^1..D^lmax, row-major, concatenated: sum over l of (2l+1)^2."""
        return sum((2 * degree + 1) ** 2 for degree in range(1, self.lmax + 1))

    def packed(self, rotation: Tensor) -> Tensor:
        """(B, :attr:`packed_size`) D^1(R), ..., D^lmax(R) of (B, 3, 3) rotations, row-major
        and concatenated (as the compiled field kernel reads them)."""
        entries = rotation.reshape(rotation.shape[0], 9)
        if self.lmax < 2:
            return entries[:, : self.packed_size]
        chains, coefficients = self._constants(rotation.dtype, rotation.device)
        return torch.cat((entries, self._monomials(entries, chains) @ coefficients), dim=1)

    def unpack(self, packed: Tensor) -> list[Tensor]:
        """:meth:`packed`'s output as :meth:`forward`'s list (views)."""
        out = [packed.new_ones(packed.shape[0], 1, 1)]
        start = 0
        for degree in range(1, self.lmax + 1):
            size = 2 * degree + 1
            out.append(packed[:, start : start + size * size].reshape(-1, size, size))
            start += size * size
        return out

    def forward(self, rotation: Tensor) -> list[Tensor]:
        """Matrices for each degree.

        Args:
            rotation: (..., 3, 3) rotation matrices.

        Returns:
            ``lmax + 1`` tensors, the l-th of shape (..., 2l+1, 2l+1).
        """
        batch = rotation.shape[:-2]
        blocks = self.unpack(self.packed(rotation.reshape(-1, 3, 3)))
        return [block.reshape(batch + block.shape[1:]) for block in blocks]

    def _constants(self, dtype: torch.dtype, device: torch.device) -> tuple:
        """The monomial chains and coefficients moved once per (dtype, device), not per call."""
        key = (dtype, device)
        if key not in self._cast:
            self._cast[key] = (
                [(p.to(device), a.to(device)) for p, a in self._chains],
                self._coefficients.to(dtype=dtype, device=device),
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
