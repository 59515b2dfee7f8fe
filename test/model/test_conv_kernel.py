"""The compiled encoder convolution against e3nn's path, and its equivariance (float64).

The kernel serves every encoding that needs no gradient (all of inference), so the
encoder's symmetry is checked again on that path.
"""

import pytest
import torch
from e3nn import o3

from edf_ros.geometry import random_rotation
from edf_ros.model import EquivariantEncoder, _conv_kernel, _field_kernel

F64 = torch.float64


def encoder(irreps_hidden="10x0e+10x1o+5x2e+3x3o", irreps_out="6x0e+4x1o+2x2e+2x3o", lmax=3):
    """The shipped scene encoder's shape (config/model.yaml ``pick``), built in float64 so
    e3nn's constants carry float64 precision."""
    torch.manual_seed(3)
    previous = torch.get_default_dtype()
    torch.set_default_dtype(F64)
    try:
        return EquivariantEncoder("4x0e", irreps_hidden, irreps_out, lmax, 4.0, 2, 10, 32, 15.0)
    finally:
        torch.set_default_dtype(previous)


def cloud(n=300, seed=0):
    g = torch.Generator().manual_seed(seed)
    points = torch.rand(n, 3, generator=g, dtype=F64) * 12  # cm: about 20 neighbours each
    colour = torch.rand(n, 3, generator=g, dtype=F64)
    return points, torch.cat((torch.ones(n, 1, dtype=F64), colour), 1)


def encode(model, points, features, path, monkeypatch):
    """The encoding on the kernel (``path`` '') or on e3nn's path ('torch'), checking that
    the kernel served every layer exactly when asked to."""
    monkeypatch.setenv(_field_kernel.KERNEL_ENV, path)
    calls = []
    original = _conv_kernel.summed_messages
    monkeypatch.setattr(
        _conv_kernel, "summed_messages", lambda *a: calls.append(1) or original(*a)
    )
    try:
        with torch.no_grad():
            out = model(points, features)
    finally:
        monkeypatch.setattr(_conv_kernel, "summed_messages", original)
    assert len(calls) == (len(model.layers) if path == "" else 0)
    return out


def test_the_kernel_is_built():
    """`make setup` builds it; without it every encoding runs at e3nn's speed."""
    assert _conv_kernel.conv_kernel() is not None


@pytest.mark.parametrize(
    "shape",
    [
        {},  # the shipped scene encoder
        {"irreps_hidden": "4x0e+3x1o+2x2e+1x3o", "irreps_out": "3x0e+2x1o", "lmax": 2},
        {"irreps_hidden": "5x0e+2x1e+2x2o", "irreps_out": "2x0e+1x1e", "lmax": 1},
    ],
)
def test_kernel_encoding_equals_e3nns(shape, monkeypatch):
    model = encoder(**shape)
    points, features = cloud()
    kernel = encode(model, points, features, "", monkeypatch)
    torch_path = encode(model, points, features, "torch", monkeypatch)
    assert kernel.abs().max() > 0.1
    torch.testing.assert_close(kernel, torch_path, rtol=1e-12, atol=1e-12)


def test_kernel_encoding_is_rotation_equivariant(monkeypatch):
    model = encoder()
    points, features = cloud(seed=1)
    R = random_rotation(1, torch.Generator().manual_seed(4), dtype=F64)[0]
    D = model.irreps_out.D_from_matrix(R)
    moved = encode(model, points @ R.T, features, "", monkeypatch)
    still = encode(model, points, features, "", monkeypatch)
    # D_from_matrix goes through Euler angles, itself only ~1e-7 accurate
    torch.testing.assert_close(moved, still @ D.T, rtol=1e-6, atol=1e-6)


def test_gradients_take_e3nns_path(monkeypatch):
    """Training's loss needs the encoder's gradient: with one needed the kernel steps aside."""
    model = encoder()
    points, features = cloud(n=80, seed=2)
    calls = []
    original = _conv_kernel.summed_messages
    monkeypatch.setattr(
        _conv_kernel, "summed_messages", lambda *a: calls.append(1) or original(*a)
    )
    out = model(points, features)
    assert out.requires_grad and not calls
    with torch.no_grad():
        model(points, features)
    assert len(calls) == len(model.layers)


def test_the_kernel_refuses_unsorted_edges_and_other_products():
    model = encoder()
    layer = model.layers[1]
    points, features = cloud(n=40)
    x = layer.linear_in(torch.rand(40, layer.irreps_in.dim, dtype=F64)).detach()
    edge_sh = torch.rand(3, layer.tp.irreps_in2.dim, dtype=F64)
    weights = torch.rand(3, layer.tp.weight_numel, dtype=F64)
    table = _conv_kernel.path_table(layer.tp, F64)
    src, dst = torch.tensor([0, 1, 2]), torch.tensor([5, 3, 4])
    with pytest.raises(ValueError, match="sorted"):
        _conv_kernel.summed_messages(layer.tp, x, src, dst, edge_sh, weights, table)
    with pytest.raises(RuntimeError, match="src out of range"):
        _conv_kernel.summed_messages(
            layer.tp, x, torch.tensor([0, 1, 99]), dst.sort().values, edge_sh, weights, table
        )
    full = o3.FullyConnectedTensorProduct("2x0e", "1x1o", "2x1o")
    with pytest.raises(ValueError, match="uvu"):
        _conv_kernel.path_table(full, F64)


def test_without_a_compiler_the_encoder_warns_once_and_runs_on_e3nns_path(monkeypatch):
    from torch.utils import cpp_extension

    def fail(*args, **kwargs):
        raise RuntimeError("Error building extension 'edf_conv_messages': g++ not found")

    monkeypatch.setattr(_field_kernel, "_state", {})  # as in a fresh process
    monkeypatch.setattr(cpp_extension, "load", fail)
    model = encoder()
    points, features = cloud(n=60)
    with pytest.warns(RuntimeWarning, match="g\\+\\+ not found"), torch.no_grad():
        out = model(points, features)
    assert _conv_kernel.conv_kernel() is None  # remembered: no second build
    torch.testing.assert_close(out, encode(model, points, features, "torch", monkeypatch))
