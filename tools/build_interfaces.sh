#!/usr/bin/env bash
# Build edf_interfaces with colcon against the venv's ROS wheels, into install/,
# and make it importable from the venv (a .pth for the Python package, links for
# the shared libraries in .venv/lib, which the wheels' bootstrapper puts on
# LD_LIBRARY_PATH). Called by `make setup`; safe to re-run.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv="$root/.venv"
cd "$root"
# The interface build needs the venv as its ament/CMake prefix (FACTS.md).
export AMENT_PREFIX_PATH="$venv" CMAKE_PREFIX_PATH="$venv"
export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1 LD_LIBRARY_PATH="$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
"$venv/bin/colcon" --log-base log build \
  --base-paths edf_interfaces --build-base build --install-base install \
  --event-handlers console_cohesion- summary+ \
  --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF

site=$("$venv/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
pyver=$("$venv/bin/python" -c 'import sys; print(f"python{sys.version_info[0]}.{sys.version_info[1]}")')
prefix="$root/install/edf_interfaces"
echo "$prefix/lib/$pyver/site-packages" > "$site/edf_interfaces.pth"
for lib in "$prefix"/lib/lib*.so; do
  ln -sfn "$lib" "$venv/lib/$(basename "$lib")"
done
echo "edf_interfaces: built into $prefix and linked into $venv"
