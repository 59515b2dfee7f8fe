"""The compiled field kernel against the torch path, and its equivariance (float64).

The kernel serves every field evaluation whose per-point features need no gradient
(sampling), so the energy's symmetries are checked again on that path.
"""

import dataclasses
import importlib.util
import warnings
from pathlib import Path

import pytest
import torch

from edf_ros.geometry import so3_exp
from edf_ros.model import _field_kernel as field_kernel
from edf_ros.model._neighbors import CellGrid

_HELPERS = Path(__file__).with_name("test_edf_model.py")
_spec = importlib.util.spec_from_file_location("edf_model_helpers", _HELPERS)
helpers = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(helpers)

F64 = torch.float64
MODELS = {
    "pick": lambda: helpers.small_config("pick"),
    "place": lambda: helpers.small_config("place"),
    "type0": lambda: helpers.small_config("place", descriptor="8x0e"),
    "no_directional": lambda: helpers.small_config(
        "place", key_field={"radius_cm": 1.5, "directional_channels": 0}
    ),
}


def frozen_scene(model, seed=5):
    scene, *_ = helpers.clouds(seed=seed)
    with torch.no_grad():
        return model.encode_scene_points(*scene).key


def positions_near_and_far(seed=7):
    g = torch.Generator().manual_seed(seed)
    near = helpers.ball(300, 0.04, g) * 100
    far = torch.tensor([[50.0, 0.0, 0.0], [0.0, -20.0, 30.0]], dtype=F64)
    return torch.cat((near, far))


def test_the_kernel_is_built():
    """`make setup` builds it; without it sampling silently runs at the torch path's speed."""
    assert field_kernel.kernel() is not None


@pytest.mark.parametrize("name", sorted(MODELS))
def test_kernel_field_and_its_gradient_equal_the_torch_path(name, monkeypatch):
    model = helpers.make_model(MODELS[name]())
    encoded = frozen_scene(model)
    positions = positions_near_and_far()

    def field_and_gradient(path):
        monkeypatch.setenv("EDF_FIELD_KERNEL", path)
        x = positions.clone().requires_grad_(True)
        phi = model.key_field(encoded, x)
        probe = torch.cos(torch.arange(phi.numel(), dtype=F64)).reshape(phi.shape)
        (grad,) = torch.autograd.grad((phi * probe).sum(), x)
        return phi.detach(), grad

    calls = []
    original = field_kernel.field_sums
    monkeypatch.setattr(field_kernel, "field_sums", lambda *a: calls.append(1) or original(*a))
    phi_torch, grad_torch = field_and_gradient("torch")
    assert not calls
    phi_kernel, grad_kernel = field_and_gradient("kernel")
    assert calls, "the kernel path was not taken"
    vacuum = model.key_field.vacuum_vector(F64)
    assert (phi_torch[:-2] - vacuum).abs().max() > 1e-3  # the near positions see points
    assert torch.equal(phi_kernel[-2:], vacuum.expand(2, -1))  # the far ones the vacuum
    helpers.assert_rel_close(phi_kernel, phi_torch, 1e-12)
    helpers.assert_rel_close(grad_kernel, grad_torch, 1e-12)
    assert grad_torch.abs().max() > 1e-3


@pytest.mark.parametrize("name", sorted(MODELS))
def test_kernel_energy_and_its_gradients_equal_the_torch_path(name, monkeypatch):
    """Sampling's whole energy is one compiled pass (field, rotated query descriptors,
    weighted mismatch); its gradients in the poses (through the Wigner matrices too), the
    query weights and the channel weights are the torch path's."""
    model = helpers.make_model(MODELS[name]())
    scene, grasp, poses, _ = helpers.clouds(seed=6)
    with torch.no_grad():
        scene_encoding = model.encode_scene_points(*scene)
        grasp_encoding = model.encode_grasp_points(*grasp)
    far = poses[:2].clone()
    far[:, :3, 3] += torch.tensor([2.0, 0.0, 0.0], dtype=F64)  # 2 m away: the vacuum only
    poses = torch.cat((poses, far))

    def energy_and_gradients(path):
        monkeypatch.setenv("EDF_FIELD_KERNEL", path)
        leaf = poses.clone().requires_grad_(True)
        weights = grasp_encoding.weights.clone().requires_grad_(True)
        grasp = dataclasses.replace(grasp_encoding, weights=weights)
        energy = model.energy(leaf, scene_encoding, grasp)
        probe = torch.linspace(0.5, 1.5, len(energy), dtype=F64)
        grads = torch.autograd.grad((energy * probe).sum(), (leaf, weights, model.channel_logits))
        return energy.detach(), *grads

    calls = []
    original = field_kernel.pose_energy
    monkeypatch.setattr(field_kernel, "pose_energy", lambda *a: calls.append(1) or original(*a))
    torch_path = energy_and_gradients("torch")
    assert not calls
    kernel_path = energy_and_gradients("kernel")
    assert calls, "the kernel path was not taken"
    for kernel_value, torch_value in zip(kernel_path, torch_path, strict=True):
        assert torch_value.abs().max() > 1e-3
        helpers.assert_rel_close(kernel_value, torch_value, 1e-12)
    assert kernel_path[0][:-2].std() > 1e-3
    assert torch.allclose(kernel_path[0][-2:], kernel_path[0][-1], rtol=0, atol=1e-12)


