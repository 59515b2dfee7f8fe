"""atomic_open: the new file replaces the old one whole, or not at all."""

import pytest

from edf_ros.atomic import atomic_open


def test_a_finished_write_replaces_the_file_and_a_failed_one_leaves_it(tmp_path):
    path = tmp_path / "sub" / "state.json"
    with atomic_open(path) as stream:
        stream.write("old")
    assert path.read_text() == "old"
    with pytest.raises(RuntimeError, match="disk full"):
        with atomic_open(path) as stream:
            stream.write("half of the new")
            raise RuntimeError("disk full")
    assert path.read_text() == "old"
    assert sorted(p.name for p in path.parent.iterdir()) == ["state.json"]  # no temporary left
    with atomic_open(path, "wb", fsync=True) as stream:
        stream.write(b"new")
    assert path.read_bytes() == b"new"
