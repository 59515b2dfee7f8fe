"""The EDF energy E(T | O_scene, O_grasp) on SE(3), batched over poses.

Units: public inputs are metres (clouds, poses); inside, everything is in
centimetres (x 100), as in the paper, so radii and kernels are O(1) numbers.
Colour enters as 3x0e in [-1, 1], after a constant 1x0e channel (without it a
grey cloud, all-zero colour, would encode to zeros whatever its shape).

Query side. Pick: a few query points in the gripper frame (the paper: one,
at the origin) with learned positions, descriptors psi and weights (all
types: they live in the gripper frame and are rotated by D(R) with the
gripper, so a learned type-l > 0 vector is equivariant here).
Place: K attention heads over the encoded grasp cloud. Head k has invariant
per-point scores (type-0 encoder channels); its query point is the
softmax-weighted centroid of the grasp points, its descriptor the query field
psi(. | O_grasp) evaluated there, and its weight a softmax over heads of an
attention-pooled invariant logit. Centroids of equivariant points under
invariant weights move with the grasp cloud, so the query set is exactly
equivariant. Compared with the reference code's weight field + greedy
clustering + 100 SVGD iterations + top-3 selection, this is deterministic,
costs one softmax per head, and is differentiable end to end, so training
moves the query points and their weights by the same gradient that shapes
the descriptors (the reference's selection step passes no gradient to the
point locations). A diffuse head can put its centroid off the surface; the
energy then sees the vacuum there, which training penalises. The shipped
place configs use the other selection, ``farthest_points``: K grasp points
spread by farthest-point sampling (distances only, so equivariant), weighted
by a softmax of a learned per-point score.

Grasp grids (``config.grasp_grids``, default 1). A grasp cloud voxelized on
one grid encodes differently from the same cloud on a shifted grid (mug place:
the energy of the demonstrated pose moves by a std of 20-26 between grids,
against 2-3 for the scene), and the energy's minima move with it. encode_grasp
can pool the query sets of several shifted grids, which averages the energy
over grids. Measured: mug place after an expert pick, 7/24 held-out upright
trials with one grid, 14-19/24 with four; but in the full pipeline (model
picks, `full` scenario, 30 trials) mug 8/27 and bowl 18/30 places either way,
at 2.5-4x the place time. So it stays an option, off in the shipped configs.
The sampler ranks its thousands of candidate starts with the first grid's
query set alone (:meth:`GraspEncoding.first_grid`).

Scene grids (``config.scene_grids``, default 1): the same for the scene.
encode_scene encodes the cloud on several shifted grids and reads the key field
from all their points, each grid's point weights divided by the count. Inference
only, and it needs a scene cloud finer than the voxel (the sim's and the
perception node's are 4 mm). Measured (docs/experiments.md, session 26): bottle
picks 60 of 80 with three grids against 48 with one; mug places no better.

Sampling starts (:meth:`EDFModel.aligned_poses`): for an observed point x,
the pose that puts a heavy query point on x and rotates its type-1
descriptors onto the key field's at x (weighted Kabsch, closed form). These
candidates land on the narrow grasp modes that random starts almost never hit.
:meth:`EDFModel.matched_poses` scores every (observed point, heavy query
point) pair, aligns the few thousand that a rotation-invariant bound
shortlists (3x3 SVDs; 47 ms for 72,000 pairs) and keeps the best single-point
matches, so a narrow place mode (a few peg points against one handle query
point) is always among the candidates instead of being drawn about half the
time.

Energy: E(T) = (1 / tau) sum_k w_k sum_c lambda_c || phi(T q_k) - D(R) psi_k ||_c^2,
c over descriptor channels (one irrep copy each), lambda_c > 0 learned with
mean 1, tau the configured temperature. D(R) is a polynomial in R (see
:mod:`edf_ros.model._wigner`).

Where the cost goes (the trade-off of this design). Per observation: the
tensor-product encoder on the points (hundreds of ms for 3,000 points), a
neighbour grid and the field's position-independent constants. Per pose: K
posed query points, one grid lookup each, and for each (query point,
neighbour) pair a weight, its share of a weighted descriptor sum (an
embedding bag) and a few scalar x monomial products, summed per position and
mapped to the type-l blocks by one matrix (:mod:`edf_ros.model._field`);
plus one D(R) per pose. So E for 1,000 poses costs about as much as reading the
features of the ~10 points near each posed query point, and its pose
gradient about twice that. Where nothing but the poses (and weights) needs a
gradient, that whole per-pose step (grid lookup, field, rotated query
descriptors, weighted mismatch, and the gradients in positions, D(R) and the
weights) is one compiled pass (``_field_kernel.pose_energy``): 1,000 place
poses with their gradient in about 18 ms on 2 cores. The price: the field
between points is a normalised blend of point features plus offset-harmonics
terms, not a full learned convolution; and the place query points are
attention centroids (one cheap equivariant choice) rather than a sampled
density.

Locality. On the scene side E depends only on scene points within
``receptive_radius_m`` of the posed query points. On the grasp side the
attention softmax runs over the whole grasp cloud, so every grasp point can
move the query points: the grasp cloud is the object in the gripper, small
and segmented, so this is wanted.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from e3nn import o3
from torch import Tensor, nn

from edf_ros.geometry import PointCloud, voxel_downsample
from edf_ros.model._config import EDFConfig, EncoderConfig, FieldConfig
from edf_ros.model._encoder import EquivariantEncoder
from edf_ros.model._field import DescriptorField, PointFeatures
from edf_ros.model._wigner import WignerD, rotate_irreps

__all__ = ["EDFModel", "GraspEncoding", "SceneEncoding"]

CM_PER_M = 100.0


@dataclass
class SceneEncoding:
    """The scene, encoded once and reused for every pose (centimetres inside).

    Attributes:
        key: per-point key features and their neighbour grid.
    """

    key: PointFeatures

    @property
    def num_points(self) -> int:
        return self.key.points_cm.shape[0]

    @property
    def points_m(self) -> Tensor:
        """(N, 3) the encoded (downsampled) points, metres."""
        return self.key.points_cm / CM_PER_M


@dataclass
class GraspEncoding:
    """Weighted query points in the gripper frame, encoded once per grasp.

    Attributes:
        query_points_cm: (K, 3) query points, gripper frame, centimetres.
        descriptors: (K, D) query descriptors psi_k (gripper frame).
        weights: (K,) query weights, positive, summing to 1.
    """

    query_points_cm: Tensor
    descriptors: Tensor
    weights: Tensor
    first_grid_size: int | None = None
    """Pooled over several grids (:meth:`pooled`): the first grid's query count."""

    @property
    def query_points_m(self) -> Tensor:
        """(K, 3) query points in metres."""
        return self.query_points_cm / CM_PER_M

    @staticmethod
    def pooled(encodings: list[GraspEncoding]) -> GraspEncoding:
        """One query set made of several (each one's weights divided by their count)."""
        if len(encodings) == 1:
            return encodings[0]
        return GraspEncoding(
            torch.cat([e.query_points_cm for e in encodings]),
            torch.cat([e.descriptors for e in encodings]),
            torch.cat([e.weights for e in encodings]) / len(encodings),
            first_grid_size=len(encodings[0].weights),
        )

    def first_grid(self) -> GraspEncoding:
        """The query set of the first grid alone (itself if not pooled): a cheaper
        approximation of the same energy, for ranking many candidate poses."""
        if self.first_grid_size is None:
            return self
        return self._subset(slice(0, self.first_grid_size))

    def heaviest_indices(self, count: int) -> Tensor:
        """Indices of the ``count`` heaviest query points, heaviest first."""
        return torch.argsort(self.weights, descending=True)[:count]

    def heaviest(self, count: int) -> GraspEncoding:
        """The ``count`` heaviest query points, weights renormalised (itself if ``count`` is
        0 or covers them all): a cheaper approximation of the same energy."""
        if count <= 0 or count >= len(self.weights):
            return self
        return self._subset(self.heaviest_indices(count))

    def _subset(self, index) -> GraspEncoding:
        weights = self.weights[index]
        return GraspEncoding(
            self.query_points_cm[index], self.descriptors[index], weights / weights.sum()
        )


