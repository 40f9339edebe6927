"""The bridge over ROS 2 in real time with cameras: a `python -m sim_bridge` subprocess, a real
rclpy probe."""

from __future__ import annotations

import time

import numpy as np
import pytest
from sim_rosprobe import (
    CAMERA_TOPICS,
    FRAMES,
    ORDER,
    ROBOT,
    Probe,
    latest_position,
    start_bridge,
    stop_bridge,
    traj,
)

from xr1_msgs_py import image_to_numpy, stamp_to_sec


@pytest.fixture(scope="module")
def realtime_bridge():
    """Real-time pacing with the three cameras (the default configuration)."""
    proc = start_bridge("--speed", "1")
    probe = Probe()
    try:
        probe.wait_for(lambda: len(probe.images["ego"]) >= 3 and probe.joint_states, 90,
                       "first images and joint states")
        yield probe
    finally:
        probe.close()
        out = stop_bridge(proc)
        assert "Traceback" not in out, out


def test_cameras_arrive_at_the_set_rate_with_shape_frame_and_sim_stamps(realtime_bridge):
    probe = realtime_bridge
    with probe.lock:
        for k in probe.images:
            probe.images[k].clear()
        probe.joint_states.clear()
    probe.wait_sim(4.0, timeout=60)
    with probe.lock:
        images = {k: list(v) for k, v in probe.images.items()}
        js = list(probe.joint_states)
    for key in CAMERA_TOPICS:
        msgs = images[key]
        stamps = np.array([stamp_to_sec(m.header.stamp) for m in msgs])
        span = stamps[-1] - stamps[0]
        rate = (len(stamps) - 1) / span
        assert 12.0 <= rate <= 15.5, f"{key}: {rate:.1f} Hz in sim time"
        m = msgs[-1]
        assert (m.height, m.width, m.encoding) == (224, 224, "rgb8")
        assert m.header.frame_id == FRAMES[key]
        assert image_to_numpy(m).shape == (224, 224, 3)
    # rendering in its own thread does not slow the joint states below their 100 Hz
    js_stamps = np.array([stamp_to_sec(m.header.stamp) for m in js])
    js_rate = (len(js_stamps) - 1) / (js_stamps[-1] - js_stamps[0])
    assert js_rate >= 90.0, f"joint_states {js_rate:.1f} Hz with cameras on"
    assert np.all(np.diff(js_stamps) > 0)


def test_joint_states_in_yaml_order_and_at_the_home_posture(realtime_bridge):
    probe = realtime_bridge
    with probe.lock:
        msg = probe.joint_states[-1]
    assert list(msg.name) == ORDER
    assert len(msg.position) == len(msg.velocity) == len(msg.effort) == len(ORDER)
    home = ROBOT["home"]
    for name, q in zip(msg.name, msg.position, strict=True):
        assert q == pytest.approx(home.get(name, 0.0), abs=0.02), name


def test_images_change_when_the_robot_moves(realtime_bridge):
    probe = realtime_bridge
    with probe.lock:
        before = {k: image_to_numpy(v[-1]).astype(int) for k, v in probe.images.items()}
    names = ["head_pan", "left_arm_joint1", "right_arm_joint1"]
    target = [0.6, 0.6, 0.6]
    for _ in range(30):  # 1.5 s of a 20 Hz stream
        probe.pub_traj.publish(traj(names, target, 0.3))
        time.sleep(0.05)
    probe.wait_for(lambda: abs(latest_position(probe, "head_pan") - 0.6) < 0.05, 30, "head_pan")
    probe.wait_sim(0.5)
    with probe.lock:
        after = {k: image_to_numpy(v[-1]).astype(int) for k, v in probe.images.items()}
    for key in before:
        diff = np.abs(after[key] - before[key]).mean()
        assert diff > 2.0, f"{key} image barely changed ({diff:.2f})"
