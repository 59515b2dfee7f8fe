"""PointCloud2 codec: round trips, the layouts real drivers send, and malformed input."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import PointCloud2, PointField

from edf_ros.geometry import PointCloud
from edf_ros.ros.pointcloud2 import PointCloud2Error, cloud_to_msg, msg_to_cloud

F32, U8 = PointField.FLOAT32, PointField.UINT8


def make_msg(records: np.ndarray, datatypes: dict[str, int], height=1, row_pad=0, **kwargs):
    """A PointCloud2 holding a numpy structured array, laid out as the array is."""
    fields = [
        PointField(name=name, offset=records.dtype.fields[name][1], datatype=dt, count=1)
        for name, dt in datatypes.items()
    ]
    width = records.size // height
    rows = records.reshape(height, width)
    row_bytes = [r.tobytes() + b"\0" * row_pad for r in rows]
    msg = PointCloud2(height=height, width=width, fields=fields, point_step=records.dtype.itemsize)
    msg.row_step = msg.point_step * width + row_pad
    msg.data = b"".join(row_bytes)
    msg.header.frame_id = "world"
    msg.is_bigendian = records.dtype.fields["x"][0].byteorder == ">"
    for key, value in kwargs.items():
        setattr(msg, key, value)
    return msg


clouds = st.integers(0, 300).flatmap(
    lambda n: st.tuples(
        st.just(n),
        st.integers(0, 2**32 - 1),
    )
)


@settings(max_examples=40, deadline=None)
@given(clouds)
def test_round_trip(params):
    n, seed = params
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (n, 3)) / 255.0
    cloud = PointCloud(rng.normal(0, 10, (n, 3)), rgb, "camera_link")
    back = msg_to_cloud(cloud_to_msg(cloud))
    assert back.frame_id == "camera_link"
    np.testing.assert_array_equal(back.xyz, cloud.xyz)
    np.testing.assert_allclose(back.rgb, cloud.rgb, atol=1e-6)


def test_separate_uint8_channels_with_padding_and_any_order():
    dtype = np.dtype(
        {
            "names": ["b", "g", "r", "x", "y", "z"],
            "formats": ["u1"] * 3 + ["<f4"] * 3,
            "offsets": [0, 1, 2, 8, 12, 16],
            "itemsize": 32,
        }
    )
    records = np.zeros(5, dtype)
    records["x"] = np.arange(5)
    records["r"], records["g"], records["b"] = 255, 128, 0
    cloud = msg_to_cloud(
        make_msg(records, {"b": U8, "g": U8, "r": U8, "x": F32, "y": F32, "z": F32})
    )
    np.testing.assert_array_equal(cloud.xyz[:, 0], np.arange(5))
    np.testing.assert_allclose(cloud.rgb[0], [1.0, 128 / 255, 0.0])


def test_no_colour_gives_grey_and_packed_rgb_float_is_read_bitwise():
    records = np.zeros(3, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")]))
    assert (msg_to_cloud(make_msg(records, {"x": F32, "y": F32, "z": F32})).rgb == 0.5).all()
    packed = np.zeros(1, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")]))
    packed["rgb"] = 0x00FF8000
    cloud = msg_to_cloud(make_msg(packed, {"x": F32, "y": F32, "z": F32, "rgb": F32}))
    np.testing.assert_allclose(cloud.rgb[0], [1.0, 128 / 255, 0.0])


def test_non_dense_cloud_drops_nan_points_and_organized_rows_with_padding():
    records = np.zeros(12, np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4")]))
    records["x"] = np.arange(12)
    records["z"][[3, 7]] = np.nan
    msg = make_msg(records, {"x": F32, "y": F32, "z": F32}, height=3, row_pad=6, is_dense=False)
    cloud = msg_to_cloud(msg)
    assert len(cloud) == 10
    np.testing.assert_array_equal(cloud.xyz[:, 0], [0, 1, 2, 4, 5, 6, 8, 9, 10, 11])


def test_big_endian_is_converted():
    records = np.zeros(4, np.dtype([("x", ">f4"), ("y", ">f4"), ("z", ">f4"), ("rgb", ">u4")]))
    records["y"] = [1.5, -2.0, 3.25, 0.0]
    records["rgb"] = 0x000000FF
    cloud = msg_to_cloud(
        make_msg(records, {"x": F32, "y": F32, "z": F32, "rgb": PointField.UINT32})
    )
    np.testing.assert_array_equal(cloud.xyz[:, 1], [1.5, -2.0, 3.25, 0.0])
    np.testing.assert_allclose(cloud.rgb[:, 2], 1.0)


def test_empty_cloud_decodes_to_empty():
    cloud = msg_to_cloud(cloud_to_msg(PointCloud(np.zeros((0, 3)), frame_id="world")))
    assert cloud.is_empty and cloud.frame_id == "world"


def good_msg(n=10):
    rng = np.random.default_rng(0)
    return cloud_to_msg(PointCloud(rng.normal(size=(n, 3)), rng.uniform(size=(n, 3)), "world"))


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (lambda m: setattr(m, "data", bytes(m.data)[:-5]), "expected row_step"),
        (
            lambda m: setattr(m, "fields", [f for f in m.fields if f.name != "z"]),
            r"no field\(s\) \['z'\]",
        ),
        (lambda m: setattr(m.fields[0], "datatype", 42), "unsupported datatype 42"),
        (lambda m: setattr(m.fields[3], "offset", 14), "beyond point_step"),
        (lambda m: setattr(m.fields[1], "name", "x"), "appear twice"),
        (lambda m: setattr(m, "row_step", 4), "row_step"),
        (lambda m: setattr(m, "point_step", 0), "point_step"),
    ],
)
def test_malformed_messages_raise_one_clear_error(corrupt, message):
    msg = good_msg()
    corrupt(msg)
    with pytest.raises(PointCloud2Error, match=message):
        msg_to_cloud(msg)


def test_point_limit_is_enforced():
    with pytest.raises(PointCloud2Error, match="more than the limit of 5"):
        msg_to_cloud(good_msg(10), max_points=5)
    assert len(msg_to_cloud(good_msg(10), max_points=10)) == 10


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 159), st.booleans())
def test_any_wrong_data_length_is_rejected(cut, grow):
    msg = good_msg(10)
    data = bytes(msg.data)
    msg.data = data + b"\0" * cut if grow else data[:-cut]
    with pytest.raises(PointCloud2Error):
        msg_to_cloud(msg)