def _encoder(config: EncoderConfig, irreps_out: o3.Irreps) -> EquivariantEncoder:
    return EquivariantEncoder(
        irreps_in="4x0e",  # a constant 1, then colour: geometry matters even for grey clouds
        irreps_hidden=config.irreps_hidden,
        irreps_out=irreps_out,
        lmax=config.lmax,
        radius_cm=config.radius_cm,
        num_layers=config.num_layers,
        num_basis=config.num_basis,
        radial_hidden=config.radial_hidden,
        num_neighbors=config.num_neighbors,
    )


def _field(config: FieldConfig, irreps: o3.Irreps) -> DescriptorField:
    return DescriptorField(
        irreps, config.radius_cm, config.directional_channels, config.cell_fraction
    )


# Roberts' R3 low-discrepancy sequence (steps 1/g, 1/g^2, 1/g^3 with g^4 = g + 1): any
# prefix of the grid offsets spreads evenly over the voxel cube.
_R3_STEP = np.array([0.8191725134, 0.6710436067, 0.5497004779])


def grid_offsets(count: int) -> np.ndarray:
    """(count, 3) voxel-grid shifts in voxel units: the unshifted grid first (so one grid
    is plain downsampling), then low-discrepancy fractions of a voxel."""
    return (np.arange(count)[:, None] * _R3_STEP) % 1.0


