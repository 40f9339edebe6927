"""The set-up itself: xr1_msgs builds from scratch, and `make setup` is quick when done."""

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_xr1_msgs_builds_from_scratch_into_a_fresh_prefix(tmp_path):
    prefix, build = tmp_path / "prefix", tmp_path / "build"
    # xr1_msgs only: tf2_msgs goes through the same build_package steps, and `make setup`
    # builds both into the venv (from scratch on a fresh clone, as CI runs it)
    env = dict(os.environ, XR1_MSGS_PREFIX=str(prefix), XR1_MSGS_BUILD_DIR=str(build),
               XR1_MSGS_ONLY="1")
    proc = subprocess.run(["bash", "scripts/build_msgs.sh"], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    site = prefix / "lib/python3.11/site-packages/xr1_msgs/msg"
    assert (site / "_action_chunk.py").is_file()
    assert (site / "_policy_status.py").is_file()
    assert (prefix / "share/xr1_msgs/msg/ActionChunk.msg").is_file()
    assert list((prefix / "lib").glob("libxr1_msgs__rosidl_typesupport_fastrtps_c.so"))
    assert not (prefix / "share/tf2_msgs").exists()


def test_installed_xr1_msgs_imports_without_environment_variables(tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k not in ("AMENT_PREFIX_PATH", "LD_LIBRARY_PATH", "PYTHONPATH", "CMAKE_PREFIX_PATH")}
    code = ("from xr1_msgs.msg import ActionChunk, PolicyStatus; "
            "m = ActionChunk(horizon=30, action_dim=19); print(m.horizon, PolicyStatus.MODE_ESTOP)")
    proc = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["30", "5"]


def test_setup_is_a_quick_no_op_when_done():
    def setup() -> str:
        proc = subprocess.run(["bash", "scripts/setup.sh"], cwd=ROOT, capture_output=True,
                              text=True, timeout=900)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout

    setup()  # brings the venv up to date if an input changed since the last set-up
    assert "[setup] installing" not in setup(), "setup re-installed although nothing changed"
