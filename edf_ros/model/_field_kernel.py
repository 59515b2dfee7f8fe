"""The descriptor field's per-pair sums as one compiled C++ pass (``_field_sums.cpp``).

Sampling evaluates the key field at tens of thousands of positions per call. In torch
every neighbour pair's gathered rows, monomials and products become tensors of their
own (and their backward another set), so the field is bound by memory traffic and
per-op overhead, not arithmetic. The kernel loops over each position's pairs once and
keeps them in registers: the same sums, rounded differently (about 1e-7 relative in
float32, 1e-15 in float64; tested against the torch path).

It is used where no parameter needs a gradient (ranking, MH, Langevin, refinement,
training's negative chains); training's loss keeps the torch path, whose backward
reaches the encoders. ``pose_energy`` goes further: the whole energy of a batch of
poses (grid lookup, field, rotated query descriptors, weighted mismatch) and its
gradients in the poses' positions and Wigner matrices, in the query weights and in the
channel weights, in one pass, so a sampling step holds no (positions x descriptor)
tensor. Work is handed to the threads in small chunks as they come free: on a shared
machine one core is often slower, and an even split waits for it (place energy with
its gradient for 1,000 poses, one process each: 18-32 ms over nine with an even split,
19-21 ms over six with chunks).

Two smaller passes serve the neighbour grids (``cell_table``: a :class:`CellGrid`'s table;
``grid_pairs``: its exact pairs, the encoders' radius graph): the same tables and pairs as
their torch versions, element for element.

The kernel is built with torch's C++ extension tools on first use (about 30 s, needs a
C++ compiler and ninja; ``make setup`` builds it) and cached. If it cannot
be built, the field warns once and stays on the torch path. ``EDF_FIELD_KERNEL=torch``
forces the torch path (to compare, or on a machine without a compiler).
"""

from __future__ import annotations

import os
import sys
import warnings
from pathlib import Path

import torch
from torch import Tensor

from edf_ros.model._neighbors import CellGrid

__all__ = [
    "build_directory",
    "cell_rows",
    "cell_table",
    "compressed",
    "field_sums",
    "grid_pairs",
    "kernel",
    "kernel_enabled",
    "load_extension",
    "pose_energy",
    "supports",
]

KERNEL_ENV = "EDF_FIELD_KERNEL"
_SOURCE = Path(__file__).with_name("_field_sums.cpp")
_NAME = "edf_field_sums"
_state: dict = {}


def kernel_enabled() -> bool:
    """Whether the field should use the compiled kernel (``EDF_FIELD_KERNEL`` is not
    ``torch``)."""
    return os.environ.get(KERNEL_ENV, "").strip().lower() != "torch"


def supports(tensor: Tensor) -> bool:
    """Whether the kernel can take the field's tensors: on the CPU, float32 or float64."""
    return tensor.device.type == "cpu" and tensor.dtype in (torch.float32, torch.float64)


def build_directory() -> Path | None:
    """Where the kernel is built: inside the Python environment (a fresh venv builds its
    own), or torch's per-user cache where that is not writable."""
    directory = Path(sys.prefix) / "share" / "edf_ros" / "torch_extensions"
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    return directory if os.access(directory, os.W_OK) else None


def kernel():
    """The compiled extension module, built on first use; None if it cannot be built
    (a warning says why, once per process)."""
    return load_extension(_NAME, _SOURCE, "the descriptor field", build_directory())


def load_extension(name: str, source: Path, user: str, directory: Path | None):
    """Extension ``name`` built from ``source`` into ``directory`` (torch's cache if None),
    once per process; None, with one warning that ``user`` stays on its torch path, if
    it cannot be built."""
    if name in _state:
        return _state[name]
    from torch.utils import cpp_extension

    try:
        module = cpp_extension.load(
            name,
            [str(source)],
            # OpenMP for the threads; unrolling made #4's place benchmark about 4% faster
            # with the same values bit for bit (it does not reassociate)
            extra_cflags=["-O3", "-fopenmp", "-funroll-loops"],
            build_directory=None if directory is None else str(directory),
            verbose=False,
        )
    except (OSError, RuntimeError, ImportError) as error:  # no compiler, no ninja, ...
        warnings.warn(
            f"edf_ros: the kernel {name} could not be built ({error}); {user} runs on its "
            "torch path (same values, slower)",
            RuntimeWarning,
            stacklevel=3,
        )
        module = None
    _state[name] = module
    return module


