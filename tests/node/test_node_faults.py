"""Faults and bad input, sim-in-the-loop: the node keeps running, holds, reports, recovers."""

from __future__ import annotations

import shutil
import signal
import struct
import threading
import time

import numpy as np
import pytest
from node_helpers import (
    SCRIPTED,
    bridge_args,
    node_args,
    publish_cli,
    status_summary,
    wait_until,
)

from xr1_msgs_py import qos

pytestmark = pytest.mark.slow
WALL = ("--set", "use_sim_time=false", "--set", "time_base=receive")
RUN = ("RUNNING", "DEGRADED")


def _instruct(probe, text="pick up the red cube"):
    publish_cli("/instruction", "std_msgs/msg/String", f"{{data: '{text}'}}")
    return probe.wait_status(lambda s: s.chunks_received >= 2 and s.mode_name in RUN, 120,
                             "chunks executed")


def _fault(probe, code, timeout=10.0):
    return probe.wait_status(lambda s: code in s.faults, timeout, f"fault {code}")


# The fault gates below serve the scripted policy (SCRIPTED): what they test happens in the
# node before and after inference (input checks, e-stop, staleness, a restarted sim), and a
# model load would cost each a torch import. tests/node/test_node_sim.py serves the tiny
# checkpoint.


def test_bad_inputs_estop_and_bridge_restart(procs, probe):
    from sensor_msgs.msg import Image, JointState
    from std_msgs.msg import String

    bridge = procs("bridge", bridge_args())
    node = procs("node", node_args(*SCRIPTED))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
    episode = _instruct(probe).episode_id
    n = probe.node
    img_pub = n.create_publisher(Image, "/camera/ego/image_raw", qos.SENSOR_QOS)
    js_pub = n.create_publisher(JointState, "/joint_states", qos.SENSOR_QOS)
    instr_pub = n.create_publisher(String, "/instruction", qos.INSTRUCTION_QOS)
    time.sleep(1.0)  # discovery of the new publishers

    # --- bad input: each one reported, none stops the node
    bad = Image(height=100, width=100, encoding="rgb8", step=300, data=bytes(30000))
    img_pub.publish(bad)
    _fault(probe, "bad_image:ego")
    mono = Image(height=224, width=224, encoding="mono8", step=224, data=bytes(224 * 224))
    for _ in range(3):
        img_pub.publish(mono)
    _fault(probe, "bad_image:ego")
    js_pub.publish(JointState(name=["base_x", "torso_lift"], position=[0.0, 0.1]))
    _fault(probe, "bad_joint_state")
    instr_pub.publish(String(data="a" * 100_000))
    _fault(probe, "instruction_too_long")
    raw = b"\x00\x01\x00\x00" + struct.pack("<I", 5) + b"go\xff\xfe\x00"  # invalid UTF-8
    instr_pub.publish(raw)
    s = _fault(probe, "instruction_bad_utf8")
    assert s.episode_id == episode and s.instruction == "pick up the red cube"
    assert node.alive()
    probe.wait_status(lambda s: s.mode_name in RUN, 60, "running again after bad input")

    # --- e-stop: a hold command at once, latched
    t_stop = time.monotonic()
    probe.publish_estop(True)
    first = wait_until(lambda: next((c for c in probe.commands_since(t_stop)
                                     if not np.any(c[2])), None), 5, "a hold command")
    latency = first[0] - t_stop
    print(f"e-stop: first hold command {1e3 * latency:.1f} ms after publication")
    moving_before_hold = [c for c in probe.commands_since(t_stop) if c[0] < first[0]]
    # At most the ticks in flight while the e-stop callback waited for the callback thread
    # (a few on a loaded machine; the hold itself is published from the callback).
    assert len(moving_before_hold) <= 5
    time.sleep(1.5)
    after = probe.commands_since(first[0])
    assert len(after) > 20
    assert all(np.allclose(c[1], first[1]) and not np.any(c[2]) for c in after)
    s = probe.wait_status(lambda s: s.mode_name == "ESTOP", 5, "ESTOP status")
    assert s.estop and "estop" in s.faults
    probe.publish_estop(False)
    probe.wait_status(lambda s: s.mode_name in RUN, 90, "running after release")

    # --- the bridge dies and comes back: the node survives and resumes
    bridge.stop(signal.SIGKILL)
    probe.wait_status(lambda s: "clock_stalled" in s.faults or "stale:joint_states" in s.faults,
                      15, "stall reported")
    time.sleep(2.0)
    assert node.alive(), node.log()[-2000:]
    t_back = time.monotonic()
    procs("bridge2", bridge_args())
    # The episode goes on on the restarted sim (its clock started again at 0).
    probe.wait_status(lambda s: s.mode_name in RUN and s.chunks_received > 0
                      and not ({"clock_stalled", "stale:joint_states"} & set(s.faults)),
                      150, "running on the restarted bridge")
    t_run = time.monotonic()
    time.sleep(2.0)
    assert len(probe.commands_since(t_run)) > 50, f"{time.monotonic() - t_back:.0f} s"
    assert node.alive()


class _Camera:
    """Publishes 224x224 rgb8 frames at 15 Hz on a topic until stopped."""

    def __init__(self, node, topic: str) -> None:
        from sensor_msgs.msg import Image

        self._pub = node.create_publisher(Image, topic, qos.SENSOR_QOS)
        self._msg = Image(height=224, width=224, encoding="rgb8", step=672,
                          data=bytes(224 * 224 * 3))
        self.on = threading.Event()
        self.on.set()
        self._stop = False
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()

    def _run(self) -> None:
        while not self._stop:
            if self.on.is_set():
                self._pub.publish(self._msg)
            time.sleep(1 / 15)

    def close(self) -> None:
        self._stop = True
        self._t.join(timeout=2)


