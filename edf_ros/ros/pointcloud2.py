"""The one sensor_msgs/PointCloud2 codec of edf_ros (sensor_msgs_py is not on PyPI).

Decoding accepts what real drivers send: fields in any order with any
``point_step`` padding; colour as one packed float32/uint32 ``rgb``/``rgba``
field (the PCL/ROS convention, 0x00RRGGBB), as separate ``r``, ``g``, ``b``
fields (uint8 or float), or absent; organized clouds (``height > 1``);
non-dense clouds, whose NaN points are dropped; big-endian data (converted).
Encoding writes xyz float32 plus packed ``rgb``, 16 bytes a point, dense.

Every malformed message raises :class:`PointCloud2Error` (a ``ValueError``)
whose message says what is wrong.
"""

from __future__ import annotations

import numpy as np
from sensor_msgs.msg import PointCloud2, PointField
from std_msgs.msg import Header

from edf_ros.geometry import PointCloud, PointCloudError

__all__ = ["PointCloud2Error", "cloud_to_msg", "msg_to_cloud"]

# PointField datatype constants -> numpy base types (little-endian forms).
_DATATYPES = {
    PointField.INT8: np.dtype("i1"),
    PointField.UINT8: np.dtype("u1"),
    PointField.INT16: np.dtype("<i2"),
    PointField.UINT16: np.dtype("<u2"),
    PointField.INT32: np.dtype("<i4"),
    PointField.UINT32: np.dtype("<u4"),
    PointField.FLOAT32: np.dtype("<f4"),
    PointField.FLOAT64: np.dtype("<f8"),
}

_ENCODED_DTYPE = np.dtype(
    {"names": ["x", "y", "z", "rgb"], "formats": ["<f4", "<f4", "<f4", "<u4"], "itemsize": 16}
)
_ENCODED_LAYOUT = [("x", PointField.FLOAT32), ("y", PointField.FLOAT32),
                   ("z", PointField.FLOAT32), ("rgb", PointField.FLOAT32)]  # fmt: skip


class PointCloud2Error(PointCloudError):
    """A PointCloud2 message cannot be decoded; the message says why."""


def cloud_to_msg(cloud: PointCloud, header: Header | None = None) -> PointCloud2:
    """Encode a :class:`PointCloud` as a dense, unorganized PointCloud2 (xyz + packed rgb)."""
    n = len(cloud)
    packed = np.empty(n, dtype=_ENCODED_DTYPE)
    packed["x"], packed["y"], packed["z"] = cloud.xyz.T
    rgb8 = np.round(cloud.rgb * 255).astype(np.uint32)
    packed["rgb"] = (rgb8[:, 0] << 16) | (rgb8[:, 1] << 8) | rgb8[:, 2]
    msg = PointCloud2()
    msg.header = header if header is not None else Header(frame_id=cloud.frame_id)
    if header is not None and not header.frame_id:
        msg.header.frame_id = cloud.frame_id
    msg.height, msg.width = 1, n
    # Fresh PointField objects per message: messages are mutable and must not share fields.
    msg.fields = [
        PointField(name=name, offset=4 * i, datatype=datatype, count=1)
        for i, (name, datatype) in enumerate(_ENCODED_LAYOUT)
    ]
    msg.is_bigendian = False
    msg.point_step = _ENCODED_DTYPE.itemsize
    msg.row_step = msg.point_step * n
    msg.is_dense = True
    msg.data = packed.tobytes()  # bytes, not an array: 100x faster assignment (FACTS.md)
    return msg


def _field_dtype(msg: PointCloud2) -> np.dtype:
    names, formats, offsets = [], [], []
    for field in msg.fields:
        if field.datatype not in _DATATYPES:
            raise PointCloud2Error(
                f"field '{field.name}' has unsupported datatype {field.datatype}"
            )
        base = _DATATYPES[field.datatype]
        if msg.is_bigendian:
            base = base.newbyteorder(">")
        count = max(int(field.count), 1)
        end = field.offset + base.itemsize * count
        if end > msg.point_step:
            raise PointCloud2Error(
                f"field '{field.name}' ends at byte {end}, beyond point_step {msg.point_step}"
            )
        names.append(field.name)
        formats.append(base if count == 1 else (base, count))
        offsets.append(field.offset)
    try:
        return np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": msg.point_step}
        )
    except ValueError as error:  # overlapping fields
        raise PointCloud2Error(f"invalid field layout: {error}") from error


