"""Procedural object instances: shape parameters, meshes and exact convex decompositions.

Every target object and placement fixture is generated from a handful of shape
parameters by revolving an ``(r, z)`` profile about the object's axis (plus a
torus handle for mugs) with trimesh + manifold3d. The visual mesh is the
watertight boolean union; the collision shape is an *exact-by-construction*
convex decomposition of the same profile (each profile quad revolved over an
angular wedge, each handle arc segment hulled), so a mug's handle hole stays
open and no decomposition search is needed (coacd is used only for external
meshes, see :mod:`edf_ros.sim.meshes`).

Object frame: origin at the centre of the object's base, ``+z`` along the axis
of revolution (up when the object stands), a mug's handle towards ``+x``.

Parameter split (the unseen-instance distribution differs in kind, not just in
seed; ranges are metres):

- mug, train: radius 3.6-4.2 cm, height 8.5-10 cm, taper 0-4 mm, handle radius
  2.7-3.1 cm. Unseen: radius 3.0-3.3 or 4.5-4.8 cm, height 6.5-7.5 or 11-12 cm,
  flare 8-12 mm, handle radius 2.4-2.55 or 3.3-3.6 cm.
- bowl, train: rim radius 6.5-7.5 cm, depth 5-6 cm. Unseen: wide and shallow
  (8-9 cm, depth 3.5-4.5 cm) or narrow and deep (5.5-6 cm, depth 6-6.5 cm).
- bottle, train: body radius 3.0-3.4 cm, body 10-12 cm, neck radius 1.2-1.4 cm.
  Unseen: squat (3.7-4 cm, body 8-9 cm, neck 1.6-1.8 cm) or slim (2.5-2.7 cm,
  body 14-15 cm, neck 1.0-1.1 cm).

Colours are drawn uniformly in HSV (saturation 0.5-1, value 0.5-1) in both splits.
"""

from __future__ import annotations

import colorsys
import hashlib
import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from edf_ros.atomic import atomic_open

__all__ = [
    "ObjectAsset",
    "ShapeParams",
    "build_asset",
    "default_cache_dir",
    "sample_params",
]

TARGET_KINDS = ("mug", "bowl", "bottle")
SPLITS = ("train", "unseen")
_WEDGES = 16  # angular wedges per revolved quad: 11.25 deg, chord sag < 0.7 mm at 4 cm
_HANDLE_SEGMENTS = 8


@dataclass(frozen=True)
class ShapeParams:
    """Shape of one procedural instance.

    Attributes:
        kind: ``mug``, ``bowl``, ``bottle``, ``plate`` or ``cylinder``/``box``/``cone``
            (distractor primitives).
        dims: named dimensions in metres (which names depend on ``kind``).
        rgba: colour, four floats in [0, 1].
        mass_kg: mass; 0 makes a static body.
        split: ``train``, ``unseen`` or ``fixture``/``distractor``.
        source: the mesh file of a ``mesh`` instance (empty for procedural ones).
    """

    kind: str
    dims: dict[str, float]
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)
    mass_kg: float = 0.25
    split: str = "train"
    source: str = ""

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}

    @staticmethod
    def from_dict(data: dict) -> ShapeParams:
        return ShapeParams(
            kind=str(data["kind"]),
            dims={str(k): float(v) for k, v in data["dims"].items()},
            rgba=tuple(float(c) for c in data["rgba"]),  # type: ignore[arg-type]
            mass_kg=float(data["mass_kg"]),
            split=str(data["split"]),
            source=str(data.get("source", "")),
        )

    def key(self) -> str:
        """Hash of the geometry (not the colour): names the cached mesh files."""
        dims = {k: round(v, 6) for k, v in sorted(self.dims.items())}
        text = json.dumps({"kind": self.kind, "dims": dims, "v": 2}, sort_keys=True)
        return f"{self.kind}_{hashlib.sha1(text.encode()).hexdigest()[:16]}"


def _u(rng: np.random.Generator, low: float, high: float) -> float:
    return float(rng.uniform(low, high))


def _either(rng: np.random.Generator, *ranges: tuple[float, float]) -> float:
    low, high = ranges[int(rng.integers(len(ranges)))]
    return _u(rng, low, high)


