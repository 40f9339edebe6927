"""The bridge over ROS 2 faster than real time: commands, /clock, reset, rejections; a
`python -m sim_bridge` subprocess and a real rclpy probe."""

from __future__ import annotations

import math
import time

import pytest
from geometry_msgs.msg import Twist
from sim_rosprobe import ORDER, Probe, latest_position, start_bridge, stop_bridge, traj
from std_msgs.msg import String

from xr1_msgs_py import stamp_to_sec


@pytest.fixture(scope="module")
def fast_bridge():
    """3x faster than real time, no cameras: what CI uses for long scenarios. The command
    watchdog is 1.5 s of sim time (0.5 s of wall time at 3x): these tests publish at a wall
    pace, and at the default 0.5 s (0.17 s of wall time) one stall of this test process on a
    loaded machine zeroed the base for part of the distance test (0.48 m instead of 0.6)."""
    proc = start_bridge("--speed", "3", "--no-cameras", "--seed", "5", "--ros-args", "-p",
                        "watchdog_timeout_ms:=1500.0")
    probe = Probe()
    try:
        probe.wait_for(lambda: probe.joint_states and probe.task, 60, "bridge start")
        yield probe
    finally:
        probe.close()
        out = stop_bridge(proc)
        assert "Traceback" not in out, out


def test_faster_than_real_time_with_clock(fast_bridge):
    probe = fast_bridge
    probe.wait_sim(1.0)
    with probe.lock:
        (w0, s0) = probe.clock[-1]
    time.sleep(3.0)
    with probe.lock:
        (w1, s1) = probe.clock[-1]
    factor = (s1 - s0) / (w1 - w0)
    assert factor > 1.5, f"sim ran at {factor:.2f}x real time with --speed 3"
    with probe.lock:
        js = probe.joint_states[-1]
    assert abs(stamp_to_sec(js.header.stamp) - s1) < 0.5  # stamped with sim time


def test_trajectory_stream_drives_a_joint_to_target(fast_bridge):
    probe = fast_bridge
    start = latest_position(probe, "left_arm_joint4")
    target = start + 0.4
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        probe.pub_traj.publish(traj(["left_arm_joint4"], [target], 0.2))
        time.sleep(0.03)
        if abs(latest_position(probe, "left_arm_joint4") - target) < 0.01:
            break
    assert latest_position(probe, "left_arm_joint4") == pytest.approx(target, abs=0.01)


def test_cmd_vel_moves_the_base_by_the_expected_distance(fast_bridge):
    probe = fast_bridge
    with probe.lock:
        probe.joint_states.clear()
    t0 = probe.sim_time()
    # Backwards, away from the table: driving forward, the torso column meets the table top
    # after 0.25 m (~1.25 s) and the base stops there.
    while probe.sim_time() - t0 < 3.0:  # 0.2 m/s backwards for 3 s of sim time
        tw = Twist()
        tw.linear.x = -0.2
        probe.pub_twist.publish(tw)
        time.sleep(0.02)
    probe.pub_twist.publish(Twist())
    probe.wait_sim(1.0)
    with probe.lock:
        js = list(probe.joint_states)
    ix, iy = ORDER.index("base_x"), ORDER.index("base_y")
    moving = [m for m in js if m.velocity[ix] < -0.1]
    assert len(moving) > 100, f"the base barely moved: {len(moving)} of {len(js)} states moving"
    a, b = moving[0], moving[-1]
    dt = stamp_to_sec(b.header.stamp) - stamp_to_sec(a.header.stamp)
    moved = b.position[ix] - a.position[ix]
    assert moved == pytest.approx(-0.2 * dt, rel=0.05, abs=0.01), (moved, dt)
    assert abs(b.position[iy] - a.position[iy]) < 0.01
    assert js[-1].velocity[ix] == pytest.approx(0.0, abs=0.01)  # stopped again


def test_malformed_commands_are_rejected_and_counted(fast_bridge):
    probe = fast_bridge
    probe.wait_for(lambda: probe.stats, 20, "/sim/stats")
    with probe.lock:
        before = probe.stats[-1]["rejected"]
    hold = latest_position(probe, "right_arm_joint2")
    bad = [
        traj(["no_such_joint"], [0.0], 0.1),
        traj(["right_arm_joint2"], [math.nan], 0.1),
        traj(["right_arm_joint2"], [math.inf], 0.1),
        traj(["right_arm_joint2"], [42.0], 0.1),
        traj(["right_arm_joint2", "right_arm_joint3"], [0.1], 0.1),
    ]
    non_increasing = traj(["right_arm_joint2"], [0.1], 0.2)
    non_increasing.points.append(non_increasing.points[0])
    bad.append(non_increasing)
    for msg in bad:
        probe.pub_traj.publish(msg)
        time.sleep(0.05)
    tw = Twist()
    tw.linear.x = float("nan")
    probe.pub_twist.publish(tw)
    probe.wait_for(lambda: probe.stats[-1]["rejected"] >= before + len(bad) + 1, 20,
                   "the rejections to be counted")
    with probe.lock:
        stats = probe.stats[-1]
    assert stats["rejected"] == before + len(bad) + 1
    assert {"unknown_joint", "non_finite", "out_of_range", "malformed", "bad_timing"} <= set(
        stats["rejected_by_reason"])
    assert latest_position(probe, "right_arm_joint2") == pytest.approx(hold, abs=0.01)


def test_reset_starts_a_new_episode_with_its_instruction(fast_bridge):
    probe = fast_bridge
    with probe.lock:
        first = probe.task[-1]
    assert first["instruction"] == f"put the {first['target']} cube in the bin"
    probe.pub_reset.publish(String(data='{"seed": 9, "target": "green"}'))
    probe.wait_for(lambda: probe.task[-1]["episode_id"] == first["episode_id"] + 1, 20,
                   "the new episode on /sim/task")
    with probe.lock:
        task = probe.task[-1]
        success = probe.success[-1]
    assert task["seed"] == 9 and task["target"] == "green"
    assert task["instruction"] == "put the green cube in the bin"
    assert task["timeout_s"] == 60.0 and task["target_object"] == "green_cube"
    assert success is False

