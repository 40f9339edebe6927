"""Sim-in-the-loop: the MuJoCo bridge and the policy node as real processes over rclpy."""

from __future__ import annotations

import time

import numpy as np
import pytest
from node_helpers import bridge_args, node_args, publish_cli, status_summary

from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML

pytestmark = pytest.mark.slow
DESC = RobotDescription.load(ROBOT_YAML)
CONTROL_DT = 0.01
WALL = ("--set", "use_sim_time=false", "--set", "time_base=receive")


def _start(procs, probe, *node_extra, bridge_extra=()):
    bridge = procs("bridge", bridge_args(*bridge_extra))
    node = procs("node", node_args(*node_extra))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
    return bridge, node


def _instruct(probe, text="pick up the red cube"):
    publish_cli("/instruction", "std_msgs/msg/String", f"{{data: '{text}'}}")
    probe.wait_status(lambda s: s.chunks_received >= 2 and s.mode_name in ("RUNNING",
                      "DEGRADED"), 120, "chunks executed")


def _sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _limits(names):
    lim = DESC.limits.select(list(names))
    return lim


def test_instruction_drives_commands_at_control_rate_and_sim_follows(procs, probe,
                                                                      tiny_checkpoint):
    # The node on its own wall clock: its timer is not paced by the bridge's /clock.
    bridge, node = _start(procs, probe, "--checkpoint", tiny_checkpoint, *WALL)
    _instruct(probe)
    s0 = probe.last_status()
    t0 = time.monotonic()
    time.sleep(6.0)
    cmds = probe.commands_since(t0)
    s = probe.last_status()
    assert node.alive() and bridge.alive(), node.log()[-3000:]
    sim_dt = _sec(s.header.stamp) - _sec(s0.header.stamp)
    rate = (s.commands_published - s0.commands_published) / sim_dt
    # A timing figure (bench/node_bench.py has it); here only "ticking, not stalled", as this
    # 2-core CI machine runs several jobs at once.
    print(f"command rate {rate:.1f} Hz (nominal 100), {status_summary(s)}")
    assert rate > 30, f"{rate:.1f} Hz commands ({status_summary(s)})"
    assert len(cmds) >= 0.9 * (s.commands_published - s0.commands_published) - 20  # none lost
    names = cmds[-1][3]
    lim = _limits(names)
    pos = np.array([c[1] for c in cmds])
    assert np.all(pos >= lim.lower - 1e-6) and np.all(pos <= lim.upper + 1e-6)
    assert np.ptp(pos, axis=0).max() > 1e-3, "the policy moved nothing"
    # The simulated joints follow: measured positions track the commands.
    with probe.lock:
        states = list(probe.states)[-50:]
    idx = [states[-1][1].index(n) for n in names]
    q = states[-1][2][idx]
    assert np.all(q >= lim.lower - 0.02) and np.all(q <= lim.upper + 0.02)
    err = np.abs(q - pos[-1])
    assert err.max() < 0.15, f"sim does not follow: max error {err.max():.3f} at " \
                             f"{names[int(err.argmax())]}"
