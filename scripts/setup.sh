#!/usr/bin/env bash
# Set up xr1 on this machine: system packages, .venv, the Python packages, and xr1_msgs.
#
# Idempotent and quick when done: a stamp of every input is kept in .venv; when nothing
# changed, this exits in well under a second.
#
# On a machine with ROS 2 Jazzy sourced (ROS_DISTRO=jazzy), the system rclpy is used: the venv
# sees the system site-packages and the PyPI ROS wheels are NOT installed (never both).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
PYTHON_BIN=${PYTHON:-python3}
APT_LIST=scripts/apt-packages.txt

inputs_hash() {
  cat pyproject.toml scripts/setup.sh scripts/build_msgs.sh \
      ros_ws/src/xr1_msgs/package.xml ros_ws/src/xr1_msgs/CMakeLists.txt \
      ros_ws/src/xr1_msgs/cmake/*.cmake ros_ws/src/xr1_msgs/msg/*.msg \
      ros_ws/src/tf2_msgs/package.xml ros_ws/src/tf2_msgs/CMakeLists.txt ros_ws/src/tf2_msgs/msg/*.msg \
      $( [ -f "$APT_LIST" ] && echo "$APT_LIST" ) 2>/dev/null | sha256sum | cut -d' ' -f1
  echo "ros=${ROS_DISTRO:-pip}"
}
STAMP="$VENV/.xr1-setup-stamp"
WANT=$(inputs_hash)
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] && [ -x "$VENV/bin/python" ]; then
  exit 0
fi

echo "[setup] installing xr1 into $VENV"

# System libraries (headless EGL rendering for MuJoCo, ...), only those missing.
if [ -f "$APT_LIST" ]; then
  missing=()
  while read -r pkg; do
    pkg=${pkg%%#*}; pkg=$(echo "$pkg" | xargs)
    [ -z "$pkg" ] && continue
    dpkg -s "$pkg" >/dev/null 2>&1 || missing+=("$pkg")
  done < "$APT_LIST"
  if [ ${#missing[@]} -gt 0 ]; then
    if [ "$(id -u)" = 0 ]; then
      echo "[setup] apt-get install ${missing[*]}"
      apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}" >/dev/null
    else
      echo "[setup] missing system packages: ${missing[*]} (run: sudo apt-get install ${missing[*]})" >&2
      exit 1
    fi
  fi
fi

if [ "${ROS_DISTRO:-}" = "jazzy" ]; then
  echo "[setup] ROS 2 Jazzy is sourced: using its rclpy (venv with system site-packages)"
  [ -x "$VENV/bin/python" ] || "$PYTHON_BIN" -m venv --system-site-packages "$VENV"
  EXTRAS="dev"
else
  [ -x "$VENV/bin/python" ] || "$PYTHON_BIN" -m venv "$VENV"
  EXTRAS="ros,dev"
fi

LOG="$VENV/setup-pip.log"
pip_install() {  # quiet on success, the log's tail on failure
  "$VENV/bin/python" -m pip install -q "$@" > "$LOG" 2>&1 \
    || { tail -n 30 "$LOG" >&2; echo "[setup] pip install $* FAILED (log: $LOG)" >&2; exit 1; }
}
pip_install --upgrade pip
# torch==2.13.0 first, on its own: it is the CPU build on local disk.
pip_install "torch==2.13.0"
pip_install -e ".[$EXTRAS]"
"$VENV/bin/python" -c "import torch, mujoco, pinocchio, ruckig, transformers" \
  || { echo "[setup] Python packages failed to install" >&2; exit 1; }

if [ "${ROS_DISTRO:-}" = "jazzy" ]; then
  echo "[setup] on a Jazzy machine build xr1_msgs with colcon: cd ros_ws && colcon build && source install/setup.bash"
else
  bash scripts/build_msgs.sh
fi

echo "$WANT" > "$STAMP"
echo "[setup] done"
