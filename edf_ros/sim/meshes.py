"""Any OBJ/STL mesh as a target or distractor, with a cached coacd decomposition.

pybullet's built-in VHACD closes a mug's handle hole; coacd keeps it open but
takes seconds per object, so each decomposition is computed once and cached
under ``<cache_dir>/mesh/<key>/``, keyed by the file's content hash, the
scale and the coacd settings.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import trimesh

from edf_ros.sim.objects import (
    ObjectAsset,
    ShapeParams,
    default_cache_dir,
    write_centred_asset,
)

__all__ = ["COACD_THRESHOLD", "mesh_asset", "parse_mesh_spec"]

COACD_THRESHOLD = 0.05  # coacd concavity threshold: lower keeps more detail, more pieces


def parse_mesh_spec(spec: str) -> tuple[Path, float]:
    """``"path/to/file.obj:0.5"`` -> (path, scale); a missing scale means 1."""
    path, sep, scale = spec.rpartition(":")
    if not sep or not path:
        return Path(spec), 1.0
    return Path(path), float(scale)


def mesh_asset(
    path: str | Path,
    scale: float = 1.0,
    mass_kg: float = 0.2,
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0),
    cache_dir: Path | None = None,
    split: str = "distractor",
) -> ObjectAsset:
    """Build (or load from the cache) an asset for a mesh file scaled by ``scale``.

    The object frame is the file's own frame, scaled.

    Raises:
        FileNotFoundError: the mesh file does not exist.
        ValueError: the file holds no triangles or the scale is not positive.
    """
    path = Path(path)
    if not scale > 0:
        raise ValueError(f"mesh scale must be > 0, got {scale}")
    digest = hashlib.sha1(path.read_bytes()).hexdigest()[:12]
    key_text = json.dumps({"file": digest, "scale": round(scale, 6), "coacd": COACD_THRESHOLD})
    key = f"{path.stem}_{hashlib.sha1(key_text.encode()).hexdigest()[:16]}"
    folder = Path(cache_dir or default_cache_dir()) / "mesh" / key
    visual, collision, meta = folder / "visual.obj", folder / "collision.obj", folder / "meta.json"
    if not meta.exists():
        mesh = trimesh.load(path, force="mesh")
        if len(mesh.faces) == 0:
            raise ValueError(f"{path}: no triangles in the mesh")
        mesh.apply_scale(scale)
        com = np.asarray(mesh.center_mass if mesh.is_watertight else mesh.centroid)
        pieces = _decompose(mesh)
        write_centred_asset(mesh, pieces, com, visual, collision, meta)
    info = json.loads(meta.read_text())
    params = ShapeParams("mesh", {"scale": float(scale)}, rgba, mass_kg, split, str(path))
    return ObjectAsset(params, visual, collision, np.array(info["com"]), np.array(info["extent"]))


def _decompose(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    import coacd  # imported here: only external meshes need it

    coacd.set_log_level("error")
    parts = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=COACD_THRESHOLD,
        seed=0,
    )
    return [np.asarray(vertices, dtype=np.float64) for vertices, _ in parts]
