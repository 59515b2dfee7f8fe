"""Configuration dataclasses of the EDF model (loaded with :mod:`edf_ros.config`)."""

from __future__ import annotations

from dataclasses import dataclass, field

from e3nn import o3

__all__ = ["EDFConfig", "EncoderConfig", "FieldConfig"]

QUERY_MODES = ("pick", "place")


def _irreps(value: str, name: str) -> o3.Irreps:
    try:
        irreps = o3.Irreps(value)
    except (ValueError, AssertionError, TypeError) as error:
        raise ValueError(f"{name}: not an irreps string: {value!r} ({error})") from None
    if irreps.dim == 0:
        raise ValueError(f"{name}: irreps {value!r} are empty")
    return irreps


@dataclass
class EncoderConfig:
    """The equivariant point-cloud encoder (one per cloud kind: scene, grasp)."""

    irreps_hidden: str = "10x0e+10x1o+5x2e+3x3o"
    """Irreps of every hidden layer (e3nn string)."""
    lmax: int = 3
    """Highest spherical-harmonic degree of the convolution kernels."""
    radius_cm: float = 4.0
    """Radius of the graph, centimetres: edges longer than this do not exist."""
    num_layers: int = 2
    """Number of tensor-product convolution layers."""
    num_basis: int = 10
    """Number of smooth finite-support radial bases on [0, radius_cm]."""
    radial_hidden: int = 32
    """Width of the radial MLP that maps the bases to per-edge weights."""
    num_neighbors: float = 15.0
    """Typical neighbour count; messages are summed and divided by its square root."""

    def __post_init__(self) -> None:
        hidden = _irreps(self.irreps_hidden, "irreps_hidden")
        if not 0 <= self.lmax <= 6:
            raise ValueError(f"lmax must be in [0, 6], got {self.lmax}")
        if hidden.lmax > 2 * self.lmax and self.num_layers > 0:
            raise ValueError(
                f"irreps_hidden has l={hidden.lmax}, unreachable with lmax={self.lmax}"
            )
        if not self.radius_cm > 0:
            raise ValueError(f"radius_cm must be > 0, got {self.radius_cm}")
        if self.num_layers < 1:
            raise ValueError(f"num_layers must be >= 1, got {self.num_layers}")
        if self.num_basis < 2 or self.radial_hidden < 1:
            raise ValueError("num_basis must be >= 2 and radial_hidden >= 1")
        if not self.num_neighbors > 0:
            raise ValueError(f"num_neighbors must be > 0, got {self.num_neighbors}")


@dataclass
class FieldConfig:
    """A descriptor field read out of per-point features at arbitrary positions."""

    radius_cm: float = 2.5
    """Support radius, centimetres: beyond it from every point the field is the vacuum."""
    directional_channels: int = 2
    """Scalar channels per point multiplied by the spherical harmonics of (x - p_j), so
    type-l descriptors can depend on where x lies relative to the points; 0 disables."""
    cell_fraction: float = 0.5
    """Neighbour-grid cell edge as a fraction of radius_cm (speed only, never the value)."""

    def __post_init__(self) -> None:
        if not self.radius_cm > 0:
            raise ValueError(f"radius_cm must be > 0, got {self.radius_cm}")
        if self.directional_channels < 0:
            raise ValueError(f"directional_channels must be >= 0, got {self.directional_channels}")
        if not 0 < self.cell_fraction <= 1:
            raise ValueError(f"cell_fraction must be in (0, 1], got {self.cell_fraction}")