def random_rgba(rng: np.random.Generator) -> tuple[float, float, float, float]:
    r, g, b = colorsys.hsv_to_rgb(_u(rng, 0, 1), _u(rng, 0.5, 1), _u(rng, 0.5, 1))
    return (round(r, 4), round(g, 4), round(b, 4), 1.0)


def sample_params(kind: str, split: str, rng: np.random.Generator) -> ShapeParams:
    """Draw a target instance of ``kind`` from the ``train`` or ``unseen`` distribution."""
    if kind not in TARGET_KINDS or split not in SPLITS:
        raise ValueError(f"unknown kind/split {kind!r}/{split!r}")
    train = split == "train"
    if kind == "mug":
        dims = {
            "radius": _u(rng, 0.036, 0.042)
            if train
            else _either(rng, (0.030, 0.033), (0.045, 0.048)),
            "taper": _u(rng, 0.0, 0.004) if train else _u(rng, 0.008, 0.012),
            "height": _u(rng, 0.085, 0.10)
            if train
            else _either(rng, (0.065, 0.075), (0.11, 0.12)),
            "wall": _u(rng, 0.004, 0.005),
            "bottom": 0.006,
            "handle_radius": _u(rng, 0.027, 0.031)
            if train
            else _either(rng, (0.024, 0.0255), (0.033, 0.036)),
            "handle_tube": _u(rng, 0.005, 0.006),
            "handle_z_frac": _u(rng, 0.5, 0.58),
        }
        mass = 0.25
    elif kind == "bowl":
        if train:
            radius, depth = _u(rng, 0.065, 0.075), _u(rng, 0.05, 0.06)
        elif rng.integers(2):
            radius, depth = _u(rng, 0.08, 0.09), _u(rng, 0.035, 0.045)
        else:
            radius, depth = _u(rng, 0.055, 0.06), _u(rng, 0.06, 0.065)
        dims = {"radius": radius, "depth": depth, "wall": _u(rng, 0.004, 0.005)}
        dims["foot_radius"] = radius * _u(rng, 0.45, 0.55)
        mass = 0.25
    else:
        if train:
            body_r, body_h, neck_r = (
                _u(rng, 0.030, 0.034),
                _u(rng, 0.10, 0.12),
                _u(rng, 0.012, 0.014),
            )
        elif rng.integers(2):
            body_r, body_h, neck_r = (
                _u(rng, 0.037, 0.040),
                _u(rng, 0.08, 0.09),
                _u(rng, 0.016, 0.018),
            )
        else:
            body_r, body_h, neck_r = (
                _u(rng, 0.025, 0.027),
                _u(rng, 0.14, 0.15),
                _u(rng, 0.010, 0.011),
            )
        dims = {
            "radius": body_r,
            "body_height": body_h,
            "shoulder": _u(rng, 0.025, 0.035),
            "neck_radius": neck_r,
            "neck_height": _u(rng, 0.03, 0.04),
            "cap_height": 0.015,
        }
        mass = 0.3
    dims = {k: round(v, 5) for k, v in dims.items()}
    return ShapeParams(kind, dims, random_rgba(rng), mass, split)


# --------------------------------------------------------------------------- profiles


