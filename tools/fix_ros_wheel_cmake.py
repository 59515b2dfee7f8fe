"""Point the ROS wheels' exported CMake files at this venv's include folders.

The ros-jazzy-* wheels are built in a manylinux container, and the
``*__rosidl_generator_pyExport.cmake`` files they install still name that
container's Python and numpy include folders. CMake then refuses to build any
interface package against them ("non-existent path"). This rewrites those
paths in place; it is idempotent and must be re-run after any ROS wheel
install (``make setup`` does both).
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy

CONTAINER_PREFIX = re.compile(r"/opt/python/cp3\d+-cp3\d+")


def replacement_for(path: str) -> str:
    if "numpy" in path:
        return numpy.get_include()
    return sysconfig.get_paths()["include"]


def fix_file(cmake_file: Path) -> bool:
    text = cmake_file.read_text()
    pattern = re.compile(CONTAINER_PREFIX.pattern + r"[^\";)\s]*")
    fixed = pattern.sub(lambda m: replacement_for(m.group(0)), text)
    if fixed == text:
        return False
    cmake_file.write_text(fixed)
    return True


def main() -> int:
    share = Path(sys.prefix) / "share"
    changed = [f for f in share.glob("*/cmake/*.cmake") if fix_file(f)]
    print(f"fix_ros_wheel_cmake: rewrote {len(changed)} exported CMake file(s) under {share}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