def test_training_loss_keeps_the_torch_path():
    """Encodings that carry parameter gradients (the loss) must reach the encoders."""
    model = helpers.make_model(MODELS["place"]())
    scene, grasp, poses, _ = helpers.clouds(seed=6)
    scene_encoding = model.encode_scene_points(*scene)
    grasp_encoding = model.encode_grasp_points(*grasp)
    posed = poses[:, None, :3, 3].expand(-1, len(grasp_encoding.weights), -1) * 100
    wigner = model.wigner.packed(poses[:, :3, :3])
    lam = model.channel_weights()
    assert (
        model.key_field.pose_energy(
            scene_encoding.key,
            posed,
            wigner,
            grasp_encoding.descriptors,
            grasp_encoding.weights,
            lam,
        )
        is None
    )
    energy = model.energy(poses, scene_encoding, grasp_encoding).sum()
    energy.backward()
    assert next(model.scene_encoder.parameters()).grad is not None


@pytest.mark.parametrize("name", ["pick", "place"])
def test_left_equivariance_on_the_kernel_path(name):
    model = helpers.make_model(MODELS[name]())
    scene, grasp, poses, delta = helpers.clouds(seed=3)
    with torch.no_grad():
        grasp_encoding = model.encode_grasp_points(*grasp)
        before = model.energy(poses, model.encode_scene_points(*scene), grasp_encoding)
        moved_scene = model.encode_scene_points(*helpers.moved(scene, delta))
        after = model.energy(delta @ poses, moved_scene, grasp_encoding)
    assert before.std() > 1e-3
    helpers.assert_rel_close(after, before, 1e-9)


def _shifted(poses, shift):
    moved = poses.clone()
    moved[:, :3, 3] = moved[:, :3, 3] + shift
    return moved


def _turned(poses, omega):
    turned = poses.clone()
    turned[:, :3, :3] = so3_exp(omega.expand(len(poses), 3)) @ poses[:, :3, :3]
    return turned


@pytest.mark.parametrize("motion", [_shifted, _turned], ids=["translation", "rotation"])
def test_kernel_pose_gradient_matches_finite_differences(motion):
    """The rotation's gradient runs through the kernel's Wigner-matrix gradient."""
    model = helpers.make_model(MODELS["place"]())
    scene, grasp, poses, _ = helpers.clouds(seed=4)
    with torch.no_grad():
        scene_encoding = model.encode_scene_points(*scene)
        grasp_encoding = model.encode_grasp_points(*grasp)

    def total(step):
        return model.energy(motion(poses, step), scene_encoding, grasp_encoding).sum()

    zero = torch.zeros(3, dtype=F64, requires_grad=True)
    (grad,) = torch.autograd.grad(total(zero), zero)
    step = 1e-6
    numeric = torch.stack(
        [(total(step * e) - total(-step * e)) / (2 * step) for e in torch.eye(3, dtype=F64)]
    ).detach()
    assert grad.abs().max() > 1e-2
    helpers.assert_rel_close(grad, numeric, 1e-6)