def _quads(params: ShapeParams) -> list[np.ndarray]:
    """Convex quads ``(4, 2)`` in ``(r, z)`` whose revolutions tile the solid."""
    d = params.dims
    if params.kind == "mug":
        rb, rt, h, w, tb = (
            d["radius"],
            d["radius"] + d["taper"],
            d["height"],
            d["wall"],
            d["bottom"],
        )
        return [
            np.array([[0, 0], [rb - w + 1e-3, 0], [rb - w + 1e-3, tb], [0, tb]]),
            np.array([[rb - w, 0], [rb, 0], [rt, h], [rt - w, h]]),
        ]
    if params.kind == "bowl":
        r, depth, w, rf = d["radius"], d["depth"], d["wall"], d["foot_radius"]
        s = np.linspace(0, 1, 6)
        outer = np.stack(
            [rf + (r - rf) * np.sin(s * np.pi / 2), depth * (1 - np.cos(s * np.pi / 2))], 1
        )
        tangent = np.gradient(outer, axis=0)
        normal = np.stack([-tangent[:, 1], tangent[:, 0]], 1)  # points inwards/up
        normal /= np.linalg.norm(normal, axis=1, keepdims=True)
        inner = outer + w * normal
        inner[-1, 1] = outer[-1, 1]
        quads = [np.array([[0, 0], [outer[0, 0], 0], inner[0], [0, inner[0, 1]]])]
        for i in range(len(s) - 1):
            quads.append(np.array([outer[i], outer[i + 1], inner[i + 1], inner[i]]))
        return quads
    if params.kind == "bottle":
        r, hb, sh, rn, hn, hc = (
            d[k]
            for k in (
                "radius",
                "body_height",
                "shoulder",
                "neck_radius",
                "neck_height",
                "cap_height",
            )
        )
        rc = rn + 0.002
        pts = [(r, 0), (r, hb), (0.5 * (r + rn) + 0.004, hb + 0.6 * sh), (rn, hb + sh)]
        pts += [(rn, hb + sh + hn - hc), (rc, hb + sh + hn - hc), (rc, hb + sh + hn)]
        quads, z0, r0 = [], 0.0, pts[0][0]
        for r1, z1 in pts[1:]:
            if z1 > z0:
                quads.append(np.array([[0, z0], [r0, z0], [r1, z1], [0, z1]]))
            z0, r0 = z1, r1
        return quads
    if params.kind == "plate":
        r, t, rim = d["radius"], d["thickness"], d["rim_height"]
        return [
            np.array([[0, 0], [r - 0.012, 0], [r - 0.012, t], [0, t]]),
            np.array([[r - 0.014, 0], [r, 0], [r, t + rim], [r - 0.014, t + 0.3 * rim]]),
        ]
    if params.kind == "cylinder":
        return [np.array([[0, 0], [d["radius"], 0], [d["radius"], d["height"]], [0, d["height"]]])]
    if params.kind == "cone":
        return [
            np.array(
                [[0, 0], [d["radius"], 0], [0.3 * d["radius"], d["height"]], [0, d["height"]]]
            )
        ]
    raise ValueError(f"no profile for kind {params.kind!r}")


def _outline(quads: list[np.ndarray]) -> np.ndarray:
    """Closed outer boundary of the union of profile quads, via shapely-free polygon union."""
    # Build the outline with manifold's 2D cross sections (exact unions of polygons).
    import manifold3d

    section = manifold3d.CrossSection()
    for quad in quads:
        section = section + manifold3d.CrossSection([quad.astype(np.float64)])
    outline = np.asarray(max(section.to_polygons(), key=len), dtype=np.float64)
    # revolve wants an open profile from the axis back to the axis (counter-clockwise)
    on_axis = np.flatnonzero(outline[:, 0] < 1e-9)
    start = on_axis[np.argmin(outline[on_axis, 1])]
    outline = np.roll(outline, -start, axis=0)
    keep = np.concatenate([[True], outline[1:, 0] > 1e-9])
    end = np.flatnonzero(~keep)
    outline = outline[keep] if not len(end) else outline[: end[0] + 1]
    if outline[1, 1] > outline[0, 1] + 1e-12 and outline[1, 0] < 1e-9:
        raise ValueError("profile outline is not counter-clockwise")
    return outline


