#!/usr/bin/env bash
# Build the xr1_msgs rosidl package with CMake against the ROS 2 wheels in .venv and install
# it into the venv prefix, so `from xr1_msgs.msg import ActionChunk` works in any venv process.
# (On a ROS 2 Jazzy machine use colcon instead: see docs/ROS.md.)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
# Overridable so a test can build from scratch into a throw-away prefix.
PREFIX=${XR1_MSGS_PREFIX:-$VENV}
BUILD=${XR1_MSGS_BUILD_DIR:-$ROOT/build/xr1_msgs}
rm -rf "$BUILD" && mkdir -p "$BUILD"
# AMENT_PREFIX_PATH only for this build: the venv root is the ROS install prefix.
export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
echo "[build_msgs] configuring xr1_msgs (log: $BUILD/build.log)"
if ! { cmake -S ros_ws/src/xr1_msgs -B "$BUILD" -DCMAKE_INSTALL_PREFIX="$PREFIX" \
        -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
     && cmake --build "$BUILD" -j "$(nproc)" && cmake --install "$BUILD"; } > "$BUILD/build.log" 2>&1; then
  tail -n 40 "$BUILD/build.log" >&2
  echo "[build_msgs] FAILED (full log: $BUILD/build.log)" >&2
  exit 1
fi
SITE="$PREFIX/lib/python3.11/site-packages"
(cd /tmp && PYTHONPATH="$SITE" LD_LIBRARY_PATH="$PREFIX/lib:${LD_LIBRARY_PATH:-}" "$VENV/bin/python" -c \
  "import xr1_msgs, sys; assert xr1_msgs.__file__.startswith(sys.argv[1]), xr1_msgs.__file__; from xr1_msgs.msg import ActionChunk, PolicyStatus" "$SITE") \
  || { echo "[build_msgs] built, but xr1_msgs does not import from $SITE" >&2; exit 1; }
echo "[build_msgs] xr1_msgs installed into $PREFIX"