def test_camera_drop_holds_within_staleness_and_recovers(procs, probe):
    procs("bridge", bridge_args())
    node = procs("node", node_args(*SCRIPTED, *WALL, "--ros-args", "-r",
                                   "/camera/ego/image_raw:=/test/ego_camera"))
    cam = _Camera(probe.node, "/test/ego_camera")
    try:
        probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
        _instruct(probe)
        t_drop = time.monotonic()
        cam.on.clear()
        s = probe.wait_status(lambda s: s.mode_name == "HOLDING", 5, "hold on camera drop")
        held_after = time.monotonic() - t_drop
        print(f"camera drop: HOLDING reported {1e3 * held_after:.0f} ms after the last frame "
              "(staleness limit 500 ms, status at 5 Hz)")
        assert "stale:ego" in s.faults and held_after < 0.5 + 1.0
        time.sleep(1.5)
        with probe.lock:
            twists = [t for t in probe.twists if t[0] > time.monotonic() - 0.5]
        cmds = probe.commands_since(time.monotonic() - 0.5)
        assert twists and all(t[1:] == (0.0, 0.0, 0.0) for t in twists)
        assert cmds and np.abs(cmds[-1][2]).max() < 1e-3  # came to rest
        cam.on.set()
        probe.wait_status(lambda s: s.mode_name in RUN, 60, "running after the camera is back")
        assert node.alive()
        # SIGTERM: a clean exit that leaves the robot holding (last command: zero velocity).
        t_term = time.monotonic()
        assert node.stop(signal.SIGTERM) == 0
        time.sleep(0.5)
        last = probe.commands_since(t_term)[-1]
        assert not np.any(last[2]) and "robot left holding" in node.log()
    finally:
        cam.close()


def _nan_checkpoint(src: str, dst) -> str:
    from safetensors import safe_open
    from safetensors.numpy import save_file

    shutil.copytree(src, dst)
    path = f"{dst}/model.safetensors"
    with safe_open(path, "np") as f:
        meta = f.metadata()
        tensors = {k: f.get_tensor(k) for k in f.keys()}  # noqa: SIM118 - safe_open API
    tensors["action_expert.action_output_layer.layers.2.weight"][:] = np.nan
    save_file(tensors, path, metadata=meta)
    return str(dst)


def test_checkpoint_load_failure_and_nan_model_hold_with_fault(procs, probe, tiny_checkpoint,
                                                               tmp_path):
    procs("bridge", bridge_args())
    bad = procs("node_bad_ckpt", node_args("--checkpoint", str(tmp_path / "missing")))
    s = probe.wait_status(lambda s: "checkpoint_load_failed" in s.faults, 120,
                          "checkpoint_load_failed")
    assert s.mode_name == "HOLDING" and bad.alive()
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'go'}")
    time.sleep(2.0)
    s = probe.last_status()
    assert s.mode_name == "HOLDING" and s.chunks_received == 0 and bad.alive()
    cmds = probe.commands_since(time.monotonic() - 1.0)
    assert cmds and all(not np.any(c[2]) for c in cmds)  # holding still
    bad.stop()

    # Dry run: everything computed (chunks arrive), no command published.
    dry = procs("node_dry", node_args(*SCRIPTED, "--dry-run"))
    probe.wait_status(lambda s: s.dry_run and s.mode_name != "", 120, "dry-run node up")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'go'}")
    s = probe.wait_status(lambda s: s.dry_run and s.chunks_received >= 2, 120, "dry-run chunks")
    t_dry = time.monotonic()
    time.sleep(1.5)
    assert probe.commands_since(t_dry) == [] and s.commands_published == 0
    dry.stop()

    nan_ckpt = _nan_checkpoint(tiny_checkpoint, tmp_path / "nan")
    node = procs("node_nan", node_args("--checkpoint", nan_ckpt))
    probe.wait_status(lambda s: s.commands_published > 0 and "checkpoint_load_failed"
                      not in s.faults, 120, "NaN node up")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'go'}")
    s = _fault(probe, "model_nan", 120)
    assert s.mode_name == "HOLDING" and s.chunks_received >= 1, status_summary(s)
    time.sleep(1.0)
    cmds = probe.commands_since(time.monotonic() - 1.0)
    assert cmds and all(np.all(np.isfinite(c[1])) for c in cmds)
    assert node.alive()


def test_reset_faults_service_clears_a_model_fault(procs, probe):
    """One NaN chunk latches model_nan and holds; ~/reset_faults (std_srvs/Trigger) clears it
    and inference is retried; a second call finds nothing to clear."""
    # No instruction from the bridge: with it the node's first calls would serve the bridge's
    # episode, and its NaN would be cleared by this test's instruction (a new episode).
    procs("bridge", bridge_args("--ros-args", "-p", "publish_instruction:=false"))
    node = procs("node", node_args("--set", "scripted_policy=nan_once:3"))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'wave'}")
    s = _fault(probe, "model_nan", 60)
    assert s.mode_name == "HOLDING", status_summary(s)
    time.sleep(1.0)
    assert probe.last_status().mode_name == "HOLDING"  # latched: nobody has looked yet
    res = probe.call_trigger("/xr1_policy_node/reset_faults")
    assert res.success and "model_nan" in res.message, res.message
    s = probe.wait_status(lambda s: s.mode_name in RUN and "model_nan" not in s.faults, 60,
                          "running again")
    assert probe.call_trigger("/xr1_policy_node/reset_faults").message == "no latched model fault"
    assert node.alive()