def _revolve_pieces(quad: np.ndarray) -> list[np.ndarray]:
    if quad[:, 0].min() <= 1e-9:  # touches the axis: the full revolution is convex
        angles = np.linspace(0, 2 * np.pi, 33)[:-1]
        return [_ring(quad, angles)]
    edges = np.linspace(0, 2 * np.pi, _WEDGES + 1)
    return [_ring(quad, np.linspace(a, b, 3)) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _ring(quad: np.ndarray, angles: np.ndarray) -> np.ndarray:
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    r, z = quad[:, 0][None, :], quad[:, 1][None, :]
    return np.stack(
        [(r * c).ravel(), (r * s).ravel(), np.broadcast_to(z, (len(angles), 4)).ravel()], 1
    )


def _handle(params: ShapeParams) -> tuple[trimesh.Trimesh, list[np.ndarray]]:
    d = params.dims
    a, b = d["handle_radius"], d["handle_tube"]
    zc = d["height"] * d["handle_z_frac"]
    r_at = d["radius"] + d["taper"] * d["handle_z_frac"]
    xc = r_at - 0.003  # torus centre just inside the wall, so the union is solid
    half = np.arccos(np.clip((r_at - 0.5 * d["wall"] - xc) / a, -1, 1))  # arc outside the wall
    phis = np.linspace(-half, half, _HANDLE_SEGMENTS + 1)
    tube = np.linspace(0, 2 * np.pi, 13)[:-1]
    pieces = []
    for p0, p1 in zip(phis[:-1], phis[1:], strict=True):
        pts = []
        for phi in np.linspace(p0, p1, 3):
            centre = np.array([xc + a * np.cos(phi), 0.0, zc + a * np.sin(phi)])
            radial = np.array([np.cos(phi), 0.0, np.sin(phi)])
            for t in tube:
                pts.append(centre + b * (np.cos(t) * radial + np.sin(t) * np.array([0, 1.0, 0])))
        pieces.append(np.array(pts))
    torus = trimesh.creation.torus(a, b, major_sections=48, minor_sections=16)
    torus.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    torus.apply_translation([xc, 0, zc])
    keep = trimesh.creation.box((2 * (a + b), 4 * b, 2 * (a + b) + 0.01))
    keep.apply_translation([r_at - 0.5 * d["wall"] + a + b, 0, zc])
    return trimesh.boolean.intersection([torus, keep], engine="manifold"), pieces


@dataclass(frozen=True)
class ObjectAsset:
    """Files and frames of one built instance (what :class:`SimWorld` loads).

    Attributes:
        params: the shape parameters it was built from.
        visual_path: OBJ of the watertight visual mesh, in the body (centre of mass) frame.
        collision_path: OBJ with one object per convex piece, in the body frame.
        com: (3,) centre of mass in the object frame: body frame = object frame shifted by it.
        extent: (3,) axis-aligned size of the mesh in the object frame, metres.
    """

    params: ShapeParams
    visual_path: Path
    collision_path: Path
    com: np.ndarray = field(repr=False)
    extent: np.ndarray = field(repr=False)


def default_cache_dir() -> Path:
    """``$EDF_ROS_CACHE`` or ``~/.cache/edf_ros``."""
    return Path(os.environ.get("EDF_ROS_CACHE", Path.home() / ".cache" / "edf_ros"))


def _atomic_write(path: Path, text: str) -> None:
    with atomic_open(path) as stream:
        stream.write(text)


def write_centred_asset(mesh, pieces, com, visual: Path, collision: Path, meta: Path) -> None:
    """Cache files of an object centred on its centre of mass (pybullet's link origin):
    the visual mesh, the convex pieces and the offset/extent metadata."""
    mesh.apply_translation(-com)
    _atomic_write(visual, trimesh.exchange.obj.export_obj(mesh, include_normals=True))
    _atomic_write(collision, pieces_to_obj([p - com for p in pieces]))
    extent = mesh.bounds[1] - mesh.bounds[0]
    _atomic_write(meta, json.dumps({"com": com.tolist(), "extent": extent.tolist()}))


def pieces_to_obj(pieces: list[np.ndarray]) -> str:
    """One OBJ ``o`` group per convex hull: pybullet loads it as a compound of hulls."""
    lines, offset = [], 1
    for i, points in enumerate(pieces):
        hull = trimesh.convex.convex_hull(points)
        lines.append(f"o piece{i}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in hull.vertices]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in hull.faces]
        offset += len(hull.vertices)
    return "\n".join(lines) + "\n"


def build_asset(params: ShapeParams, cache_dir: Path | None = None) -> ObjectAsset:
    """Build (or reuse from the cache) the meshes of ``params``.

    Files are keyed by :meth:`ShapeParams.key`, written atomically, so
    concurrent builders and crashed runs never leave a half file.
    """
    folder = Path(cache_dir or default_cache_dir()) / "procedural" / params.key()
    visual, collision, meta = folder / "visual.obj", folder / "collision.obj", folder / "meta.json"
    if not meta.exists():
        quads = _quads(params)
        outline = _outline(quads)
        mesh = trimesh.creation.revolve(outline, sections=48)
        if mesh.volume < 0:
            mesh.invert()
        pieces = [p for q in quads for p in _revolve_pieces(q)]
        if params.kind == "mug":
            handle_mesh, handle_pieces = _handle(params)
            mesh = trimesh.boolean.union([mesh, handle_mesh], engine="manifold")
            pieces += handle_pieces
        com = np.asarray(mesh.center_mass, dtype=np.float64)
        write_centred_asset(mesh, pieces, com, visual, collision, meta)
    info = json.loads(meta.read_text())
    return ObjectAsset(params, visual, collision, np.array(info["com"]), np.array(info["extent"]))
