"""The base path through real processes: a chunk's base twist -> the executor node (decode,
ruckig, safety) -> /cmd_vel -> the bridge's base, on the whole task's bridge
(config/sim_whole.yaml). Within robot.yaml's limits; the e-stop zeroes it at once; the node
stops the base when its chunks run out; the bridge's watchdog stops it when the node is gone."""

from __future__ import annotations

import json
import signal
import threading
import time

import numpy as np
from node_helpers import bridge_args, node_args, wait_until

WHOLE = "config/sim_whole.yaml"
TWIST = (-0.25, 0.12, 0.5)  # vx, vy m/s, wz rad/s, base frame: backwards, away from the table


class ChunkSender:
    """Publishes chunks of a constant base twist (arms and grippers hold the reference) from
    the latest joint state, every 1/3 s of sim time, as the bridge's expert does."""

    def __init__(self, probe, codec) -> None:
        from sensor_msgs.msg import JointState
        from std_msgs.msg import String
        from xr1_msgs.msg import ActionChunk

        from xr1_msgs_py import CHUNK_QOS, qos, topics

        self.codec = codec
        self.lock = threading.Lock()
        self.js = None
        self.stats: list[dict] = []
        n = probe.node
        n.create_subscription(JointState, topics.JOINT_STATES, self._on_js, qos.SENSOR_QOS)
        n.create_subscription(String, "/sim/stats", lambda m: self.stats.append(json.loads(m.data)),
                              10)
        self.pub = n.create_publisher(ActionChunk, topics.ACTION_CHUNK, CHUNK_QOS)
        self.chunk_id = 0

    def _on_js(self, m) -> None:
        with self.lock:
            self.js = m

    def sim_time(self) -> float:
        with self.lock:
            m = self.js
        return 0.0 if m is None else m.header.stamp.sec + m.header.stamp.nanosec * 1e-9

    def base_velocity(self) -> np.ndarray:
        """|velocity| of base_x, base_y, base_yaw in the latest joint state."""
        with self.lock:
            m = self.js
        names = list(m.name)
        return np.abs([m.velocity[names.index(j)] for j in ("base_x", "base_y", "base_yaw")])

    def send(self, twist=TWIST) -> None:
        from xr1_msgs_py import ActionChunkData, JointArrays, chunk_to_msg

        with self.lock:
            m = self.js
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        layout = self.codec.layout
        a = np.zeros((30, layout.dim))
        names = list(m.name)
        for e in layout.entries:
            if e.kind == "gripper_abs":  # hold the opening (0 would close the fingers)
                a[:, e.start] = m.position[names.index(e.joint)]
            elif e.kind == "base_vel":
                a[:, e.slice] = twist
        self.chunk_id += 1
        ref = JointArrays(tuple(names), np.array(m.position), np.array(m.velocity),
                          np.array(m.effort), stamp)
        self.pub.publish(chunk_to_msg(ActionChunkData(
            actions=a, stamp=stamp, chunk_id=self.chunk_id, episode_id=0, step_dt=1 / 30,
            layout_version=str(layout.version), reference=ref, source="test_base_path",
            inference_latency=0.0)))

    def drive(self, sim_seconds: float) -> None:
        t_end = self.sim_time() + sim_seconds
        while self.sim_time() < t_end:
            t = self.sim_time()
            self.send()
            while self.sim_time() < t + 1 / 3 and self.sim_time() < t_end:
                time.sleep(0.01)


def max_slope(tw: np.ndarray, window: float = 0.1) -> np.ndarray:
    """Largest |dv/dt| per component over `window` s of arrival time. Twist carries no stamp,
    and a loaded node skips ticks (its ruckig state still advances by the skipped periods), so
    the slope is taken over a window; at speed 1 sim time runs no faster than the wall."""
    t, v = tw[:, 0], tw[:, 1:]
    best = np.zeros(3)
    for i in range(len(t)):
        j = int(np.searchsorted(t, t[i] + window))
        if j < len(t):
            best = np.maximum(best, np.abs(v[j] - v[i]) / (t[j] - t[i]))
    return best


