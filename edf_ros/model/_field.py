"""Descriptor fields: per-point features read out at arbitrary positions.

The expensive, expressive part (tensor-product convolutions) runs once per
observation on the points. The field at a position x is then a light,
exactly equivariant combination of the features of the points p_j within
``radius_cm`` of x::

    a_j(x)   = (1 - |x - p_j|^2 / r^2)^3 * exp(s_j)            invariant weight
    h_j(x)_l = f_j,l + W_l [ g_j (x) Y_l((x - p_j) / r) ]       type-l part
    phi(x)   = (sum_j a_j h_j(x) + kappa v) / (sum_j a_j + kappa)

with f_j the point's descriptor, s_j a learned per-point log-weight, g_j a
few per-point scalar "directional" channels multiplied by the (polynomial,
so smooth even at x = p_j) spherical harmonics of the offset, W_l a learned
channel mix per degree, and v the learned vacuum: nonzero only in the type-0
channels (a constant type-l > 0 vector would not be equivariant), reached
exactly where no point is within the radius and smoothly as the weights fade.

Trade-off, versus the reference code's TFN point-to-query convolution: the
reference evaluates a full tensor product of every neighbour's features with
the spherical harmonics of the offset, for every query point of every pose.
Here only the 0e x Y_l -> l paths of that product are kept (the directional
channels), the rest of the expressiveness lives in the per-point features,
which already see the neighbourhood through the encoder. The per-pose cost
is a gather, a weighted sum and a few outer products per neighbour pair,
about the size of the descriptor, instead of a tensor product per pair.
Where no parameter needs a gradient (all of sampling) those per-pair sums run
as one compiled C++ pass (``_field_kernel``), and :meth:`DescriptorField.pose_energy`
runs the energy's whole per-pose step there; training's loss keeps the torch
version, whose backward reaches the encoders.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from e3nn import o3
from torch import Tensor, nn

from edf_ros.model import _field_kernel as field_kernel
from edf_ros.model._harmonics import PolynomialHarmonics
from edf_ros.model._neighbors import CellGrid

__all__ = ["DescriptorField", "PointFeatures"]

_MAX_LOG_WEIGHT = 5.0
_NO_TERMS = torch.zeros(0, dtype=torch.long)  # the kernel's recursion without directional channels


def _table_builder(points: Tensor):
    """The compiled build of the neighbour grid's table where it is built, else None (the
    same table; 5,700 points of a bottle scene: 11-20 ms against 62-65 ms, on a busy host)."""
    usable = field_kernel.kernel_enabled() and field_kernel.supports(points)
    return field_kernel.cell_table if usable and field_kernel.kernel() is not None else None


@dataclass
class PointFeatures:
    """One encoded cloud, ready for field evaluations (all positions in centimetres).

    Everything a field evaluation needs that does not depend on the positions is
    computed here, once per observation: an energy call during sampling then costs
    only the per-position work (which at 50 poses is dominated by per-op overhead).

    Attributes:
        points_cm: (N, 3) positions.
        descriptors: (N, D) per-point descriptors f_j (contiguous: the embedding bag's table).
        scalars: (N, 1 + C) per point: the weight exp(s_j) (s_j bounded to +-5), then the
            C directional scalars g_j; one row is one gather per pair.
        grid: neighbour lookup structure over ``points_cm``.
        kappa: () the vacuum's weight in the blend.
        vacuum: (D,) kappa times the vacuum descriptor.
        directional_matrix: (C * T, D) the directional channels' map from the summed
            (scalar x monomial) products to the descriptor (T monomials of degrees 1..lmax:
            harmonics coefficients and per-degree channel mix in one matrix); None if C = 0.
        directional_compressed: the same matrix's nonzeros, without gradients, by row and
            by column, as :func:`~edf_ros.model._field_kernel.pose_energy` reads them
            (of a (0, D) matrix if C = 0).
    """

    points_cm: Tensor
    descriptors: Tensor
    scalars: Tensor
    grid: CellGrid
    kappa: Tensor
    vacuum: Tensor
    directional_matrix: Tensor | None = None
    directional_compressed: tuple[Tensor, ...] = ()

    def detached(self) -> PointFeatures:
        """The same encoding cut from the autograd graph (for chains on a frozen model)."""
        matrix = self.directional_matrix
        return PointFeatures(
            self.points_cm.detach(),
            self.descriptors.detach(),
            self.scalars.detach(),
            self.grid,
            self.kappa.detach(),
            self.vacuum.detach(),
            None if matrix is None else matrix.detach(),
            self.directional_compressed,
        )


class DescriptorField(nn.Module):
    """Equivariant, finite-support field with a learned vacuum, read from point features.

    Args:
        irreps_out: descriptor irreps of the field.
        radius_cm: support radius, centimetres.
        directional_channels: scalar channels per point multiplied by the spherical
            harmonics of the offset (0 disables; forced to 0 if irreps_out has no l > 0).
        cell_fraction: neighbour-grid cell edge over radius (speed only).

    Attributes:
        irreps_in: the per-point irreps the encoder must produce for this field
            (descriptor, then 1 log-weight and ``directional_channels`` scalars).
    """

    def __init__(
        self,
        irreps_out: str | o3.Irreps,
        radius_cm: float,
        directional_channels: int = 2,
        cell_fraction: float = 0.5,
    ) -> None:
        super().__init__()
        self.irreps_out = o3.Irreps(irreps_out)
        self.radius_cm = float(radius_cm)
        self.cell_fraction = float(cell_fraction)
        lmax = self.irreps_out.lmax
        self.directional_channels = directional_channels if lmax > 0 else 0
        extra = o3.Irreps(f"{1 + self.directional_channels}x0e")
        self.irreps_in = self.irreps_out + extra
        num_scalars = sum(mul for mul, ir in self.irreps_out if ir.l == 0)
        self.vacuum = nn.Parameter(torch.zeros(num_scalars))
        self.log_kappa = nn.Parameter(torch.tensor(-2.0))
        self._harmonics = PolynomialHarmonics(1, lmax) if lmax > 0 else None
        # the monomials' recursion, as the compiled kernel reads it
        self._recursion = (
            self._harmonics.recursion() if self._harmonics is not None else (_NO_TERMS,) * 2
        )
        # (start column, multiplicity, degree) of each irrep block, as the kernel reads them
        self._blocks = torch.tensor(
            [
                (sl.start, mul, ir.l)
                for (mul, ir), sl in zip(self.irreps_out, self.irreps_out.slices(), strict=True)
            ],
            dtype=torch.long,
        ).reshape(-1, 3)
        self.mix = nn.ParameterList(
            [
                nn.Parameter(torch.randn(mul, self.directional_channels))
                for mul, ir in self.irreps_out
                if ir.l > 0 and self.directional_channels > 0
            ]
        )

    def split(self, points_cm: Tensor, features: Tensor, stacked: int = 1) -> PointFeatures:
        """Package encoder output (N, irreps_in.dim) for field evaluations.

        ``stacked``: how many encodings of the same cloud the rows hold, one after another.
        Every point's weight is divided by it, so the field blends their sums as their
        average.
        """
        dim = self.irreps_out.dim
        log_weight = _MAX_LOG_WEIGHT * torch.tanh(features[:, dim : dim + 1] / _MAX_LOG_WEIGHT)
        weight = torch.exp(log_weight) if stacked == 1 else torch.exp(log_weight) / stacked
        kappa = torch.exp(self.log_kappa).to(features.dtype)
        matrix = self._directional_matrix(features.dtype) if self.directional_channels else None
        return PointFeatures(
            points_cm=points_cm,
            descriptors=features[:, :dim].contiguous(),
            scalars=torch.cat((weight, features[:, dim + 1 :]), 1),
            grid=CellGrid(
                points_cm, self.radius_cm, self.cell_fraction, _table_builder(points_cm)
            ),
            kappa=kappa,
            vacuum=kappa * self.vacuum_vector(features.dtype),
            directional_matrix=matrix,
            directional_compressed=field_kernel.compressed(
                features.new_zeros(0, dim) if matrix is None else matrix.detach()
            ),
        )

    def vacuum_vector(self, dtype: torch.dtype) -> Tensor:
        """(D,) the vacuum descriptor: learned type-0 channels, zero elsewhere."""
        parts, start = [], 0
        for mul, ir in self.irreps_out:
            if ir.l == 0:
                parts.append(self.vacuum[start : start + mul].to(dtype))
                start += mul
            else:
                parts.append(self.vacuum.new_zeros(mul * ir.dim, dtype=dtype))
        return torch.cat(parts)

    def _directional_matrix(self, dtype: torch.dtype) -> Tensor:
        """(C * T, D): [sum_j a_j g_jc m_t(offset_j)] @ it = sum_j a_j g_j Y_l(offset_j)
        mixed to each type-l block (zero columns at l = 0), with m_t the monomials of
        the harmonics: summing monomials per position and mapping once is cheaper than
        mapping every pair to harmonics first."""
        coefficients = self._harmonics.coefficients.to(dtype)  # (T, sum of 2l+1, l >= 1)
        channels, terms = self.directional_channels, coefficients.shape[0]
        blocks, mix = [], iter(self.mix)
        for mul, ir in self.irreps_out:
            if ir.l == 0:
                blocks.append(coefficients.new_zeros(channels * terms, mul))
                continue
            harmonics = coefficients[:, ir.l * ir.l - 1 : (ir.l + 1) ** 2 - 1]  # (T, 2l+1)
            block = torch.einsum("uc,ti->ctui", next(mix).to(dtype), harmonics)
            blocks.append(block.reshape(channels * terms, mul * ir.dim))
        return torch.cat(blocks, dim=1) / channels**0.5

    def forward(self, encoded: PointFeatures, positions_cm: Tensor) -> Tensor:
        """Evaluate the field.

        Args:
            encoded: output of :meth:`split`.
            positions_cm: (M, 3) positions, centimetres.

        Returns:
            (M, irreps_out.dim) descriptors.
        """
        if self._kernel_applies(encoded):  # sampling: one compiled pass over the pairs
            return self._forward_kernel(encoded, positions_cm)
        query_idx, point_idx = encoded.grid.pairs(positions_cm)
        num_pos = positions_cm.shape[0]
        counts = torch.bincount(query_idx, minlength=num_pos)
        # The torch path (training's loss, or no kernel). Per pair, gather only the point
        # and its scalars (weight, directional channels; (P, 1 + C)): the descriptor sum
        # is an embedding bag (pairs come sorted by position), which never materialises
        # a (pairs x descriptor) product. Without autograd the gathers go through
        # index_select and the monomials through contiguous rows: the same values bit for
        # bit, a quarter faster. With autograd, indexing and gathered monomials: fewer
        # backward nodes (index_select's backward sums in another order).
        fast = not torch.is_grad_enabled()
        if fast:
            points = encoded.points_cm.index_select(0, point_idx)
            scalars = encoded.scalars.index_select(0, point_idx)
        else:
            points, scalars = encoded.points_cm[point_idx], encoded.scalars[point_idx]
        offset = (positions_cm[query_idx] - points) / self.radius_cm
        # (1 - d^2 / r^2)^3 from the squared offset: no square root, smooth at d = 0
        envelope = torch.clamp(1 - offset.square().sum(-1), min=0) ** 3
        weight = envelope * scalars[:, 0]
        total = positions_cm.new_zeros(num_pos).index_add_(0, query_idx, weight) + encoded.kappa
        numerator = torch.nn.functional.embedding_bag(
            point_idx,
            encoded.descriptors,
            torch.cumsum(counts, 0) - counts,
            mode="sum",
            per_sample_weights=weight,
        )
        numerator = numerator + encoded.vacuum
        if encoded.directional_matrix is not None:
            if fast:  # (P, T) as a view of (T, P)
                monomials = self._harmonics.monomial_rows(offset.t().contiguous()).t()
            else:
                monomials = self._harmonics.monomials(offset)
            pair_scalars = weight[:, None] * scalars[:, 1:]  # (P, C)
            per_pair = (pair_scalars[:, :, None] * monomials[:, None, :]).flatten(1)
            summed = positions_cm.new_zeros(num_pos, per_pair.shape[1])
            summed = summed.index_add_(0, query_idx, per_pair)
            numerator = numerator + summed @ encoded.directional_matrix
        return numerator / total[:, None]

    def pose_energy(
        self,
        encoded: PointFeatures,
        positions_cm: Tensor,
        wigner: Tensor,
        query_descriptors: Tensor,
        query_weights: Tensor,
        channel_weights: Tensor,
    ) -> Tensor | None:
        """sum_k w_k sum_d lambda_d (phi(x_bk)_d - (D(R_b) psi_k)_d)^2 per pose, in one
        compiled pass with its gradients, where the kernel applies (sampling); None where it
        does not (the caller then composes the same energy from :meth:`forward`).

        Args:
            encoded: output of :meth:`split`.
            positions_cm: (B, Q, 3) posed query points, centimetres.
            wigner: (B, W) the B rotations' packed Wigner matrices
                (:meth:`~edf_ros.model._wigner.WignerD.packed`).
            query_descriptors: (Q, irreps_out.dim) psi_k.
            query_weights: (Q,) w_k.
            channel_weights: (irreps_out.dim,) lambda per component.
        """
        constants = (encoded.kappa, encoded.vacuum, encoded.directional_matrix)
        if not self._kernel_applies(encoded) or query_descriptors.requires_grad:
            return None
        if any(c is not None and c.requires_grad for c in constants):
            return None
        return field_kernel.pose_energy(
            positions_cm.reshape(-1, 3),
            encoded.grid,
            encoded.scalars,
            encoded.descriptors,
            self._recursion,
            encoded.directional_compressed,
            encoded.vacuum,
            float(encoded.kappa),
            wigner,
            self._blocks,
            query_descriptors,
            query_weights,
            channel_weights,
        )

    def _kernel_applies(self, encoded: PointFeatures) -> bool:
        """The compiled kernel differentiates the positions only: it serves every call
        whose per-point features need no gradient (all of sampling), if it is built."""
        if not field_kernel.kernel_enabled() or not field_kernel.supports(encoded.descriptors):
            return False
        if encoded.scalars.requires_grad or encoded.descriptors.requires_grad:
            return False
        return field_kernel.kernel() is not None

    def _forward_kernel(self, encoded: PointFeatures, positions_cm: Tensor) -> Tensor:
        directional = encoded.directional_matrix is not None
        total, numerator, sums = field_kernel.field_sums(
            positions_cm,
            encoded.grid,
            encoded.scalars,  # (N, 1) without directional channels
            encoded.descriptors,
            self._recursion,
        )
        numerator = numerator + encoded.vacuum
        if directional:
            numerator = numerator + sums @ encoded.directional_matrix
        return numerator / (total + encoded.kappa)[:, None]