def shifted_downsamples(cloud: PointCloud, voxel_m: float, count: int):
    """The cloud voxel-downsampled on ``count`` grids shifted by :func:`grid_offsets`
    (the first unshifted): an ``(xyz, rgb)`` pair per grid, in the cloud's own frame."""
    for offset in grid_offsets(count) * voxel_m:
        xyz, rgb = voxel_downsample(cloud.xyz + offset, cloud.rgb, voxel_m)
        yield xyz - offset, rgb


def farthest_point_indices(points: Tensor, count: int) -> Tensor:
    """``count`` indices of ``points (N, 3)`` spread by farthest-point sampling.

    Starts from the point nearest the centroid and uses distances only, so the
    selection is the same after any rigid motion of the cloud (equivariant).
    """
    count = min(count, points.shape[0])
    chosen = torch.empty(count, dtype=torch.long, device=points.device)
    chosen[0] = (points - points.mean(0)).norm(dim=1).argmin()
    distance = (points - points[chosen[0]]).norm(dim=1)
    for i in range(1, count):
        chosen[i] = distance.argmax()
        distance = torch.minimum(distance, (points - points[chosen[i]]).norm(dim=1))
    return chosen


class EDFModel(nn.Module):
    """Bi-equivariant EDF energy model (pick or place, by ``config.mode``).

    Args:
        config: the model configuration.

    Attributes:
        irreps_descriptor: irreps of the key and query descriptors.
    """

    def __init__(self, config: EDFConfig) -> None:
        super().__init__()
        self.config = config
        self.irreps_descriptor = config.irreps_descriptor
        # descriptor columns of the type-0 scalars and of the type-1 vectors (x, y, z
        # consecutive), for the single-point alignments of the sampling starts
        parts = list(zip(self.irreps_descriptor, self.irreps_descriptor.slices(), strict=True))
        self._scalar_columns = [
            c for (_, ir), s in parts if ir.l == 0 for c in range(s.start, s.stop)
        ]
        self._vector_columns = [
            c for (_, ir), s in parts if ir.l == 1 for c in range(s.start, s.stop)
        ]
        self.key_field = _field(config.key_field, self.irreps_descriptor)
        self.scene_encoder = _encoder(config.scene_encoder, self.key_field.irreps_in)
        self.wigner = WignerD(self.irreps_descriptor.lmax)
        num_channels = self.irreps_descriptor.num_irreps
        self.channel_logits = nn.Parameter(torch.zeros(num_channels))
        # components per descriptor channel, for channel_weights (not saved: config-derived)
        repeats = [ir.dim for mul, ir in self.irreps_descriptor for _ in range(mul)]
        self.register_buffer("_channel_sizes", torch.tensor(repeats), persistent=False)
        if config.mode == "pick":
            points = torch.tensor(config.pick_query_points_cm, dtype=torch.get_default_dtype())
            self.pick_points_cm = nn.Parameter(points)
            self.pick_descriptor = nn.Parameter(
                torch.randn(len(points), self.irreps_descriptor.dim) * config.descriptor_init_std
            )
            self.pick_weight_logits = nn.Parameter(torch.zeros(len(points)))
        else:
            self.query_field = _field(config.query_field, self.irreps_descriptor)
            heads = o3.Irreps(f"{2 * config.num_query_points}x0e")
            self.grasp_encoder = _encoder(config.grasp_encoder, self.query_field.irreps_in + heads)

    # ------------------------------------------------------------------ helpers

    @property
    def dtype(self) -> torch.dtype:
        return self.channel_logits.dtype

    @property
    def device(self) -> torch.device:
        return self.channel_logits.device

    @property
    def receptive_radius_m(self) -> float:
        """Scene points farther than this from every posed query point cannot change E."""
        cfg = self.config
        encoder = cfg.scene_encoder.num_layers * cfg.scene_encoder.radius_cm
        return (encoder + cfg.key_field.radius_cm) / CM_PER_M

    def _tensors(self, xyz_m: Tensor | np.ndarray, rgb: Tensor | np.ndarray | None):
        xyz = torch.as_tensor(xyz_m, dtype=self.dtype, device=self.device)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise ValueError(f"xyz_m must have shape (N, 3), got {tuple(xyz.shape)}")
        if rgb is None or not self.config.use_colour:
            colour = torch.zeros_like(xyz)
        else:
            colour = torch.as_tensor(rgb, dtype=self.dtype, device=self.device) * 2 - 1
            if colour.shape != xyz.shape:
                raise ValueError(
                    f"rgb shape {tuple(colour.shape)} != xyz shape {tuple(xyz.shape)}"
                )
        return xyz * CM_PER_M, colour

    def _encode(self, encoder: EquivariantEncoder, field: DescriptorField, xyz, rgb):
        points_cm, colour = self._tensors(xyz, rgb)
        if points_cm.shape[0] == 0:
            features = points_cm.new_zeros(0, encoder.irreps_out.dim)
        else:
            features = encoder(points_cm, torch.cat((torch.ones_like(colour[:, :1]), colour), 1))
        return points_cm, features

    # ------------------------------------------------------------------ encoding

    def encode_scene_points(
        self, xyz_m: Tensor | np.ndarray, rgb: Tensor | np.ndarray | None = None
    ) -> SceneEncoding:
        """Encode a scene given as arrays (no downsampling).

        Args:
            xyz_m: (N, 3) positions, metres, in the frame poses are expressed in.
            rgb: (N, 3) colours in [0, 1]; None for grey.

        Returns:
            The encoding to pass to :meth:`energy` and :meth:`key_descriptors`.
        """
        points_cm, features = self._encode(self.scene_encoder, self.key_field, xyz_m, rgb)
        return SceneEncoding(key=self.key_field.split(points_cm, features))

    def encode_scene(self, cloud: PointCloud) -> SceneEncoding:
        """Voxel-downsample (``config.scene_voxel_size_m``) and encode a scene cloud, on
        ``config.scene_grids`` shifted grids pooled into one key field."""
        voxel = self.config.scene_voxel_size_m
        if voxel <= 0:
            return self.encode_scene_points(cloud.xyz, cloud.rgb)
        grids = shifted_downsamples(cloud, voxel, self.config.scene_grids)
        encoded = [self._encode(self.scene_encoder, self.key_field, *grid) for grid in grids]
        points_cm = torch.cat([points for points, _ in encoded])
        features = torch.cat([features for _, features in encoded])
        # one neighbour grid over all the grids' points, each grid weighted 1 / K
        key = self.key_field.split(points_cm, features, stacked=len(encoded))
        return SceneEncoding(key=key)

    def encode_grasp_points(
        self, xyz_m: Tensor | np.ndarray | None = None, rgb: Tensor | np.ndarray | None = None
    ) -> GraspEncoding:
        """Query points, descriptors and weights, in the gripper frame.

        Args:
            xyz_m: (N, 3) grasp-cloud positions in the gripper frame, metres (place);
                ignored for pick, whose query is learned.
            rgb: (N, 3) colours in [0, 1]; None for grey.

        Returns:
            The encoding to pass to :meth:`energy`.
        """
        if self.config.mode == "pick":
            weights = torch.softmax(self.pick_weight_logits, 0)
            points, descriptor = self.pick_points_cm, self.pick_descriptor
            if not torch.is_grad_enabled():  # encoded without gradients, like a place's
                points, descriptor = points.detach(), descriptor.detach()
            return GraspEncoding(points, descriptor, weights)
        if xyz_m is None or len(xyz_m) == 0:
            raise ValueError("place mode needs a non-empty grasp cloud")
        points_cm, features = self._encode(self.grasp_encoder, self.query_field, xyz_m, rgb)
        field_dim = self.query_field.irreps_in.dim
        heads = self.config.num_query_points
        scores, logits = (
            features[:, field_dim : field_dim + heads],
            features[:, field_dim + heads :],
        )
        encoded = self.query_field.split(points_cm, features[:, :field_dim])
        if self.config.query_selection == "farthest_points":
            index = farthest_point_indices(points_cm.detach(), heads)
            query_points = points_cm[index]
            weights = torch.softmax(scores[index, 0], dim=0)
        else:
            # (N, K), invariant
            attention = torch.softmax(scores * self.config.query_attention_scale, dim=0)
            query_points = attention.T @ points_cm  # (K, 3), equivariant
            weights = torch.softmax((attention * logits).sum(0), dim=0)
        descriptors = self.query_field(encoded, query_points)
        return GraspEncoding(query_points, descriptors, weights)

    def encode_grasp(self, cloud: PointCloud | None = None) -> GraspEncoding:
        """Voxel-downsample (``config.grasp_voxel_size_m``) and encode a grasp cloud, on
        ``config.grasp_grids`` shifted grids pooled into one query set."""
        if cloud is None or self.config.mode == "pick":
            return self.encode_grasp_points(None)
        voxel = self.config.grasp_voxel_size_m
        if voxel <= 0:
            return self.encode_grasp_points(cloud.xyz, cloud.rgb)
        grids = shifted_downsamples(cloud, voxel, self.config.grasp_grids)
        return GraspEncoding.pooled([self.encode_grasp_points(xyz, rgb) for xyz, rgb in grids])

    # ------------------------------------------------------------------ fields and energy

    def key_descriptors(self, scene: SceneEncoding, positions_m: Tensor) -> Tensor:
        """The key field phi(x | O_scene).

        Args:
            scene: from :meth:`encode_scene`.
            positions_m: (M, 3) positions, metres.

        Returns:
            (M, D) descriptors of ``irreps_descriptor``.
        """
        return self.key_field(scene.key, positions_m * CM_PER_M)

    def channel_weights(self) -> Tensor:
        """(D,) per-component weights: lambda of each descriptor channel, mean 1 over channels."""
        lam = torch.softmax(self.channel_logits, 0) * self.channel_logits.numel()
        return torch.repeat_interleave(lam, self._channel_sizes)

    def energy(self, poses: Tensor, scene: SceneEncoding, grasp: GraspEncoding) -> Tensor:
        """E(T | O_scene, O_grasp) for a batch of gripper poses.

        Args:
            poses: (B, 4, 4) gripper poses in the scene frame, translation in metres.
            scene: from :meth:`encode_scene`.
            grasp: from :meth:`encode_grasp`.

        Returns:
            (B,) energies; differentiable w.r.t. ``poses`` and the parameters.
        """
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must have shape (B, 4, 4), got {tuple(poses.shape)}")
        poses = poses.to(self.dtype)
        rotation, translation = poses[:, :3, :3], poses[:, :3, 3] * CM_PER_M
        query = grasp.query_points_cm
        posed = query @ rotation.transpose(1, 2) + translation[:, None, :]  # (B, K, 3)
        batch, num_query = posed.shape[:2]
        wigner = self.wigner.packed(rotation)  # (B, W): D^1..D^lmax of every pose
        lam = self.channel_weights()
        energy = self.key_field.pose_energy(
            scene.key,
            posed,
            wigner,
            grasp.descriptors,
            grasp.weights / self.config.temperature,
            lam,
        )
        if energy is not None:  # sampling: the compiled kernel
            return energy
        phi = self.key_field(scene.key, posed.reshape(-1, 3)).reshape(batch, num_query, -1)
        target = rotate_irreps(
            self.irreps_descriptor, self.wigner.unpack(wigner), grasp.descriptors
        )
        per_query = ((phi - target).square() * lam).sum(-1)  # (B, K)
        return (per_query @ grasp.weights) / self.config.temperature

    def aligned_poses(
        self, scene: SceneEncoding, grasp: GraspEncoding, anchors_m: Tensor
    ) -> Tensor | None:
        """Poses that match the descriptors at each anchor: candidate starts for sampling.

        For every anchor x, the pose that puts a query point q on x and whose rotation
        best maps that query's type-1 descriptors onto the key field's at x (a weighted
        Kabsch fit, closed form); q cycles over the ``config.aligned_queries`` heaviest
        query points. A random rotation lands near a narrow
        grasp mode once in hundreds of tries and gradient steps turn a chain only tens of
        degrees, so sampling is much more reliable from these. Equivariant: moving the
        scene moves every pose with it.

        Args:
            scene: from :meth:`encode_scene`.
            grasp: from :meth:`encode_grasp`.
            anchors_m: (N, 3) positions, metres (observed points).

        Returns:
            (N, 4, 4) poses, or None if the descriptors have no type-1 part (the type-0
            ablation: no rotation can be read from them).
        """
        if not self._vector_columns:
            return None
        anchors_cm = torch.as_tensor(anchors_m, dtype=self.dtype) * CM_PER_M
        # anchor i is matched to the i-th (cyclically) of the heaviest query points
        heaviest = grasp.heaviest_indices(self.config.aligned_queries)
        k = heaviest[torch.arange(len(anchors_cm), device=anchors_cm.device) % len(heaviest)]
        poses, _ = self._aligned(self.key_field(scene.key, anchors_cm), anchors_cm, grasp, k)
        return poses

    def matched_poses(
        self, scene: SceneEncoding, grasp: GraspEncoding, count: int
    ) -> Tensor | None:
        """The ``count`` best single-point matches among all (scene point, query point) pairs.

        Every observed point is paired with each of the ``config.aligned_queries`` heaviest
        query points and aligned as in :meth:`aligned_poses`; a pair is scored by how well
        that one query point's type-0 and (rotated) type-1 descriptors then match the key
        field there, and the best-scoring poses are returned. A narrow mode (a mug handle
        on a peg: a few peg points times one or two handle query points among tens of
        thousands of pairs) is then always proposed, where drawing anchors at random
        proposes it about once in two calls. Deterministic and equivariant.

        Returns:
            (min(count, pairs), 4, 4) poses, best match first, or None (no type-1
            descriptors, no scene points, or ``count`` <= 0).
        """
        if count <= 0 or scene.num_points == 0 or not self._vector_columns:
            return None
        phi = self.key_field(scene.key, scene.key.points_cm)  # at every observed point
        point_index, query_index = self._best_pairs(phi, grasp, max(4 * count, 256))
        poses, mismatch = self._aligned(
            phi[point_index], scene.key.points_cm[point_index], grasp, query_index
        )
        best = torch.topk(mismatch, min(count, len(mismatch)), largest=False).indices
        return poses[best]

    def matched_pairs(
        self, scene: SceneEncoding, grasp: GraspEncoding, count: int
    ) -> tuple[Tensor, Tensor] | None:
        """The ``count`` (observed point, heavy query point) pairs whose descriptors match best
        under any rotation (:meth:`alignment_mismatch_bound`), as (count, 3) scene points and
        (count, 3) query points in the gripper frame, metres.

        Sampling starts that put such a query point on its scene point with a random
        rotation cover modes whose rotation :meth:`matched_poses` cannot read: on a flat
        patch (a plate) every type-1 key descriptor vanishes by symmetry (a half turn about
        an in-plane axis maps the patch onto itself), so the type-1 alignment is arbitrary.

        Returns:
            The two (min(count, pairs), 3) tensors, or None (no scene points, ``count`` <= 0).
        """
        if count <= 0 or scene.num_points == 0:
            return None
        phi = self.key_field(scene.key, scene.key.points_cm)
        point_index, query_index = self._best_pairs(phi, grasp, count)
        return (
            scene.key.points_cm[point_index] / CM_PER_M,
            grasp.query_points_cm[query_index] / CM_PER_M,
        )

    def _best_pairs(self, phi: Tensor, grasp: GraspEncoding, count: int):
        """Indices (observed point, query point) of the ``count`` pairs with the lowest
        rotation-invariant mismatch bound, over the ``aligned_queries`` heaviest queries."""
        heaviest = grasp.heaviest_indices(self.config.aligned_queries)
        bound = self.alignment_mismatch_bound(phi, grasp.descriptors[heaviest])  # (N, Q)
        shortlist = torch.topk(bound.reshape(-1), min(count, bound.numel()), largest=False)
        return shortlist.indices // len(heaviest), heaviest[shortlist.indices % len(heaviest)]

    def alignment_mismatch_bound(self, key: Tensor, query: Tensor) -> Tensor:
        """(N, Q) rotation-invariant lower bound of every (key row, query row) pair's
        mismatch after the best alignment (:meth:`_aligned`): the type-0 mismatch plus, per
        type-1 channel, w (|k| - |q|)^2 <= min_R w |k - R q|^2. It picks the pairs worth an
        SVD."""
        scalar_weight, vector_weight = self._mismatch_weights()
        gap = self._vectors(key).norm(dim=-1)[:, None] - self._vectors(query).norm(dim=-1)[None]
        scalars = self._scalar_columns
        difference = key[:, None, scalars] - query[None, :, scalars]
        return (gap.square() * vector_weight).sum(-1) + (difference.square() * scalar_weight).sum(
            -1
        )

    def _vectors(self, descriptors: Tensor) -> Tensor:
        """(N, D) descriptors -> (N, C, 3) their type-1 vectors."""
        return descriptors[:, self._vector_columns].reshape(len(descriptors), -1, 3)

    def _mismatch_weights(self) -> tuple[Tensor, Tensor]:
        """The channel weights lambda of the type-0 columns and of the type-1 channels."""
        lam = self.channel_weights()
        return lam[self._scalar_columns], lam[self._vector_columns][::3]

    def _aligned(self, phi: Tensor, anchors_cm: Tensor, grasp: GraspEncoding, k: Tensor):
        """Poses putting query point k[i] on anchor i, rotated so its type-1 descriptors best
        match ``phi[i]`` (the key field there), and the remaining type-0 + type-1 mismatch."""
        scalar_weight, weight = self._mismatch_weights()
        key = self._vectors(phi)  # (N, C, 3)
        query = self._vectors(grasp.descriptors)[k]  # (N, C, 3)
        # min_R sum_c w_c |key_c - R query_c|^2: R = V diag(1, 1, det) U^T, H = U S V^T
        h = torch.einsum("c,nci,ncj->nij", weight, query, key)
        u, _, vt = torch.linalg.svd(h)
        sign = torch.sign(torch.linalg.det(vt.transpose(1, 2) @ u.transpose(1, 2)))
        correction = torch.ones(len(h), 3, dtype=h.dtype, device=h.device)
        correction[:, 2] = torch.where(sign == 0, torch.ones_like(sign), sign)
        rotation = vt.transpose(1, 2) @ (correction[:, :, None] * u.transpose(1, 2))
        translation = anchors_cm - (rotation @ grasp.query_points_cm[k][..., None])[..., 0]
        poses = torch.zeros(len(h), 4, 4, dtype=h.dtype, device=h.device)
        poses[:, :3, :3] = rotation
        poses[:, :3, 3] = translation / CM_PER_M
        poses[:, 3, 3] = 1
        rotated = query @ rotation.transpose(1, 2)  # (N, C, 3): R q_c
        difference = phi[:, self._scalar_columns] - grasp.descriptors[k][:, self._scalar_columns]
        mismatch = ((key - rotated).square().sum(-1) * weight).sum(-1)
        return poses, mismatch + (difference.square() * scalar_weight).sum(-1)

    def start_pool(
        self,
        scene: SceneEncoding,
        grasp: GraspEncoding,
        count: int,
        generator: torch.Generator,
        matched: bool = False,
    ) -> Tensor | None:
        """``count`` descriptor-aligned poses: the sampler's candidate starts, at inference and
        for training negatives alike (so training meets the spurious minima inference will
        start from). ``matched``: the best single-point matches (:meth:`matched_poses`),
        else poses aligned at scene points drawn at random (:meth:`aligned_poses`).

        Returns:
            (count, 4, 4) poses, or None (no type-1 descriptors, or no scene points).
        """
        anchors = scene.points_m
        if count <= 0 or len(anchors) == 0:
            return None
        if matched:
            return self.matched_poses(scene, grasp, count)
        index = torch.randint(len(anchors), (count,), generator=generator)
        return self.aligned_poses(scene, grasp, anchors[index])

    def forward(self, poses: Tensor, scene: SceneEncoding, grasp: GraspEncoding) -> Tensor:
        """Same as :meth:`energy`."""
        return self.energy(poses, scene, grasp)
