"""e3nn's unnormalized real spherical harmonics as one monomial expansion and a matmul.

``e3nn.o3.spherical_harmonics(..., normalize=False)`` returns homogeneous
polynomials of degree l. Its generated code concatenates many thin slices,
which dominates its cost for the tens of thousands of small inputs per
energy call here (about 1 ms for 9,000 vectors on one core). The same
polynomials are written once as ``monomials(x) @ C``; C is fitted to e3nn in
float64 at construction (exact: the fit residual is checked), so the
convention is e3nn's by construction.
"""

from __future__ import annotations

import itertools

import torch
from e3nn import o3
from torch import Tensor

__all__ = ["PolynomialHarmonics", "monomial_chains"]


def monomial_chains(num_variables: int, lmax: int) -> list[list[tuple[int, int]]]:
    """The monomials of degrees 1..lmax in ``num_variables`` variables, degree by degree, as
    (parent, variable) pairs: the i-th monomial of degree d is the ``parent``-th of degree
    d - 1 (parent 0 at degree 1: the constant) times that variable. Within a degree they
    follow ``itertools.combinations_with_replacement``."""
    chains, previous = [], [()]
    for d in range(1, lmax + 1):
        combos = list(itertools.combinations_with_replacement(range(num_variables), d))
        chains.append([(previous.index(c[:-1]), c[-1]) for c in combos])
        previous = combos
    return chains


class PolynomialHarmonics:
    """Unnormalized, component-normalized harmonics of degrees ``lmin..lmax``.

    Args:
        lmin: lowest degree (>= 0).
        lmax: highest degree.
    """

    def __init__(self, lmin: int, lmax: int) -> None:
        if not 0 <= lmin <= lmax:
            raise ValueError(f"need 0 <= lmin <= lmax, got {lmin}, {lmax}")
        self.irreps = o3.Irreps([(1, (d, (-1) ** d)) for d in range(lmin, lmax + 1)])
        self._terms = [
            combo
            for d in range(lmin, lmax + 1)
            for combo in itertools.combinations_with_replacement(range(3), d)
        ]
        # degree by degree: each degree-d monomial is a degree-(d-1) one times a coordinate
        self._chains = monomial_chains(3, lmax)  # as (parent, axis) ints
        self._by_degree: list[tuple[Tensor, Tensor]] = [
            (torch.tensor([p for p, _ in chain]), torch.tensor([a for _, a in chain]))
            for chain in self._chains
        ]
        self.lmin = lmin
        self._cast: dict = {}
        generator = torch.Generator().manual_seed(0)
        sample = torch.randn(256, 3, generator=generator, dtype=torch.float64)
        target = o3.spherical_harmonics(self.irreps, sample, False, normalization="component")
        basis = self._monomials_slow(sample)
        coefficients = torch.linalg.lstsq(basis, target).solution  # (T, dim)
        # the exact coefficients are sparse (degree-d monomials feed degree-d harmonics only,
        # and not all of them); the fit leaves ~1e-17 there, which would make every product
        # with them dense work
        self._coefficients = torch.where(coefficients.abs() < 1e-12, 0.0, coefficients)
        residual = (basis @ self._coefficients - target).abs().max()
        if residual > 1e-10:
            raise RuntimeError(f"harmonic fit is not exact (residual {residual:.2e})")

    def _monomials_slow(self, x: Tensor) -> Tensor:
        cols = []
        for combo in self._terms:
            value = torch.ones_like(x[..., 0])
            for axis in combo:
                value = value * x[..., axis]
            cols.append(value)
        return torch.stack(cols, dim=-1)

    def monomials(self, x: Tensor) -> Tensor:
        """(..., T) all monomials of degrees lmin..lmax, built degree by degree."""
        degree = torch.ones_like(x[..., :1])
        kept = [degree] if self.lmin == 0 else []
        for d, (parent, axis) in enumerate(self._by_degree, start=1):
            if parent.device != x.device:  # a no-op .to() still costs a dispatch per call
                parent, axis = parent.to(x.device), axis.to(x.device)
            degree = degree.index_select(-1, parent) * x.index_select(-1, axis)
            if d >= self.lmin:
                kept.append(degree)
        return torch.cat(kept, dim=-1)

    def monomial_rows(self, rows: Tensor) -> Tensor:
        """(T, P) the same monomials, of vectors given as rows (3, P): every monomial is
        then a product of two contiguous rows, several times cheaper than
        :meth:`monomials`' gathers along a last axis of 3 (the same products, so the same
        values bit for bit)."""
        degree = [torch.ones_like(rows[0])]
        kept = [degree[0]] if self.lmin == 0 else []
        for d, chain in enumerate(self._chains, start=1):
            degree = [degree[parent] * rows[axis] for parent, axis in chain]
            if d >= self.lmin:
                kept.extend(degree)
        return torch.stack(kept)

    def recursion(self) -> tuple[Tensor, Tensor]:
        """``(parent, axis)``, two (T,) int64 tensors: monomial t is monomial ``parent[t]``
        times coordinate ``axis[t]`` (parent -1: the coordinate itself), in the order of
        :meth:`monomials`; for the compiled field kernel, which needs ``lmin = 1``."""
        if self.lmin != 1:
            raise ValueError(f"the recursion starts at degree 1, not lmin = {self.lmin}")
        parent, axis = [], []
        previous_start = None  # index of the previous degree's first monomial
        for chain in self._chains:
            start = len(parent)
            for p, a in chain:
                parent.append(-1 if previous_start is None else previous_start + p)
                axis.append(a)
            previous_start = start
        return torch.tensor(parent), torch.tensor(axis)

    @property
    def coefficients(self) -> Tensor:
        """(T, irreps.dim) float64: harmonics = monomials(x) @ coefficients."""
        return self._coefficients

    def __call__(self, x: Tensor) -> Tensor:
        """Harmonics (..., irreps.dim) of vectors x (..., 3); equal to e3nn's."""
        key = (x.dtype, x.device)
        if key not in self._cast:  # cast once per (dtype, device), not per call
            self._cast[key] = self._coefficients.to(dtype=x.dtype, device=x.device)
        return self.monomials(x) @ self._cast[key]
