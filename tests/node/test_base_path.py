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
import pytest
from node_helpers import OwnContextNode, bridge_args, node_args, wait_until

from xr1_policy_node.harness import with_ros_params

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


class StampedTwists(OwnContextNode):
    """Records /cmd_vel as TwistStamped: (wall time, vx, vy, wz, stamp). A participant of its
    own: the probe subscribes to /cmd_vel as Twist."""

    def __init__(self) -> None:
        from geometry_msgs.msg import TwistStamped

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_test_stamped_twists")
        self.lock = threading.Lock()
        self.twists: list[tuple] = []
        self.node.create_subscription(TwistStamped, topics.CMD_VEL, self._on, qos.COMMAND_QOS)
        self.start()

    def _on(self, m) -> None:
        t = m.twist
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # the node's tick (sim time)
        with self.lock:
            self.twists.append((time.monotonic(), t.linear.x, t.linear.y, t.angular.z, stamp))


def max_slope(tw: np.ndarray) -> np.ndarray:
    """Largest |dv/dt| per component between consecutive commands, on their stamps (the node's
    tick times): a loaded node skips ticks, and its ruckig state advances by the skipped periods,
    so the stamps, not the arrival times, are the times the twists belong to."""
    t, v = tw[:, 4], tw[:, 1:4]
    dt, dv = np.diff(t), np.abs(np.diff(v, axis=0))
    assert np.all(dt >= 0), "stamps go back"
    assert np.all(dv[dt == 0] == 0), "one tick, two twists"
    return (dv[dt > 0] / dt[dt > 0, None]).max(axis=0)


def twists_since(rec: StampedTwists, t0: float) -> np.ndarray:
    with rec.lock:
        return np.array([tw for tw in rec.twists if tw[0] >= t0]).reshape(-1, 5)


@pytest.fixture
def cmd_vel():
    rec = StampedTwists()
    yield rec
    rec.close()


def test_chunk_twist_reaches_cmd_vel_within_limits_and_stops(procs, probe, cmd_vel):
    from xr1_policy_node.kinematics.codec import ActionCodec
    from xr1_policy_node.kinematics.description import RobotDescription

    desc = RobotDescription.load("config/robots/xr1_bimanual/robot.yaml")
    vmax = np.array(desc.safety.base_vel)
    acc = np.array([desc.limits.acc[desc.index(j)] for j in ("base_x", "base_y", "base_yaw")])
    # TwistStamped both ways (as Jazzy's mobile bases take it): the slopes are taken on stamps.
    bridge = procs("bridge", with_ros_params(
        bridge_args("--config", WHOLE, "--speed", "1", "--no-cameras"), cmd_vel_stamped="true"))
    node = procs("node", node_args("--role", "executor", "--set", "cmd_vel_stamped=true"))
    sender = ChunkSender(probe, ActionCodec(desc))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "executor publishing")
    wait_until(lambda: sender.pub.get_subscription_count() > 0 and sender.js is not None, 30,
               "the node subscribed to the chunks")

    # 1. the chunk's twist reaches /cmd_vel, ramped within robot.yaml's limits
    t0 = time.monotonic()
    for _ in range(20):  # the first chunks wait for the worker's first IK: up to 10 s of sim
        sender.drive(0.5)
        recent = twists_since(cmd_vel, t0)
        if len(recent) > 20 and np.allclose(recent[-20:, 1:4], TWIST, atol=0.01):
            break
    sender.drive(1.0)
    tw = twists_since(cmd_vel, t0)
    assert len(tw) > 100, "cmd_vel not published"
    v = tw[:, 1:4]
    assert np.all(np.abs(v) <= vmax + 1e-6)
    assert np.allclose(v[-20:], TWIST, atol=0.01), v[-5:]
    print(f"ramp up: largest slope {np.round(max_slope(tw), 3)} (limit {acc})")
    assert np.all(max_slope(tw) <= acc * 1.02), max_slope(tw)  # ramped, not jumped
    assert sender.base_velocity()[2] > 0.4  # the base turns as told

    # 2. the e-stop zeroes it at once
    probe.publish_estop(True)
    t_stop = time.monotonic()
    wait_until(lambda: (len(twists_since(cmd_vel, t_stop)) > 20
                        and np.all(twists_since(cmd_vel, t_stop)[-20:, 1:4] == 0.0)), 10,
               "zero cmd_vel after the e-stop")
    sender.drive(0.5)  # chunks during the stop do not move the base
    tw = twists_since(cmd_vel, t_stop + 0.3)
    assert len(tw) > 20 and np.all(tw[:, 1:4] == 0.0)
    assert np.all(sender.base_velocity() < 0.01)
    probe.publish_estop(False)

    # 3. chunks stop coming: the node brings the base to rest when the last one runs out
    time.sleep(0.5)
    sender.drive(1.5)
    t_last = time.monotonic()
    wait_until(lambda: np.all(twists_since(cmd_vel, t_last)[-10:, 1:4] == 0.0)
               if len(twists_since(cmd_vel, t_last)) > 10 else False, 10, "the node's stop")
    tw = twists_since(cmd_vel, t_last)
    assert np.abs(tw[:, 1:4]).max(axis=0)[2] > 0.1  # it was still driving when they stopped
    assert np.all(max_slope(tw) <= acc * 1.02), max_slope(tw)  # ramped down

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
