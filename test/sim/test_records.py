"""Demonstration records: round trip, atomic writes, clear errors on bad files."""

import numpy as np
import pytest

from edf_ros.geometry import PointCloud
from edf_ros.sim.demos import DemoRecord, RecordError, load_record, save_record


def _record() -> DemoRecord:
    rng = np.random.default_rng(0)

    def cloud(n, frame):
        return PointCloud(rng.normal(size=(n, 3)), rng.uniform(size=(n, 3)), frame)

    return DemoRecord(
        cloud(50, "world"),
        np.eye(4),
        cloud(20, "gripper"),
        cloud(40, "world"),
        np.diag([1.0, -1.0, -1.0, 1.0]),
        {"task": "mug", "seed": 7, "instance": {"kind": "mug"}},
    )


def test_round_trip(tmp_path):
    record = _record()
    save_record(record, tmp_path / "a.npz")
    loaded = load_record(tmp_path / "a.npz")
    for name in ("scene_pick", "grasp", "scene_place"):
        a, b = getattr(record, name), getattr(loaded, name)
        assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.rgb, b.rgb)
        assert a.frame_id == b.frame_id
    assert np.array_equal(loaded.pick_pose, record.pick_pose)
    assert np.array_equal(loaded.place_pose, record.place_pose)
    assert loaded.meta == record.meta and loaded.task == "mug" and loaded.seed == 7
    assert list(tmp_path.iterdir()) == [tmp_path / "a.npz"]  # no temporary files left


def test_truncated_record_gives_a_clear_error(tmp_path):
    path = tmp_path / "a.npz"
    save_record(_record(), path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(RecordError, match="a.npz.*not a readable demonstration"):
        load_record(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda a: a.pop("grasp_xyz"), "missing arrays"),
        (lambda a: a.update(format_version=np.int64(99)), "version 99"),
        (lambda a: a.pop("format_version"), "no format_version"),
        (lambda a: a.update(meta_json=np.str_("{oops")), "not valid JSON"),
        (lambda a: a.update(pick_pose=np.eye(3)), "pick_pose"),
        (lambda a: a.update(grasp_rgb=np.full((20, 3), 2.0, np.float32)), "grasp cloud"),
    ],
)
def test_malformed_records_give_clear_errors(tmp_path, change, message):
    path = tmp_path / "a.npz"
    save_record(_record(), path)
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    change(arrays)
    np.savez(path, **arrays)
    with pytest.raises(RecordError, match=message):
        load_record(path)


def test_missing_and_garbage_files(tmp_path):
    with pytest.raises(RecordError, match="no such"):
        load_record(tmp_path / "nope.npz")
    (tmp_path / "junk.npz").write_text("hello")
    with pytest.raises(RecordError, match="junk.npz"):
        load_record(tmp_path / "junk.npz")
