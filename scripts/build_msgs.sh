#!/usr/bin/env bash
# Build the rosidl packages the ROS 2 wheels in .venv lack, with CMake against those wheels, and
# install them into the venv prefix, so `from xr1_msgs.msg import ActionChunk` and
# `from tf2_msgs.msg import TFMessage` work in any venv process:
#   xr1_msgs  the stack's own interfaces
#   tf2_msgs  ROS 2 Jazzy's /tf messages (no PyPI wheel); its package and type names are the real
#             ones, so RViz / Foxglove recognise /tf and /tf_static
# (On a ROS 2 Jazzy machine use colcon for xr1_msgs, and the system's tf2_msgs: see docs/ROS.md.)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
# Overridable so a test can build from scratch into a throw-away prefix.
PREFIX=${XR1_MSGS_PREFIX:-$VENV}
BUILD=${XR1_MSGS_BUILD_DIR:-$ROOT/build/xr1_msgs}
# AMENT_PREFIX_PATH only for this build: the venv root is the ROS install prefix.
export AMENT_PREFIX_PATH="$VENV" CMAKE_PREFIX_PATH="$VENV" PATH="$VENV/bin:$PATH"
SITE="$PREFIX/lib/python3.11/site-packages"

build_package() {  # build_package NAME BUILD_DIR IMPORT_CHECK
  local name=$1 build=$2 check=$3
  rm -rf "$build" && mkdir -p "$build"
  echo "[build_msgs] configuring $name (log: $build/build.log)"
  if ! { cmake -S "ros_ws/src/$name" -B "$build" -DCMAKE_INSTALL_PREFIX="$PREFIX" \
          -DPython3_EXECUTABLE="$VENV/bin/python" -DBUILD_TESTING=OFF \
       && cmake --build "$build" -j "$(nproc)" && cmake --install "$build"; } > "$build/build.log" 2>&1; then
    tail -n 40 "$build/build.log" >&2
    echo "[build_msgs] $name FAILED (full log: $build/build.log)" >&2
    exit 1
  fi
  (cd /tmp && PYTHONPATH="$SITE" LD_LIBRARY_PATH="$PREFIX/lib:${LD_LIBRARY_PATH:-}" "$VENV/bin/python" -c \
    "import $name, sys; assert $name.__file__.startswith(sys.argv[1]), $name.__file__; $check" "$SITE") \
    || { echo "[build_msgs] built, but $name does not import from $SITE" >&2; exit 1; }
  echo "[build_msgs] $name installed into $PREFIX"
}

# XR1_MSGS_ONLY=1: xr1_msgs alone (the from-scratch test; tf2_msgs is built the same way).
if [ -z "${XR1_MSGS_ONLY:-}" ]; then
  build_package tf2_msgs "$(dirname "$BUILD")/tf2_msgs" "from tf2_msgs.msg import TFMessage, TF2Error"
fi
build_package xr1_msgs "$BUILD" "from xr1_msgs.msg import ActionChunk, PolicyStatus"
