"""Fixed-radius neighbours of many query positions against one point set.

The key field is evaluated at (poses x query points), tens of thousands of
positions per call, against a few thousand scene points. A dense ``cdist``
costs M x N; instead the points are bucketed once per observation into cubic
cells of edge ``h`` (a fraction of the radius), and every cell that any
point can reach stores the padded list of points within ``radius`` of the
cell's box: a superset of the true neighbours of any position in the cell.
A lookup is then a hash (sorted keys + ``searchsorted``), one gather of at
most ``max_candidates`` indices per query and an exact distance test, so the
result is exactly the set of points closer than ``radius``: the grid never
changes the field's value, only the work done, and so cannot break
equivariance.
"""

from __future__ import annotations

import functools
import math

import torch
from torch import Tensor

__all__ = ["CellGrid"]


class CellGrid:
    """Candidate lists per occupied cell, built once per point set.

    Args:
        points: (N, 3) positions (any unit; ``radius`` in the same unit).
        radius: neighbour radius, > 0.
        cell_fraction: cell edge as a fraction of ``radius``; smaller means
            tighter candidate lists but more cells.
        build_table: optional ``(points, origin, dims, cell, reach, radius) -> (keys,
            table)`` that builds the same keys and table as the torch code below (the
            field kernel's ``cell_table``, several times faster).
    """

    def __init__(
        self, points: Tensor, radius: float, cell_fraction: float = 0.5, build_table=None
    ) -> None:
        if not radius > 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        if not 0 < cell_fraction <= 1:
            raise ValueError(f"cell_fraction must be in (0, 1], got {cell_fraction}")
        points = points.detach()
        self._padded = torch.cat((points, torch.full_like(points[:1], float("inf"))))
        self.radius = float(radius)
        self.num_points = points.shape[0]
        self.cell = self.radius * cell_fraction
        device = points.device
        if self.num_points == 0:
            self.origin = torch.zeros(3, dtype=points.dtype, device=device)
            self.dims = torch.ones(3, dtype=torch.long, device=device)
            self.keys = torch.zeros(0, dtype=torch.long, device=device)
            self.table = torch.zeros(1, 0, dtype=torch.long, device=device)
            return
        reach = math.ceil(self.radius / self.cell)
        self.origin = points.min(0).values - (reach + 1) * self.cell
        extent = points.max(0).values - self.origin
        self.dims = torch.floor(extent / self.cell).long() + reach + 2
        if build_table is not None:
            self.keys, self.table = build_table(
                points.contiguous(), self.origin, self.dims, self.cell, reach, self.radius
            )
            return
        home = torch.floor((points - self.origin) / self.cell).long()
        span = torch.arange(-reach, reach + 1, device=device)
        offsets = torch.cartesian_prod(span, span, span)  # (S, 3)
        cells = home[:, None, :] + offsets[None]  # (N, S, 3)
        # distance from each point to each candidate cell's box
        low = self.origin + cells.to(points.dtype) * self.cell
        gap = torch.clamp(
            torch.maximum(low - points[:, None], points[:, None] - low - self.cell), 0
        )
        reachable = gap.square().sum(-1) < (self.radius * (1 + 1e-6)) ** 2
        point_idx, slot = reachable.nonzero(as_tuple=True)
        keys = self._key(cells[point_idx, slot])
        keys, order = torch.sort(keys, stable=True)
        point_idx = point_idx[order]
        self.keys, counts = torch.unique_consecutive(keys, return_counts=True)
        starts = torch.cumsum(counts, 0) - counts
        row = torch.repeat_interleave(torch.arange(len(counts), device=device), counts)
        col = torch.arange(len(keys), device=device) - starts[row]
        # row 0 is the empty row for positions outside every reachable cell
        self.table = torch.full(
            (len(counts) + 1, int(counts.max())), self.num_points, dtype=torch.long, device=device
        )
        self.table[row + 1, col] = point_idx

    @functools.cached_property
    def table_xyz(self) -> Tensor:
        """(rows, 3, C) the candidates' positions, row by row, for :meth:`pairs`: a lookup
        copies contiguous blocks instead of gathering points one by one (the largest single
        cost of an energy call on the torch path), and the distance test sums three
        contiguous slabs. Built on first use: the compiled kernels read ``table`` and
        ``points`` instead (on a three-grid scene it is 15 MB)."""
        return self._padded[self.table].transpose(1, 2).contiguous()

    @property
    def points(self) -> Tensor:
        """(N, 3) the points, contiguous (a view of the padded copy)."""
        return self._padded[: self.num_points]

    @property
    def max_candidates(self) -> int:
        """Length of the longest candidate list (the per-query gather width)."""
        return self.table.shape[1]

    def _key(self, cells: Tensor) -> Tensor:
        return (cells[..., 0] * self.dims[1] + cells[..., 1]) * self.dims[2] + cells[..., 2]

    def cell_rows(self, queries: Tensor) -> Tensor:
        """(M,) table row of each query's cell (0, the empty row, outside all cells)."""
        queries = queries.detach()
        cells = torch.floor((queries - self.origin) / self.cell).long()
        inside = ((cells >= 0) & (cells < self.dims)).all(-1)
        keys = self._key(cells.clamp_min(0))
        pos = torch.searchsorted(self.keys, keys).clamp_max(max(len(self.keys) - 1, 0))
        found = inside & (self.keys[pos] == keys) if len(self.keys) else inside & False
        return torch.where(found, pos + 1, 0)

    def candidates(self, queries: Tensor) -> Tensor:
        """Padded candidate point indices (M, max_candidates); padding is ``num_points``."""
        return self.table[self.cell_rows(queries)]

    def pairs(self, queries: Tensor) -> tuple[Tensor, Tensor]:
        """All (query, point) index pairs with distance strictly below the radius.

        Args:
            queries: (M, 3) positions.

        Returns:
            ``(query_index, point_index)``, two (E,) int64 tensors sorted by query.
        """
        with torch.no_grad():
            rows = self.cell_rows(queries)
            active = rows.nonzero()[:, 0]  # queries in a reachable cell; the rest have none
            rows = rows[active]
            # padding sits at infinity, so the distance test rejects it
            d = self.table_xyz[rows] - queries.detach()[active, :, None]  # (A, 3, C)
            d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
            local, slot = (d2 < self.radius**2).nonzero(as_tuple=True)
            return active[local], self.table[rows[local], slot]