def twists_since(probe, t0: float) -> np.ndarray:
    with probe.lock:
        return np.array([tw for tw in probe.twists if tw[0] >= t0]).reshape(-1, 4)


def test_chunk_twist_reaches_cmd_vel_within_limits_and_stops(procs, probe):
    from xr1_policy_node.kinematics.codec import ActionCodec
    from xr1_policy_node.kinematics.description import RobotDescription

    desc = RobotDescription.load("config/robots/xr1_bimanual/robot.yaml")
    vmax = np.array(desc.safety.base_vel)
    acc = np.array([desc.limits.acc[desc.index(j)] for j in ("base_x", "base_y", "base_yaw")])
    bridge = procs("bridge", bridge_args("--config", WHOLE, "--speed", "1", "--no-cameras"))
    node = procs("node", node_args("--role", "executor"))
    sender = ChunkSender(probe, ActionCodec(desc))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "executor publishing")
    wait_until(lambda: sender.pub.get_subscription_count() > 0 and sender.js is not None, 30,
               "the node subscribed to the chunks")

    # 1. the chunk's twist reaches /cmd_vel, ramped within robot.yaml's limits
    t0 = time.monotonic()
    for _ in range(20):  # the first chunks wait for the worker's first IK: up to 10 s of sim
        sender.drive(0.5)
        if len(twists_since(probe, t0)) > 20 and np.allclose(twists_since(probe, t0)[-20:, 1:],
                                                             TWIST, atol=0.01):
            break
    sender.drive(1.0)
    tw = twists_since(probe, t0)
    assert len(tw) > 100, "cmd_vel not published"
    v = tw[:, 1:]
    assert np.all(np.abs(v) <= vmax + 1e-6)
    assert np.allclose(v[-20:], TWIST, atol=0.01), v[-5:]
    assert np.all(max_slope(tw) <= acc * 1.1), max_slope(tw)  # ramped, not jumped
    assert sender.base_velocity()[2] > 0.4  # the base turns as told

    # 2. the e-stop zeroes it at once
    probe.publish_estop(True)
    t_stop = time.monotonic()
    wait_until(lambda: (len(twists_since(probe, t_stop)) > 20
                        and np.all(twists_since(probe, t_stop)[-20:, 1:] == 0.0)), 10,
               "zero cmd_vel after the e-stop")
    sender.drive(0.5)  # chunks during the stop do not move the base
    tw = twists_since(probe, t_stop + 0.3)
    assert len(tw) > 20 and np.all(tw[:, 1:] == 0.0)
    assert np.all(sender.base_velocity() < 0.01)
    probe.publish_estop(False)

    # 3. chunks stop coming: the node brings the base to rest when the last one runs out
    time.sleep(0.5)
    sender.drive(1.5)
    t_last = time.monotonic()
    wait_until(lambda: np.all(twists_since(probe, t_last)[-10:, 1:] == 0.0)
               if len(twists_since(probe, t_last)) > 10 else False, 10, "the node's stop")
    tw = twists_since(probe, t_last)
    assert np.abs(tw[:, 1:]).max(axis=0)[2] > 0.1  # it was still driving when they stopped
    assert np.all(max_slope(tw) <= acc * 1.1), max_slope(tw)  # ramped down

    # 4. the node dies while the base drives: the bridge's watchdog zeroes the base
    sender.drive(1.0)
    trips = sender.stats[-1]["watchdog_base_trips"] if sender.stats else 0
    node.stop(signal.SIGKILL, timeout=10)
    t_dead = sender.sim_time()
    wait_until(lambda: sender.sim_time() > t_dead + 1.0, 20, "1 s of sim time")
    assert np.all(sender.base_velocity() < 0.01), sender.base_velocity()
    wait_until(lambda: sender.stats and sender.stats[-1]["watchdog_base_trips"] > trips, 10,
               "the watchdog trip in /sim/stats")
    assert bridge.alive()