def _colour(points: np.ndarray, names: set[str]) -> np.ndarray | None:
    packed_name = "rgb" if "rgb" in names else "rgba" if "rgba" in names else None
    if packed_name is not None:
        raw = points[packed_name]
        if raw.dtype.kind == "f":  # packed float32: reinterpret the bits
            raw = raw.astype(raw.dtype.newbyteorder("<"), copy=False).view("<u4")
        raw = raw.astype(np.uint32)
        channels = np.stack(((raw >> 16) & 0xFF, (raw >> 8) & 0xFF, raw & 0xFF), axis=1)
        return channels.astype(np.float32) / 255.0
    if {"r", "g", "b"} <= names:
        channels = np.stack([points[c] for c in "rgb"], axis=1)
        if channels.dtype.kind == "f":
            # float channels: [0, 1] or [0, 255] by convention of the source
            channels = channels / 255.0 if np.nanmax(channels, initial=0) > 1.0 else channels
            return np.clip(np.nan_to_num(channels.astype(np.float32)), 0.0, 1.0)
        return channels.astype(np.float32) / 255.0
    return None


def msg_to_cloud(msg: PointCloud2, max_points: int | None = None) -> PointCloud:
    """Decode a PointCloud2 into a :class:`PointCloud` in ``msg.header.frame_id``.

    Args:
        msg: the message.
        max_points: refuse messages with more points than this (None: no limit).

    Raises:
        PointCloud2Error: inconsistent sizes, missing x/y/z, unsupported
            datatypes, or more points than ``max_points``.
    """
    n = int(msg.width) * int(msg.height)
    if max_points is not None and n > max_points:
        raise PointCloud2Error(f"cloud has {n} points, more than the limit of {max_points}")
    field_names = [f.name for f in msg.fields]
    repeated = sorted({name for name in field_names if field_names.count(name) > 1})
    if repeated:
        raise PointCloud2Error(f"field(s) {repeated} appear twice")
    names = set(field_names)
    missing = {"x", "y", "z"} - names
    if missing:
        raise PointCloud2Error(f"cloud has no field(s) {sorted(missing)}; fields: {sorted(names)}")
    if n and msg.point_step <= 0:
        raise PointCloud2Error(f"point_step must be > 0, got {msg.point_step}")
    if n and msg.row_step < msg.point_step * msg.width:
        raise PointCloud2Error(
            f"row_step {msg.row_step} is smaller than point_step * width "
            f"({msg.point_step} * {msg.width})"
        )
    expected = int(msg.row_step) * int(msg.height)
    data = msg.data
    if len(data) != expected:
        raise PointCloud2Error(
            f"data has {len(data)} bytes, expected row_step * height = {expected} "
            f"({msg.height} rows of {msg.row_step} bytes)"
        )
    if n == 0:
        return PointCloud(np.zeros((0, 3), np.float32), frame_id=msg.header.frame_id)
    dtype = _field_dtype(msg)
    buffer = np.frombuffer(bytes(data) if not isinstance(data, bytes) else data, dtype=np.uint8)
    # Rows may carry padding past width * point_step: slice each row first.
    rows = buffer.reshape(msg.height, msg.row_step)[:, : msg.point_step * msg.width]
    points = np.ascontiguousarray(rows).view(dtype).reshape(-1)
    xyz = np.stack([points[c] for c in "xyz"], axis=1).astype(np.float32)
    rgb = _colour(points, names)
    finite = np.isfinite(xyz).all(axis=1)
    if not finite.all():
        xyz = xyz[finite]
        rgb = rgb[finite] if rgb is not None else None
    return PointCloud(xyz, rgb, frame_id=msg.header.frame_id)
