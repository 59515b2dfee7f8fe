"""The encoder convolution's summed messages as one compiled C++ pass (``_conv_messages.cpp``).

Encoding a scene is the larger part of a pick (a 1,500-point scene on 1.7 cm voxels has
about 30,000 edges; its second layer, 23 tensor-product paths, took 291 of the
encoder's 354 ms on one thread in torch). e3nn evaluates each path as einsums over
every edge's outer product of features and harmonics, a tensor per path and edge
block; the kernel builds each edge's small (d1 x d3) path matrix from the harmonics
once and applies it to every channel, adding the message straight into its
destination's row. The same sums as ``TensorProduct`` then ``index_add``, rounded
differently (tested against them in float64).

Used where nothing needs a gradient (every encoding at inference: the policy, the
sampler, the restarts' fits); training encodes with gradients and keeps e3nn's path.
Built like the field kernel, into ``<its build directory>/edf_conv_messages``;
``EDF_FIELD_KERNEL=torch`` turns both off.
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import torch
from e3nn import o3
from torch import Tensor

from edf_ros.model._field_kernel import (
    build_directory,
    kernel,
    kernel_enabled,
    load_extension,
    supports,
)

__all__ = ["conv_kernel", "load_kernels", "path_table", "summed_messages", "usable"]

_SOURCE = Path(__file__).with_name("_conv_messages.cpp")
_NAME = "edf_conv_messages"


def conv_kernel():
    """The compiled extension module, built on first use; None if it cannot be built."""
    return load_extension(_NAME, _SOURCE, "the encoder's convolution", _build_directory())


@functools.cache
def _build_directory() -> Path | None:
    """Its own folder beside the field kernel's (each build writes a build.ninja)."""
    directory = build_directory()
    if directory is None:
        return None
    directory = directory / _NAME
    directory.mkdir(exist_ok=True)
    return directory


def load_kernels() -> tuple:
    """Both compiled kernels (the field's and this one), built now if they must be (about
    30 s each, once per environment), so that no request waits for a build."""
    return kernel(), conv_kernel()


def usable(*tensors: Tensor) -> bool:
    """Whether the kernel may take these tensors: enabled, built, none needing a gradient,
    all on the CPU in float32 or float64."""
    if not kernel_enabled() or any(t.requires_grad for t in tensors):
        return False
    return all(supports(t) for t in tensors) and conv_kernel() is not None


def path_table(tp: o3.TensorProduct, dtype: torch.dtype) -> tuple[Tensor, Tensor, Tensor]:
    """``tp``'s weighted "uvu" paths for the kernel: (P, 9) int64 offsets (input,
    multiplicity, d1, harmonics, output, d3, weight, first and end coefficient), (K, 3)
    int64 (i, j, k) of each nonzero of the paths' Wigner 3j symbols, and (K,) their
    values times the path weight."""
    in1, in2, out = tp.irreps_in1, tp.irreps_in2, tp.irreps_out
    s1, s2, so = in1.slices(), in2.slices(), out.slices()
    rows, indices, values, weight = [], [], [], 0
    for ins in tp.instructions:
        if ins.connection_mode != "uvu" or not ins.has_weight:
            raise ValueError(f"the kernel takes weighted uvu paths, not {ins.connection_mode}")
        a, b, c = in1[ins.i_in1], in2[ins.i_in2], out[ins.i_out]
        w3j = o3.wigner_3j(a.ir.l, b.ir.l, c.ir.l, dtype=torch.float64)
        ijk = w3j.nonzero()
        first = sum(len(i) for i in indices)
        indices.append(ijk)
        values.append(ins.path_weight * w3j[tuple(ijk.t())])
        rows.append(
            [
                s1[ins.i_in1].start,
                a.mul,
                a.ir.dim,
                s2[ins.i_in2].start,
                so[ins.i_out].start,
                c.ir.dim,
                weight,
                first,
                first + len(ijk),
            ]
        )
        weight += a.mul  # uvu with a single second-input channel: one weight per u
    if weight != tp.weight_numel:
        raise ValueError("the product's weights are not one per channel and path")
    return (
        torch.tensor(rows, dtype=torch.long),
        torch.cat(indices).contiguous(),
        torch.cat(values).to(dtype).contiguous(),
    )


def summed_messages(
    tp: o3.TensorProduct,
    x: Tensor,
    src: Tensor,
    dst: Tensor,
    edge_sh: Tensor,
    weights: Tensor,
    table: tuple[Tensor, Tensor, Tensor],
) -> Tensor:
    """``sum over edges e into n of tp(x[src[e]], edge_sh[e], weights[e])`` for every
    point n: ``(N, tp.irreps_out.dim)``. ``dst`` must be sorted (radius_neighbors' order)."""
    if len(dst) and bool((dst[1:] < dst[:-1]).any()):
        raise ValueError("edges must be sorted by destination")
    pointers = torch.zeros(x.shape[0] + 1, dtype=torch.long)
    pointers[1:] = torch.cumsum(torch.bincount(dst, minlength=x.shape[0]), 0)
    paths, index, value = table
    return conv_kernel().conv_messages(
        x.contiguous(),
        src.contiguous(),
        pointers,
        edge_sh.contiguous(),
        weights.contiguous(),
        paths,
        index,
        value,
        tp.irreps_out.dim,
    )


def main() -> int:
    """``python -m edf_ros.model._conv_kernel``: build both kernels now (``make setup``)."""
    for name, module in zip(("field", "encoder convolution"), load_kernels(), strict=True):
        print(f"edf_ros {name} kernel: {module.__file__ if module else 'not built, torch path'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