def test_kernel_refuses_what_it_cannot_differentiate_or_read():
    model = helpers.make_model(MODELS["place"]())
    scene, *_ = helpers.clouds(seed=5)
    live = model.encode_scene_points(*scene).key  # descriptors carry parameter gradients
    recursion = model.key_field._harmonics.recursion()
    x = torch.zeros(4, 3, dtype=F64)
    with pytest.raises(ValueError, match="positions only"):
        field_kernel.field_sums(x, live.grid, live.scalars, live.descriptors, recursion)
    frozen = frozen_scene(model)
    points = frozen.points_cm
    broken = CellGrid(points, frozen.grid.radius)
    broken.table = broken.table.clone()
    broken.table[-1, 0] = points.shape[0] + 5
    with pytest.raises(ValueError, match="outside the point set"):
        field_kernel.field_sums(x, broken, frozen.scalars, frozen.descriptors, recursion)
    module = field_kernel.kernel()
    grid = frozen.grid
    bad_rows = torch.full((4,), grid.table.shape[0], dtype=torch.long)
    with pytest.raises(RuntimeError, match="row out of range"):
        module.forward(
            x,
            bad_rows,
            grid.table,
            grid.points,
            frozen.scalars,
            frozen.descriptors,
            *recursion,
            grid.radius,
        )


def test_kernel_reads_an_empty_scene_as_the_vacuum():
    model = helpers.make_model(MODELS["place"]())
    with torch.no_grad():
        encoded = model.encode_scene_points(torch.zeros(0, 3, dtype=F64)).key
        phi = model.key_field(encoded, positions_near_and_far())
    assert torch.equal(phi, model.key_field.vacuum_vector(F64).expand_as(phi))


def test_kernel_takes_only_cpu_float32_and_float64():
    """Anything else (a GPU, half precision) stays on the torch path."""
    assert field_kernel.supports(torch.zeros(1, dtype=torch.float32))
    assert field_kernel.supports(torch.zeros(1, dtype=F64))
    assert not field_kernel.supports(torch.zeros(1, dtype=torch.float16))
    assert not field_kernel.supports(torch.zeros(1, device="meta"))


def test_without_a_compiler_the_field_warns_once_and_runs_on_the_torch_path(monkeypatch):
    from torch.utils import cpp_extension

    def fail(*args, **kwargs):
        raise RuntimeError("Error building extension 'edf_field_sums': g++ not found")

    monkeypatch.setattr(field_kernel, "_state", {})  # as in a fresh process
    monkeypatch.setattr(cpp_extension, "load", fail)
    model = helpers.make_model(MODELS["place"]())
    with pytest.warns(RuntimeWarning) as record:  # the encoder's radius graph asks first
        encoded = frozen_scene(model)  # and the encoder's kernel cannot be built either
    messages = [str(warning.message) for warning in record]
    assert any("encoder's convolution runs on its torch path" in m for m in messages)
    assert sum("g++ not found" in m and "descriptor field" in m for m in messages) == 1
    positions = positions_near_and_far()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # remembered: no second build, no second warning
        phi = model.key_field(encoded, positions)
    assert field_kernel.kernel() is None
    monkeypatch.setenv("EDF_FIELD_KERNEL", "torch")
    assert torch.equal(phi, model.key_field(encoded, positions))


def test_pose_energy_refuses_query_gradients_and_bad_layouts():
    model = helpers.make_model(MODELS["place"]())
    frozen = frozen_scene(model)
    field = model.key_field
    queries = 3
    x = torch.zeros(2 * queries, 3, dtype=F64)
    psi = torch.randn(queries, field.irreps_out.dim, dtype=F64)
    weights = torch.full((queries,), 1 / queries, dtype=F64)
    lam = torch.ones(field.irreps_out.dim, dtype=F64)
    wigner = model.wigner.packed(torch.eye(3, dtype=F64).expand(2, 3, 3))

    def call(psi=psi, wigner=wigner, blocks=field._blocks, x=x):
        return field_kernel.pose_energy(
            x,
            frozen.grid,
            frozen.scalars,
            frozen.descriptors,
            field._recursion,
            frozen.directional_compressed,
            frozen.vacuum,
            float(frozen.kappa),
            wigner,
            blocks,
            psi,
            weights,
            lam,
        )

    assert call().shape == (2,)
    with pytest.raises(ValueError, match="poses and weights only"):
        call(psi=psi.clone().requires_grad_(True))
    with pytest.raises(RuntimeError, match="lacks a degree"):
        call(wigner=wigner[:, :9].contiguous())
    with pytest.raises(RuntimeError, match="outside the descriptor"):
        call(blocks=field._blocks + torch.tensor([1, 0, 0]))
    with pytest.raises(RuntimeError, match="must cover the descriptor"):
        call(blocks=field._blocks[:-1].contiguous())
    with pytest.raises(RuntimeError, match="above the kernel's maximum"):
        call(blocks=torch.tensor([[0, 1, 6]]))
    with pytest.raises(RuntimeError, match="Q per pose"):
        call(x=x[:-1])


