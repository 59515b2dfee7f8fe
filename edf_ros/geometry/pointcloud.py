"""Coloured point clouds: a small typed container and the operations on it.

Positions are metres in the cloud's ``frame_id``; colours are RGB in [0, 1].
Arrays are numpy (the sim, the codec and the nodes all speak numpy); the
model converts to torch at its boundary. Radius neighbourhoods are in torch
because the model's graph building needs them there.
"""

from __future__ import annotations

import os
import zipfile
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor

from edf_ros.atomic import atomic_open

__all__ = ["PointCloud", "PointCloudError", "crop_box", "radius_neighbors", "voxel_downsample"]

NPZ_FORMAT_VERSION = 1


class PointCloudError(ValueError):
    """A point cloud, or a file or message meant to hold one, is malformed."""


@dataclass(frozen=True)
class PointCloud:
    """A coloured point cloud.

    Attributes:
        xyz: (N, 3) float32 positions in metres, all finite.
        rgb: (N, 3) float32 colours in [0, 1]; grey (0.5) when the source had none.
        frame_id: the frame the positions are expressed in.
    """

    xyz: np.ndarray
    rgb: np.ndarray = field(default=None)  # type: ignore[assignment]
    frame_id: str = ""

    def __post_init__(self) -> None:
        xyz = np.ascontiguousarray(self.xyz, dtype=np.float32)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            raise PointCloudError(f"xyz must have shape (N, 3), got {xyz.shape}")
        rgb = self.rgb
        if rgb is None:
            rgb = np.full_like(xyz, 0.5)
        rgb = np.ascontiguousarray(rgb, dtype=np.float32)
        if rgb.shape != xyz.shape:
            raise PointCloudError(f"rgb shape {rgb.shape} does not match xyz shape {xyz.shape}")
        if not np.isfinite(xyz).all():
            raise PointCloudError("xyz contains NaN or infinite values")
        if rgb.size and (not np.isfinite(rgb).all() or rgb.min() < 0 or rgb.max() > 1):
            raise PointCloudError("rgb values must be finite and in [0, 1]")
        object.__setattr__(self, "xyz", xyz)
        object.__setattr__(self, "rgb", rgb)

    def __len__(self) -> int:
        return self.xyz.shape[0]

    @property
    def is_empty(self) -> bool:
        return len(self) == 0

    def subset(self, index: np.ndarray) -> PointCloud:
        """The points selected by a boolean mask or an index array."""
        return PointCloud(self.xyz[index], self.rgb[index], self.frame_id)

    def transformed(self, transform: np.ndarray, frame_id: str | None = None) -> PointCloud:
        """Points mapped by a (4, 4) rigid transform into ``frame_id``."""
        transform = np.asarray(transform, dtype=np.float64)
        xyz = self.xyz @ transform[:3, :3].T + transform[:3, 3]
        return PointCloud(xyz, self.rgb, self.frame_id if frame_id is None else frame_id)

    def cropped(self, box_min: np.ndarray, box_max: np.ndarray) -> PointCloud:
        return self.subset(crop_box(self.xyz, box_min, box_max))

    def voxel_downsampled(self, voxel_size_m: float) -> PointCloud:
        xyz, rgb = voxel_downsample(self.xyz, self.rgb, voxel_size_m)
        return PointCloud(xyz, rgb, self.frame_id)

    @staticmethod
    def concatenate(clouds: list[PointCloud]) -> PointCloud:
        frames = {c.frame_id for c in clouds}
        if len(frames) > 1:
            raise PointCloudError(f"cannot concatenate clouds in different frames: {frames}")
        return PointCloud(
            np.concatenate([c.xyz for c in clouds]) if clouds else np.zeros((0, 3)),
            np.concatenate([c.rgb for c in clouds]) if clouds else np.zeros((0, 3)),
            frames.pop() if frames else "",
        )

    def save_npz(self, path: str | os.PathLike) -> None:
        """Write atomically (temporary file, then rename): a crash leaves no half file."""
        with atomic_open(path, "wb") as stream:
            np.savez(
                stream,
                format_version=np.int64(NPZ_FORMAT_VERSION),
                xyz=self.xyz,
                rgb=self.rgb,
                frame_id=np.str_(self.frame_id),
            )

    @staticmethod
    def load_npz(path: str | os.PathLike) -> PointCloud:
        """Read a cloud written by :meth:`save_npz` (no pickle is ever loaded)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                version = int(data["format_version"])
                if version != NPZ_FORMAT_VERSION:
                    raise PointCloudError(
                        f"{path}: point cloud format version {version}, "
                        f"expected {NPZ_FORMAT_VERSION}"
                    )
                return PointCloud(data["xyz"], data["rgb"], str(data["frame_id"]))
        except PointCloudError:
            raise
        except (OSError, KeyError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise PointCloudError(f"{path}: not a readable point cloud file ({error})") from error


def crop_box(xyz: np.ndarray, box_min: np.ndarray, box_max: np.ndarray) -> np.ndarray:
    """Boolean mask ``(N,)`` of the points inside the axis-aligned box (bounds included)."""
    box_min = np.asarray(box_min, dtype=np.float32)
    box_max = np.asarray(box_max, dtype=np.float32)
    if box_min.shape != (3,) or box_max.shape != (3,) or (box_min > box_max).any():
        raise PointCloudError(f"invalid crop box min={box_min} max={box_max}")
    return ((xyz >= box_min) & (xyz <= box_max)).all(axis=1)


def voxel_downsample(
    xyz: np.ndarray, rgb: np.ndarray, voxel_size_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """Mean position and mean colour per occupied voxel.

    Deterministic: voxels come out sorted by their integer coordinates, so the
    result does not depend on the input's point order (up to float rounding
    of the means).

    Args:
        xyz: (N, 3) positions in metres.
        rgb: (N, 3) colours.
        voxel_size_m: edge of the cubic voxels, metres, > 0.

    Returns:
        (M, 3) positions and (M, 3) colours, M <= N.
    """
    if not voxel_size_m > 0:
        raise PointCloudError(f"voxel_size_m must be > 0, got {voxel_size_m}")
    if len(xyz) == 0:
        return xyz.copy(), rgb.copy()
    cells = np.floor(xyz.astype(np.float64) / voxel_size_m).astype(np.int64)
    cells -= cells.min(axis=0)
    extent = cells.max(axis=0) + 1
    keys = (cells[:, 0] * extent[1] + cells[:, 1]) * extent[2] + cells[:, 2]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    out = np.zeros((len(counts), 6), dtype=np.float64)
    np.add.at(out, inverse, np.concatenate((xyz, rgb), axis=1).astype(np.float64))
    out /= counts[:, None]
    return out[:, :3].astype(np.float32), np.clip(out[:, 3:], 0, 1).astype(np.float32)


def radius_neighbors(
    points: Tensor, queries: Tensor, radius: float, chunk_size: int = 4096
) -> tuple[Tensor, Tensor]:
    """All (query, point) pairs closer than ``radius``.

    Brute force in chunks of queries, so memory stays at ``chunk_size * N``
    distances; clouds here are voxel-downsampled to a few thousand points,
    where this beats building a spatial hash.

    Args:
        points: (N, 3) tensor.
        queries: (M, 3) tensor, same dtype.
        radius: strict upper bound on the distance, same units as the points.

    Returns:
        ``(query_index, point_index)``, two (E,) int64 tensors sorted by query.
    """
    query_parts, point_parts = [], []
    for start in range(0, queries.shape[0], chunk_size):
        block = queries[start : start + chunk_size]
        close = torch.cdist(block, points) < radius
        q, p = close.nonzero(as_tuple=True)
        query_parts.append(q + start)
        point_parts.append(p)
    if not query_parts:
        empty = torch.zeros(0, dtype=torch.long, device=points.device)
        return empty, empty.clone()
    return torch.cat(query_parts), torch.cat(point_parts)