class _FieldSums(torch.autograd.Function):
    """(total, numerator, directional) of the positions, differentiable in them only."""

    @staticmethod
    def forward(ctx, positions, rows, table, points, scalars, descriptors, recursion, radius):
        ctx.save_for_backward(positions, rows, table, points, scalars, descriptors)
        ctx.recursion, ctx.radius = recursion, radius
        return tuple(
            kernel().forward(
                positions, rows, table, points, scalars, descriptors, *recursion, radius
            )
        )

    @staticmethod
    def backward(ctx, grad_total, grad_numerator, grad_directional):
        inputs = ctx.saved_tensors
        grad = kernel().backward(
            grad_total, grad_numerator, grad_directional, *inputs, *ctx.recursion, ctx.radius
        )
        return grad, None, None, None, None, None, None, None


def field_sums(
    positions: Tensor,
    grid: CellGrid,
    scalars: Tensor,
    descriptors: Tensor,
    recursion: tuple[Tensor, Tensor],
) -> tuple[Tensor, Tensor, Tensor]:
    """Per-position sums over the points within ``grid.radius`` (see ``_field_sums.cpp``).

    Args:
        positions: (M, 3) positions, the grid's unit; the only input with a gradient.
        grid: the neighbour grid over the N points.
        scalars: (N, 1 + C) per-point weight a_j, then C directional scalars g_j.
        descriptors: (N, D) per-point descriptors f_j.
        recursion: (T,) int64 parent (-1 for degree 1) and (T,) axis of each monomial
            (:meth:`PolynomialHarmonics.recursion`; empty for no directional channels).

    Returns:
        ``(total (M,), numerator (M, D), directional (M, C * T))``: sum_j w_j,
        sum_j w_j f_j and sum_j w_j g_jc m_t(o_j), with o_j = (x - p_j) / radius.
    """
    if scalars.requires_grad or descriptors.requires_grad:
        raise ValueError("field_sums differentiates the positions only (use the torch path)")
    _check_table(grid)
    return _FieldSums.apply(
        positions.contiguous(),
        cell_rows(grid, positions),
        grid.table,
        grid.points,
        scalars.contiguous(),
        descriptors.contiguous(),
        recursion,
        grid.radius,
    )


class _PoseEnergy(torch.autograd.Function):
    """E_b = sum_k w_k sum_d lambda_d (phi(x_bk)_d - (D(R_b) psi_k)_d)^2, differentiable in
    the positions, the Wigner matrices, the query weights and lambda. The kernel returns
    the gradients of each E_b with E (one scalar per pose, so the backward only scales
    them), and each query point's term, from which the query weights' gradient follows."""

    @staticmethod
    def forward(ctx, positions, wigner, weights, channel_weights, field, fixed):
        need = ctx.needs_input_grad
        energy, per_query, grad_positions, grad_wigner, grad_lambda = kernel().pose_energy(
            positions, *field, wigner, *fixed, weights, channel_weights, need[0], need[1], need[3]
        )
        ctx.save_for_backward(per_query, grad_positions, grad_wigner, grad_lambda)
        return energy

    @staticmethod
    def backward(ctx, grad_energy):
        per_query, grad_positions, grad_wigner, grad_lambda = ctx.saved_tensors
        need = ctx.needs_input_grad
        scale = grad_energy[:, None]
        per_pose = per_query.reshape(len(grad_energy), -1)  # (B, Q)
        return (
            (grad_positions.reshape(len(grad_energy), -1) * scale).reshape(-1, 3)
            if need[0]
            else None,
            grad_wigner * scale if need[1] else None,
            (per_pose * scale).sum(0) if need[2] else None,
            (grad_lambda * scale).sum(0) if need[3] else None,
            None,
            None,
        )