@dataclass
class EDFConfig:
    """One EDF energy model: pick (learned gripper query) or place (queries from the grasp)."""

    mode: str = "pick"
    """"pick": learned query points in the gripper frame (``pick_query_points_cm``);
    "place": query points, descriptors and weights inferred from the grasp cloud."""
    descriptor_irreps: str = "10x0e+10x1o+4x2e+2x3o"
    """Irreps of the key and query descriptors; "74x0e" is the type-0 (NDF-like) ablation."""
    scene_voxel_size_m: float = 0.017
    """Voxel edge for downsampling the scene cloud in encode_scene, metres (0: none)."""
    grasp_voxel_size_m: float = 0.014
    """Voxel edge for downsampling the grasp cloud in encode_grasp, metres (0: none)."""
    grasp_grids: int = 1
    """Place: encode_grasp downsamples the grasp cloud on this many voxel grids, each
    shifted by a fraction of a voxel, and pools the query points of all of them into one
    query set (each grid's weights divided by the count). One grid's encoding depends on
    where its voxel boundaries fall, and so do the energy's minima; the pooled energy
    averages that out. Inference only (training draws one random grid per iteration);
    costs this many grasp encodings and this many times the per-pose work."""
    scene_grids: int = 1
    """encode_scene downsamples the scene cloud on this many shifted voxel grids and
    reads the key field from all their points at once (each grid's point weights divided
    by the count, so the field is the grids' pooled average). Inference only; costs this
    many scene encodings and about this many times the key field's per-pose work."""
    scene_encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """Encoder of the scene cloud (the key side)."""
    key_field: FieldConfig = field(default_factory=FieldConfig)
    """The key field phi(x | O_scene) read from the scene encoding."""
    grasp_encoder: EncoderConfig = field(default_factory=EncoderConfig)
    """Encoder of the grasp cloud (place only; ignored for pick)."""
    query_field: FieldConfig = field(default_factory=FieldConfig)
    """The query field psi(x | O_grasp) evaluated at the query points (place only)."""
    num_query_points: int = 4
    """Query points (attention heads) inferred from the grasp cloud (place only)."""
    pick_query_points_cm: tuple[tuple[float, float, float], ...] = ((0.0, 0.0, 0.0),)
    """Pick: initial query points in the gripper frame, centimetres (origin between the
    fingertips, +z the approach axis, +y the closing axis). Their positions, descriptors
    and weights are learned. The paper used one point at the origin; points beside it
    (where the object's wall must be, where free space must be) make the gripper's
    orientation visible through positions too, not only through type-l > 0 descriptors."""
    descriptor_init_std: float = 0.1
    """Pick: std of the learned query descriptors at initialisation. It should match the
    scale of the key field (encoder features are O(0.1)): a query descriptor much longer
    than any key descriptor makes every energy the same large constant and leaves
    only a small cross term to discriminate poses, which Adam shrinks slowly."""
    query_selection: str = "attention"
    """Place: how query points come from the grasp cloud. "attention": one softmax-weighted
    centroid per head; "farthest_points": ``num_query_points`` grasp points spread by
    farthest-point sampling, weighted by a learned per-point score. Attention heads start
    near the gripper and get no gradient from far scene parts (a mug's handle is 10 cm from
    the fingers), so they can miss the contact that matters; spread points cover it."""
    query_attention_scale: float = 1.0
    """Place: the heads' point scores are multiplied by this before their softmax. Larger
    values start the heads on distinct grasp points instead of all at the centroid, which
    may sit in free space where the key field is the vacuum and gives no gradient."""
    aligned_queries: int = 1
    """Sampling starts (EDFModel.aligned_poses) put one of this many heaviest query points
    on each observed point. Pick: the point between the fingertips is what touches the
    object; place: which grasp point meets the target's surface is not known beforehand
    (a mug's handle, a bowl's bottom), so all of them."""
    use_colour: bool = True
    """Feed the clouds' RGB to the encoders. False: geometry only (every point grey), for
    objects whose colour varies between instances more than the demonstrations show."""
    temperature: float = 1.0
    """The energy is the weighted descriptor distance divided by this, so exp(-energy) is
    the model's density. Below 1 it sharpens the density from the first iteration: a small
    descriptor difference already separates the demo from its neighbours."""

    def __post_init__(self) -> None:
        if self.query_selection not in ("attention", "farthest_points"):
            raise ValueError(
                "query_selection must be 'attention' or 'farthest_points', "
                f"got {self.query_selection!r}"
            )
        if not self.query_attention_scale > 0:
            raise ValueError(
                f"query_attention_scale must be > 0, got {self.query_attention_scale}"
            )
        if self.grasp_grids < 1:
            raise ValueError(f"grasp_grids must be >= 1, got {self.grasp_grids}")
        if self.scene_grids < 1:
            raise ValueError(f"scene_grids must be >= 1, got {self.scene_grids}")
        if not self.temperature > 0:
            raise ValueError(f"temperature must be > 0, got {self.temperature}")
        if self.mode not in QUERY_MODES:
            raise ValueError(f"mode must be one of {QUERY_MODES}, got {self.mode!r}")
        _irreps(self.descriptor_irreps, "descriptor_irreps")
        for name in ("scene_voxel_size_m", "grasp_voxel_size_m"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if not self.pick_query_points_cm or any(
            len(point) != 3 for point in self.pick_query_points_cm
        ):
            raise ValueError("pick_query_points_cm must be a non-empty list of [x, y, z]")
        if not self.descriptor_init_std > 0:
            raise ValueError(f"descriptor_init_std must be > 0, got {self.descriptor_init_std}")
        if self.aligned_queries < 1:
            raise ValueError(f"aligned_queries must be >= 1, got {self.aligned_queries}")
        if self.num_query_points < 1:
            raise ValueError(f"num_query_points must be >= 1, got {self.num_query_points}")

    @property
    def irreps_descriptor(self) -> o3.Irreps:
        """The descriptor irreps, parsed."""
        return o3.Irreps(self.descriptor_irreps)
