"""The plot and info commands on real recordings (complete and truncated)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import episode_data as ep
import matplotlib.image as mpimg
import numpy as np
import pytest

from xr1_policy_node.recording import BagWriter

PY = sys.executable
STEPS = 90


@pytest.fixture(scope="module")
def bag(tmp_path_factory) -> Path:
    from rclpy.serialization import serialize_message

    path = tmp_path_factory.mktemp("plots") / "bag"
    writer = BagWriter(path, chunk_size=30_000)
    for topic in ep.TOPICS:
        writer.add_topic(topic, ep.TYPES[topic])
    for step in range(STEPS):
        for topic in ep.topics_at(step):
            writer.write(topic, serialize_message(ep.build(step, topic)),
                         100_000_000_000 + step * 33_333_333)
    writer.close()
    return path


def cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PY, "-m", "xr1_policy_node.recording", *args], capture_output=True,
                          text=True, timeout=180)


def assert_real_png(path: Path) -> None:
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", path
    img = mpimg.imread(path)
    assert img.shape[0] > 200 and img.shape[1] > 200, path
    assert np.ptp(img[..., :3]) > 0.2, f"{path} is blank"


def test_plot_command_writes_non_empty_pngs_and_a_summary(bag, tmp_path):
    out = cli("plot", str(bag), "--out", str(tmp_path / "plots"), "--quiet")
    assert out.returncode == 0, out.stderr
    for name in ("latency.png", "joints.png", "summary.png"):
        assert_real_png(tmp_path / "plots" / name)
    summary = (tmp_path / "plots" / "summary.md").read_text()
    assert f"/xr1/action_chunk: {len(range(0, STEPS, 5))}" in summary
    assert f"clamp events: {len(range(20, STEPS, 20))}" in summary  # clamps_total steps
    assert "late_chunk" in summary
    # EE paths need the kinematics package and the robot description; when they are there,
    # the plot is drawn, otherwise the summary says why not.
    if (tmp_path / "plots" / "ee_paths.png").exists():
        assert_real_png(tmp_path / "plots" / "ee_paths.png")
    else:
        assert "EE paths skipped" in summary


def test_info_and_plot_on_a_truncated_recording(bag, tmp_path):
    data = next(bag.glob("*.mcap")).read_bytes()
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "cut.mcap").write_bytes(data[: int(len(data) * 0.6)])
    info = cli("info", str(cut))
    assert info.returncode == 1 and "TRUNCATED" in info.stdout and "stopped:" in info.stdout
    out = cli("plot", str(cut), "--out", str(tmp_path / "plots"), "--quiet")
    assert out.returncode == 0, out.stderr
    assert_real_png(tmp_path / "plots" / "joints.png")
    assert "read stopped" in (tmp_path / "plots" / "summary.md").read_text()
    missing = cli("info", str(tmp_path / "nope"))
    assert missing.returncode == 2 and "does not exist" in missing.stderr
