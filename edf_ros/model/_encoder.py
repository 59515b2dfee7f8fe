"""SE(3)-equivariant point-cloud encoder: tensor-product convolutions on a radius graph.

Each layer is NequIP-style: a linear mix of the node features, a channel-wise
("uvu") tensor product of the neighbour's features with the spherical
harmonics of the edge (l <= lmax), whose per-edge weights come from a radial
MLP on smooth finite-support bases times a polynomial envelope, a sum over
neighbours with ``index_add_``, a linear map, a gate, and a linear self
connection. The channel-wise product keeps the per-edge weight count in the
hundreds (a fully connected product needs thousands per edge, which on a
3,000-point scene means gigabytes of edge weights). Finite support: an edge
longer than ``radius_cm`` does not exist and every radial weight vanishes
smoothly as the length approaches it, so a point's feature depends only on
points within ``num_layers * radius_cm``. Where no gradient is needed (inference), the
summed messages come from a compiled pass (:mod:`._conv_kernel`, the same sums).
"""

from __future__ import annotations

import torch
from e3nn import o3
from e3nn.math import soft_one_hot_linspace
from e3nn.nn import FullyConnectedNet, Gate
from torch import Tensor, nn

from edf_ros.geometry import radius_neighbors
from edf_ros.model import _conv_kernel as conv_kernel
from edf_ros.model import _field_kernel as field_kernel
from edf_ros.model._neighbors import CellGrid

__all__ = ["EquivariantEncoder", "smooth_cutoff"]

EDGE_BLOCK = 8192
"""Edges per tensor-product call. Measured on a 1,700-point scene (34,000 edges, one
thread): blocks of 4,096-8,192 edges took 225-230 ms against 251 ms for one call."""


def radius_graph(points: Tensor, radius: float) -> tuple[Tensor, Tensor]:
    """``(dst, src)``: every pair of points closer than ``radius`` (self-pairs included),
    sorted by ``dst`` then ``src``. Through the field kernel's neighbour grid where it is
    built (a bottle scene's grid of 1,700 points: about 4 ms against 15-40 ms for the
    dense ``cdist``). The pairs are the same but at the radius itself, where ``cdist``
    rounds, and there an edge's radial weights are zero."""
    if field_kernel.kernel_enabled() and field_kernel.supports(points):
        if field_kernel.kernel() is not None:
            grid = CellGrid(points, radius, 0.5, build_table=field_kernel.cell_table)
            return field_kernel.grid_pairs(grid, points)
    return radius_neighbors(points, points, radius)


def smooth_cutoff(distance: Tensor, radius: float) -> Tensor:
    """``(1 - (d/r)^2)^3`` inside the radius, 0 outside: C^2 at the boundary, smooth at 0."""
    u = (distance / radius).square()
    return torch.clamp(1 - u, min=0) ** 3


def _gate_for(irreps_hidden: o3.Irreps) -> Gate:
    scalars = o3.Irreps([(mul, ir) for mul, ir in irreps_hidden if ir.l == 0])
    gated = o3.Irreps([(mul, ir) for mul, ir in irreps_hidden if ir.l > 0])
    gates = o3.Irreps([(gated.num_irreps, "0e")]) if gated.num_irreps else o3.Irreps("")
    return Gate(
        scalars,
        [torch.nn.functional.silu] * len(scalars),
        gates,
        [torch.sigmoid] * len(gates),
        gated,
    )


