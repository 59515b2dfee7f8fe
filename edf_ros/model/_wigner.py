"""Real Wigner D-matrices as polynomials in the rotation matrix.

``e3nn.o3.Irreps.D_from_matrix`` goes through Euler angles: its gradient is
singular at the identity (gimbal lock), exactly where Langevin chains end up,
and in float64 it is only accurate to about 1e-7. Here ``D^1 = R`` (e3nn 0.6
orders l = 1 components as x, y, z) and ``D^l`` is built from ``D^(l-1)`` and
``D^1`` with the Clebsch-Gordan coefficients ``C`` of ``(l-1) x 1 -> l``:
``D^l = (2l + 1) C^T (D^(l-1) kron D^1) C``. Every entry is a polynomial of
degree l in R, so it is exact to rounding and smooth everywhere.
"""

from __future__ import annotations

import torch
from e3nn import o3
from torch import Tensor, nn

__all__ = ["WignerD", "rotate_irreps"]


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
        # would keep float32 rounding; these are cast per call instead (tiny).
        self._cg = {
            l: o3.wigner_3j(l - 1, 1, l, dtype=torch.float64) * (2 * l + 1) ** 0.5
            for l in range(2, lmax + 1)  # noqa: E741
        }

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
        for l in range(2, self.lmax + 1):  # noqa: E741
            cg = self._cg[l].to(dtype=rotation.dtype, device=rotation.device)
            # (2l+1) * C_ijk D_ia R_jb C_abn, split into two cheap contractions
            left = torch.einsum("ijk,...ia,...jb->...kab", cg, out[l - 1], rotation)
            out.append(torch.einsum("...kab,abn->...kn", left, cg))
        return out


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