def pose_energy(
    positions: Tensor,
    grid: CellGrid,
    scalars: Tensor,
    descriptors: Tensor,
    recursion: tuple[Tensor, Tensor],
    directional: tuple[Tensor, ...],
    vacuum: Tensor,
    kappa: float,
    wigner: Tensor,
    blocks: Tensor,
    query_descriptors: Tensor,
    query_weights: Tensor,
    channel_weights: Tensor,
) -> Tensor:
    """The EDF energy of B poses with Q query points each, in one pass (see the .cpp).

    The field is phi = (sum_j w_j f_j + vacuum + directional @ directional_matrix) /
    (sum_j w_j + kappa), with the sums of :func:`field_sums`.

    Args:
        positions: (B * Q, 3) posed query points, pose-major, the grid's unit.
        grid, scalars, descriptors, recursion: as for :func:`field_sums`.
        directional: :func:`compressed` of the (C * T, D) directional matrix ((0, D)
            without directional channels).
        vacuum: (D,) kappa times the vacuum descriptor.
        kappa: the vacuum's weight.
        wigner: (B, W) each pose's D^1, D^2, ... D^lmax, row-major, concatenated.
        blocks: (n, 3) int64 start column, multiplicity and degree of each irrep block.
        query_descriptors: (Q, D) psi_k, gripper frame.
        query_weights: (Q,) w_k (the temperature divided in).
        channel_weights: (D,) lambda per component.

    Returns:
        (B,) energies; differentiable in ``positions``, ``wigner``, ``query_weights`` and
        ``channel_weights`` (the point features and ``query_descriptors`` must not need
        gradients: training's loss takes the torch path).
    """
    for tensor in (scalars, descriptors, *directional, vacuum, query_descriptors):
        if tensor.requires_grad:
            raise ValueError("pose_energy differentiates poses and weights only (torch path)")
    _check_table(grid)
    field = (
        cell_rows(grid, positions),
        grid.table,
        grid.points,
        scalars.contiguous(),
        descriptors.contiguous(),
        *recursion,
        grid.radius,
        *directional,
        vacuum.contiguous(),
        float(kappa),
    )
    return _PoseEnergy.apply(
        positions.contiguous(),
        wigner.contiguous(),
        query_weights.contiguous(),
        channel_weights.contiguous(),
        field,
        (blocks, query_descriptors.contiguous()),
    )


def cell_rows(grid: CellGrid, positions: Tensor) -> Tensor:
    """:meth:`CellGrid.cell_rows` in one compiled pass (the same rows)."""
    return kernel().cell_rows(
        positions.detach().contiguous(),
        grid.keys,
        grid.origin.to(positions.dtype).contiguous(),
        grid.dims,
        grid.cell,
    )


def cell_table(points, origin, dims, cell, reach, radius) -> tuple[Tensor, Tensor]:
    """:class:`CellGrid`'s occupied keys and candidate table in one compiled pass (the
    same keys and rows; its ``build_table``)."""
    keys, table = kernel().cell_table(points, origin, dims, cell, reach, radius)
    return keys, table


def grid_pairs(grid: CellGrid, queries: Tensor) -> tuple[Tensor, Tensor]:
    """:meth:`CellGrid.pairs` in one compiled pass: the same pairs, in the same order."""
    queries = queries.detach().contiguous()
    rows = cell_rows(grid, queries)
    query_index, point_index = kernel().grid_pairs(
        queries, rows, grid.table, grid.points, grid.radius
    )
    return query_index, point_index


def compressed(matrix: Tensor) -> tuple[Tensor, ...]:
    """A (R, D) matrix's nonzeros by row (for the kernel's gradient) and by column (for
    its field), each as pointers, indices and values, so that both sums gather. The
    directional matrix is sparse: degree-l monomials feed type-l columns only (188 of
    2,812 entries in the place model; read dense, an earlier per-position version of the
    pass over #4's 1,000 poses took 20.6 ms instead of 14.6)."""
    return (*_sparse_rows(matrix), *_sparse_rows(matrix.t()))


def _sparse_rows(matrix: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """A dense (R, D) matrix's nonzeros in compressed sparse rows: row pointers (R + 1,),
    columns and values (row-major order)."""
    rows, cols = matrix.nonzero(as_tuple=True)
    pointers = torch.zeros(matrix.shape[0] + 1, dtype=torch.long, device=matrix.device)
    pointers[1:] = torch.cumsum(torch.bincount(rows, minlength=matrix.shape[0]), 0)
    return pointers, cols, matrix[rows, cols].contiguous()


def _check_table(grid: CellGrid) -> None:
    """The kernel reads the neighbour table unchecked: check its entries once per grid."""
    if not getattr(grid, "_kernel_checked", False):
        table = grid.table
        if table.numel() and (table.min() < 0 or table.max() > grid.num_points):
            raise ValueError("neighbour table holds indices outside the point set")
        grid._kernel_checked = True


def main() -> int:
    """``python -m edf_ros.model._field_kernel``: build the kernel now (``make setup``)."""
    module = kernel()  # warns if it cannot be built: the torch path still works
    print(f"edf_ros field kernel: {module.__file__ if module else 'not built, torch path'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
