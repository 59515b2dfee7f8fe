"""Imports e3nn without two start-up costs that edf_ros never uses (infer_node's goal is
to be ready in 5 s; these were 1.5-2 s of it). Imported first by :mod:`edf_ros.model`.

- ``e3nn.o3._wigner`` decorates a function with ``torch.compiler.disable`` as it is
  imported, and that decorator imports ``torch._dynamo``: 1.1-1.5 s on this machine, with
  nothing else of ours needing it. The decorator only keeps ``torch.compile`` from tracing
  the function, and nothing in edf_ros compiles with ``torch.compile``, so while e3nn is
  imported here the decorator returns the function as it is. Where e3nn was imported
  before this module, nothing changes.
- Every gate's ``normalize2mom`` estimates its activation's second moment from a million
  normal samples drawn with seed 0 (about 30 ms each; the mug's two models build 18 of
  them, all of SiLU or the sigmoid). The estimate is deterministic, so it is computed
  once per activation, moment, dtype and device: the constants are the same bits.
"""

from __future__ import annotations

import functools
import sys

import torch

__all__ = ["import_e3nn"]


def _no_compile_guard(fn=None, recursive=True, **options):
    """``torch.compiler.disable``'s signature, leaving the function untouched."""
    return fn if fn is not None else (lambda f: f)


def import_e3nn() -> None:
    """Import e3nn (idempotent) as the module docstring says."""
    if "e3nn.o3" not in sys.modules:
        disable = torch.compiler.disable
        torch.compiler.disable = _no_compile_guard
        try:
            import e3nn.o3  # noqa: F401
        finally:
            torch.compiler.disable = disable
    from e3nn.math import _normalize_activation

    if not hasattr(_normalize_activation.moment, "cache_info"):
        _normalize_activation.moment = functools.cache(_normalize_activation.moment)


import_e3nn()