def test_kernel_cell_rows_equal_the_grids():
    """The kernel looks up each position's candidate row itself: the same rows, and row 0
    (no candidates) outside the grid and for non-finite positions."""
    frozen = frozen_scene(helpers.make_model(MODELS["place"]()))
    g = torch.Generator().manual_seed(8)
    positions = torch.cat(
        (
            helpers.ball(500, 0.05, g) * 100,
            torch.tensor([[1e4, 0.0, 0.0], [-1e4, -1e4, -1e4], [float("nan"), 0.0, 0.0]]),
        )
    )
    rows = field_kernel.cell_rows(frozen.grid, positions)
    expected = frozen.grid.cell_rows(positions[:-1])
    assert torch.equal(rows[:-1], expected)
    assert (expected[:500] > 0).any() and (rows[-3:] == 0).all()


@pytest.mark.parametrize("dtype", [torch.float32, F64])
def test_kernel_builds_the_grids_table(dtype, monkeypatch):
    """The compiled build gives the torch build's keys and table, element for element: on
    a scene-sized box (its counting sort), on a box with billions of cells (its sort),
    for several radii and cell sizes; the field's grids take it where it is built."""
    g = torch.Generator().manual_seed(9)
    scene = (helpers.ball(2000, 0.1, g) * 100).to(dtype)
    spread = (torch.rand(1500, 3, generator=g, dtype=F64) * 2000).to(dtype)
    for points, radius, fraction in (
        (scene, 2.5, 0.5),
        (scene, 5.0, 0.34),
        (scene, 4.0, 1.0),
        (spread, 2.5, 0.5),
    ):
        expected = CellGrid(points, radius, fraction)
        built = CellGrid(points, radius, fraction, build_table=field_kernel.cell_table)
        assert torch.equal(built.keys, expected.keys)
        assert torch.equal(built.table, expected.table)
        assert built.table.shape[1] == expected.max_candidates > 1
    assert int(CellGrid(spread, 2.5, 0.5).dims.prod()) > 2**23  # the sort's path was taken
    calls = []
    build = field_kernel.cell_table
    monkeypatch.setattr(field_kernel, "cell_table", lambda *a: calls.append(1) or build(*a))
    frozen = frozen_scene(helpers.make_model(MODELS["place"]()))
    grid = frozen.grid
    assert calls and torch.equal(grid.table, CellGrid(frozen.points_cm, grid.radius).table)


def test_kernel_radius_graph_equals_the_dense_one():
    """The encoder's radius graph through the grid: the dense cdist's pairs, in its order
    (sorted by destination, then source), for float32 and float64 and an empty cloud;
    the grid's own pairs agree too."""
    from edf_ros.geometry import radius_neighbors
    from edf_ros.model._encoder import radius_graph

    g = torch.Generator().manual_seed(10)
    for dtype in (torch.float32, F64):
        points = (helpers.ball(1500, 0.1, g) * 100).to(dtype)
        for radius in (2.0, 4.0):
            dense = radius_neighbors(points, points, radius)
            graph = radius_graph(points, radius)
            grid = CellGrid(points, radius)
            assert len(dense[0]) > 10 * len(points)
            for pairs in (graph, field_kernel.grid_pairs(grid, points), grid.pairs(points)):
                assert torch.equal(pairs[0], dense[0]) and torch.equal(pairs[1], dense[1])
    empty = radius_graph(torch.zeros(0, 3), 4.0)
    assert empty[0].shape == empty[1].shape == (0,)


def test_kernel_grid_pairs_refuses_bad_tables():
    grid = CellGrid(torch.rand(50, 3), 0.3)
    queries = torch.rand(10, 3)
    rows = field_kernel.cell_rows(grid, queries)
    call = field_kernel.kernel().grid_pairs
    with pytest.raises(RuntimeError, match="point indices"):
        call(queries, rows, grid.table + 1, grid.points, 0.3)
    with pytest.raises(RuntimeError, match="index the table"):
        call(queries, rows + grid.table.shape[0], grid.table, grid.points, 0.3)
    with pytest.raises(RuntimeError, match="one row per query"):
        call(queries, rows[:-1], grid.table, grid.points, 0.3)
