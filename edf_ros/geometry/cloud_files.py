"""Point clouds from files: the project's ``.npz`` (``PointCloud.save_npz``), PLY
(through trimesh: vertices and, when present, vertex colours) and PCD (through pypcd4:
x, y, z and a packed ``rgb`` field or separate r, g, b fields; ASCII, binary and
compressed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from edf_ros.geometry.pointcloud import PointCloud, PointCloudError

__all__ = ["load_cloud"]


def load_cloud(path: Path, frame: str) -> PointCloud:
    """A PointCloud from ``.npz``, ``.ply`` or ``.pcd``, in ``frame`` (or the file's own)."""
    suffix = path.suffix.lower()
    if suffix == ".npz":
        cloud = PointCloud.load_npz(path)
        return PointCloud(cloud.xyz, cloud.rgb, frame or cloud.frame_id)
    if suffix == ".ply":
        import trimesh

        try:
            loaded = trimesh.load(path, process=False)
        except Exception as error:  # trimesh raises many kinds for a bad file
            raise PointCloudError(f"{path}: not a readable PLY file ({error})") from error
        xyz = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))))
        colours = getattr(loaded, "colors", None)
        if colours is None and hasattr(loaded, "visual"):
            colours = getattr(loaded.visual, "vertex_colors", None)
        rgb = None
        if colours is not None and len(colours) == len(xyz):
            rgb = np.asarray(colours)[:, :3] / 255.0
        return PointCloud(xyz, rgb, frame or "world")
    if suffix == ".pcd":
        return _load_pcd(path, frame)
    raise PointCloudError(
        f"{path}: unsupported cloud file type '{suffix}' (use .npz, .ply or .pcd)"
    )


def _load_pcd(path: Path, frame: str) -> PointCloud:
    from pypcd4 import PointCloud as PcdCloud

    try:
        pcd = PcdCloud.from_path(path)
    except Exception as error:  # pypcd4 raises many kinds for a bad file
        raise PointCloudError(f"{path}: not a readable PCD file ({error})") from error
    fields = set(pcd.fields)
    if not {"x", "y", "z"} <= fields:
        raise PointCloudError(f"{path}: PCD file has no x, y, z fields ({sorted(fields)})")
    xyz = pcd.numpy(("x", "y", "z")).astype(np.float64)
    rgb = None
    if "rgb" in fields:
        rgb = PcdCloud.decode_rgb(pcd.numpy(("rgb",))[:, 0].astype(np.float32)) / 255.0
    elif {"r", "g", "b"} <= fields:
        rgb = pcd.numpy(("r", "g", "b")).astype(np.float64)
        rgb = rgb / 255.0 if rgb.max(initial=0) > 1 else rgb
    finite = np.isfinite(xyz).all(axis=1)  # unorganized view of an organized, non-dense cloud
    return PointCloud(xyz[finite], None if rgb is None else rgb[finite], frame or "world")
