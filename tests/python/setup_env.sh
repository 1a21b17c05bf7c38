#!/usr/bin/env bash
# Sets up the Python side of the interop tests, once: a venv with rclpy (Fast DDS), the MCAP
# readers, and the colcon-built msg/ package (wheel_rail_msgs). Idempotent: does nothing when
# the stamp matches requirements.txt and msg/.
#   usage: tests/python/setup_env.sh [PYENV_DIR]   (default: target/pyenv)
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../.." && pwd)"
env_dir="${1:-$root/target/pyenv}"
ws="$env_dir/msg_ws"
stamp="$env_dir/.stamp"
want="$(cat "$here/requirements.txt" "$here/constraints.txt" "$here/setup_env.sh" "$root"/msg/package.xml "$root"/msg/CMakeLists.txt "$root"/msg/msg/*.msg | sha256sum | cut -c1-16)"
if [[ -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
  exit 0
fi
python3 -c 'import sys; assert sys.version_info[:2] == (3, 11), "CPython 3.11 is needed (ROS 2 wheels are cp311)"'
python3 -m venv "$env_dir"
"$env_dir/bin/pip" install --quiet --upgrade pip
"$env_dir/bin/pip" install --quiet -r "$here/requirements.txt" -c "$here/constraints.txt"
# The wheels' exported CMake files bake in the build machine's Python include dirs.
py_inc="$("$env_dir/bin/python" -c 'import sysconfig; print(sysconfig.get_paths()["include"])')"
np_inc="$("$env_dir/bin/python" -c 'import numpy; print(numpy.get_include())')"
# (Nothing left to rewrite when an existing venv is set up again: grep then finds no file.)
{ grep -rl /opt/python/cp311-cp311 "$env_dir"/share/*/cmake 2>/dev/null || true; } | while read -r f; do
  sed -i -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_inc#g" \
         -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/core/include#$np_inc#g" \
         -e "s#/opt/python/cp311-cp311/include/python3.11#$py_inc#g" "$f"
done
rm -rf "$ws" && mkdir -p "$ws/src" && cp -r "$root/msg" "$ws/src/wheel_rail_msgs"
(
  cd "$ws"
  # shellcheck disable=SC1091
  source "$env_dir/bin/activate"
  export AMENT_PREFIX_PATH="$env_dir" CMAKE_PREFIX_PATH="$env_dir"
  colcon build --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$env_dir/bin/python" > build.log 2>&1 \
    || { tail -50 build.log >&2; exit 1; }
)
echo "$want" > "$stamp"