class _Convolution(nn.Module):
    """One gated tensor-product convolution layer with a linear self connection."""

    def __init__(
        self,
        irreps_in: o3.Irreps,
        irreps_sh: o3.Irreps,
        irreps_out: o3.Irreps,
        num_basis: int,
        radial_hidden: int,
        num_neighbors: float,
    ) -> None:
        super().__init__()
        self.irreps_in = irreps_in
        self.gate = _gate_for(irreps_out)
        self.irreps_out = self.gate.irreps_out
        self.num_neighbors = num_neighbors
        self._path_tables = {}  # the kernel's description of self.tp, per dtype (not saved)
        self.linear_in = o3.Linear(irreps_in, irreps_in)
        wanted = {ir for _, ir in self.gate.irreps_in}
        mid, instructions = [], []
        for i, (mul, ir_in) in enumerate(irreps_in):
            for j, (_, ir_sh) in enumerate(irreps_sh):
                for ir_out in ir_in * ir_sh:
                    if ir_out in wanted:
                        instructions.append((i, j, len(mid), "uvu", True))
                        mid.append((mul, ir_out))
        self.tp = o3.TensorProduct(
            irreps_in,
            irreps_sh,
            o3.Irreps(mid),
            instructions,
            shared_weights=False,
            internal_weights=False,
        )
        self.radial = FullyConnectedNet(
            [num_basis, radial_hidden, self.tp.weight_numel], torch.nn.functional.silu
        )
        self.linear_out = o3.Linear(self.tp.irreps_out.simplify(), self.gate.irreps_in)
        self.self_connection = o3.Linear(irreps_in, self.gate.irreps_in)

    def summed_messages(
        self, x: Tensor, src: Tensor, dst: Tensor, edge_sh: Tensor, weights: Tensor
    ) -> Tensor:
        """Each point's sum of its incoming edges' tensor-product messages, in torch (the
        path with gradients; :mod:`._conv_kernel` computes the same sums without)."""
        summed = x.new_zeros(x.shape[0], self.tp.irreps_out.dim)
        # edges in blocks: the product's per-edge intermediates of one block stay in cache
        for start in range(0, len(dst), EDGE_BLOCK):
            block = slice(start, start + EDGE_BLOCK)
            messages = self.tp(x[src[block]], edge_sh[block], weights[block])
            summed = summed.index_add(0, dst[block], messages)
        return summed

    def _path_table(self, dtype: torch.dtype):
        """The kernel's description of ``self.tp``, built once per dtype."""
        if dtype not in self._path_tables:
            self._path_tables[dtype] = conv_kernel.path_table(self.tp, dtype)
        return self._path_tables[dtype]

    def forward(
        self, features: Tensor, src: Tensor, dst: Tensor, edge_sh: Tensor, edge_basis: Tensor
    ) -> Tensor:
        x = self.linear_in(features)
        weights = self.radial(edge_basis)
        if conv_kernel.usable(x, weights, edge_sh):
            summed = conv_kernel.summed_messages(
                self.tp, x, src, dst, edge_sh, weights, self._path_table(x.dtype)
            )
        else:
            summed = self.summed_messages(x, src, dst, edge_sh, weights)
        summed = summed / self.num_neighbors**0.5
        return self.gate(self.linear_out(summed) + self.self_connection(features))


class EquivariantEncoder(nn.Module):
    """Per-point equivariant features of a coloured point cloud.

    Args:
        irreps_in: input feature irreps (colour: ``"3x0e"``).
        irreps_hidden: irreps of every hidden layer.
        irreps_out: irreps of the per-point output.
        lmax: highest spherical-harmonic degree of the edge kernels.
        radius_cm: radius of the graph, centimetres.
        num_layers: number of convolution layers.
        num_basis: radial bases ("smooth_finite") on [0, radius].
        radial_hidden: width of the radial MLP.
        num_neighbors: typical neighbour count, only a fixed normaliser.
    """

    def __init__(
        self,
        irreps_in: str | o3.Irreps,
        irreps_hidden: str | o3.Irreps,
        irreps_out: str | o3.Irreps,
        lmax: int,
        radius_cm: float,
        num_layers: int,
        num_basis: int,
        radial_hidden: int,
        num_neighbors: float,
    ) -> None:
        super().__init__()
        self.irreps_in = o3.Irreps(irreps_in)
        self.irreps_hidden = o3.Irreps(irreps_hidden)
        self.irreps_out = o3.Irreps(irreps_out)
        self.irreps_sh = o3.Irreps.spherical_harmonics(lmax)
        self.radius_cm = float(radius_cm)
        self.num_basis = num_basis
        layers, irreps = [], self.irreps_in
        for _ in range(num_layers):
            layer = _Convolution(
                irreps, self.irreps_sh, self.irreps_hidden, num_basis, radial_hidden, num_neighbors
            )
            layers.append(layer)
            irreps = layer.irreps_out
        self.layers = nn.ModuleList(layers)
        self.head = o3.Linear(irreps, self.irreps_out)

    def forward(self, points_cm: Tensor, features: Tensor) -> Tensor:
        """Encode one cloud.

        Args:
            points_cm: (N, 3) positions, centimetres.
            features: (N, irreps_in.dim) input features.

        Returns:
            (N, irreps_out.dim) per-point features.
        """
        dst, src = radius_graph(points_cm.detach(), self.radius_cm)
        not_self = dst != src
        dst, src = dst[not_self], src[not_self]
        vec = points_cm[src] - points_cm[dst]
        length = vec.norm(dim=-1)
        edge_sh = o3.spherical_harmonics(self.irreps_sh, vec, True, normalization="component")
        basis = soft_one_hot_linspace(
            length, 0.0, self.radius_cm, self.num_basis, basis="smooth_finite", cutoff=True
        )
        edge_basis = basis * (self.num_basis**0.5) * smooth_cutoff(length, self.radius_cm)[:, None]
        x = features
        for layer in self.layers:
            x = layer(x, src, dst, edge_sh, edge_basis)
        return self.head(x)
