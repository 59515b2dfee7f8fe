"""The descriptor field's per-pair sums as one compiled C++ pass (``_field_sums.cpp``).

Sampling evaluates the key field at tens of thousands of positions per call. In torch
every neighbour pair's gathered rows, monomials and products become tensors of their
own (and their backward another set), so the field is bound by memory traffic and
per-op overhead, not arithmetic. The kernel loops over each position's pairs once and
keeps them in registers: the same sums, rounded differently (about 1e-7 relative in
float32, 1e-15 in float64; tested against the torch path).

It is used where no parameter needs a gradient (ranking, MH, Langevin, refinement,
training's negative chains); training's loss keeps the torch path, whose backward
reaches the encoders. It is built with torch's C++ extension tools on first use (about
30 s, needs a C++ compiler and ninja; ``make setup`` builds it) and cached. If it cannot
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

__all__ = ["build_directory", "field_sums", "kernel", "kernel_enabled", "supports"]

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
    if "module" in _state:
        return _state["module"]
    from torch.utils import cpp_extension

    directory = build_directory()
    try:
        module = cpp_extension.load(
            _NAME,
            [str(_SOURCE)],
            extra_cflags=["-O3", "-fopenmp"],  # at::parallel_for is OpenMP
            build_directory=None if directory is None else str(directory),
            verbose=False,
        )
    except (OSError, RuntimeError, ImportError) as error:  # no compiler, no ninja, ...
        warnings.warn(
            f"edf_ros: the field kernel could not be built ({error}); the descriptor field "
            "runs on its torch path (same values, slower)",
            RuntimeWarning,
            stacklevel=2,
        )
        module = None
    _state["module"] = module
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
    if not getattr(grid, "_kernel_checked", False):  # the kernel reads the table unchecked
        table = grid.table
        if table.numel() and (table.min() < 0 or table.max() > grid.num_points):
            raise ValueError("neighbour table holds indices outside the point set")
        grid._kernel_checked = True
    return _FieldSums.apply(
        positions.contiguous(),
        grid.cell_rows(positions),
        grid.table,
        grid.points,
        scalars.contiguous(),
        descriptors.contiguous(),
        recursion,
        grid.radius,
    )


def main() -> int:
    """``python -m edf_ros.model._field_kernel``: build the kernel now (``make setup``)."""
    module = kernel()  # warns if it cannot be built: the torch path still works
    print(f"edf_ros field kernel: {module.__file__ if module else 'not built, torch path'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
