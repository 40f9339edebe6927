"""Helpers of the node tests: real subprocesses (bridge, node) and an rclpy probe node."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np

from xr1_policy_node.harness import Child, SpinningNode, with_ros_params

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable


# A subprocess with output to a log file; stopped with SIGINT (then killed); stopped with us.
Proc = Child


# The scripted "wave" policy (runtime/scripted_policy.py): for tests whose subject is the node,
# not the model; its worker starts without torch.
SCRIPTED = ("--set", "scripted_policy=wave")


def bridge_args(*extra: str) -> list[str]:
    # No anti-aliasing: a third of the bridge's CPU; these tests serve no trained policy.
    return with_ros_params([PY, "-m", "sim_bridge", "--config", "config/sim.yaml", *extra],
                           camera_msaa_samples=0)


def node_args(*extra: str) -> list[str]:
    # No plan messages: their process's CPU time shares these 2 cores with the control path the
    # node tests time; tests/viz/test_plan_topics.py tests them, bench/node_bench.py their cost.
    return [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
            "--set", "publish_plans=false", *extra]


def publish_cli(topic: str, type_: str, yaml_value: str, timeout: float = 60.0,
                subscribers: int = 1) -> None:
    """`python -m xr1_msgs_py topic pub ... --once -w N` (waits for N matching subscribers)."""
    subprocess.run([PY, "-m", "xr1_msgs_py", "topic", "pub", topic, type_, yaml_value,
                    "--once", "-w", str(subscribers)], cwd=ROOT, check=True, timeout=timeout)


def happens_within(pred, timeout: float, period: float = 0.05):
    """pred()'s first truthy value within `timeout` s, else None (for outcomes a test counts)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = pred()
        if value:
            return value
        time.sleep(period)
    return None


def wait_until(pred, timeout: float, what: str, period: float = 0.05):
    value = happens_within(pred, timeout, period)
    if not value:
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")
    return value


class OwnContextNode(SpinningNode):
    """A SpinningNode (xr1_policy_node.harness) with the tests' service and action helpers."""

    def on_executor(self, start_future):
        """Run `start_future()` on the spinning thread and return a future of its result.

        rclpy's ActionClient registers a request only after sending it, with no lock: called
        from another thread, a fast answer can arrive first and be dropped as "unexpected"."""
        async def relay():
            return await start_future()

        return self.executor.create_task(relay)

    def call(self, srv_type, service: str, request, timeout: float = 20.0,
             answer_timeout: float | None = None):
        """Call a service (waiting up to `timeout` for it) and wait for its response."""
        client = self.node.create_client(srv_type, service)
        try:
            assert client.wait_for_service(timeout_sec=timeout), f"{service} not offered"
            future = client.call_async(request)
            wait_until(future.done, answer_timeout or timeout, f"{service} answered")
            return future.result()
        finally:
            self.node.destroy_client(client)



class Probe(OwnContextNode):
    """An rclpy node in the test process recording what the policy node publishes."""

    def __init__(self) -> None:
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Path as PathMsg
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool, String
        from trajectory_msgs.msg import JointTrajectory
        from visualization_msgs.msg import MarkerArray
        from xr1_msgs.msg import PolicyStatus

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_node_test_probe")
        self.lock = threading.Lock()
        self.commands: deque = deque(maxlen=20000)  # (wall time, positions, velocities, names)
        self.twists: deque = deque(maxlen=20000)
        self.states: deque = deque(maxlen=20000)  # (wall time, names, positions, stamp)
        self.status: deque = deque(maxlen=2000)
        self.success = None
        self.plan_messages = 0  # on every plan topic (node_args turns them off)
        n = self.node
        n.create_subscription(JointTrajectory, topics.JOINT_TRAJECTORY, self._on_traj,
                              qos.COMMAND_QOS)
        n.create_subscription(Twist, topics.CMD_VEL, self._on_twist, qos.COMMAND_QOS)
        n.create_subscription(JointState, topics.JOINT_STATES, self._on_js, qos.SENSOR_QOS)
        n.create_subscription(PolicyStatus, topics.STATUS, self._on_status, qos.STATUS_QOS)
        n.create_subscription(Bool, "/sim/success", self._on_success, qos.LATCHED_QOS)
        for topic in (*topics.PLAN_PATHS.values(), *topics.EXECUTED_PATHS.values()):
            n.create_subscription(PathMsg, topic, self._on_plan, qos.PLAN_QOS)
        n.create_subscription(MarkerArray, topics.PLAN_MARKERS, self._on_plan, qos.PLAN_QOS)
        self.estop_pub = n.create_publisher(Bool, topics.ESTOP, qos.ESTOP_QOS)
        self.instruction_pub = n.create_publisher(String, topics.INSTRUCTION, qos.INSTRUCTION_QOS)
        self.start()

    def _on_traj(self, m) -> None:
        p = m.points[0]
        stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # node tick time (or 0)
        with self.lock:
            self.commands.append((time.monotonic(), np.array(p.positions),
                                  np.array(p.velocities), tuple(m.joint_names), stamp))

    def _on_twist(self, m) -> None:
        with self.lock:
            self.twists.append((time.monotonic(), m.linear.x, m.linear.y, m.angular.z))

    def _on_js(self, m) -> None:
        with self.lock:
            stamp = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # the sim's time
            self.states.append((time.monotonic(), tuple(m.name), np.array(m.position), stamp))

    def _on_status(self, m) -> None:
        with self.lock:
            self.status.append((time.monotonic(), m))

    def _on_plan(self, _m) -> None:
        with self.lock:
            self.plan_messages += 1

    def _on_success(self, m) -> None:
        self.success = bool(m.data)

    def last_status(self):
        with self.lock:
            return self.status[-1][1] if self.status else None

    def commands_since(self, t: float) -> list:
        with self.lock:
            return [c for c in self.commands if c[0] >= t]

    def wait_status(self, pred, timeout: float, what: str):
        def check():
            s = self.last_status()
            return s if s is not None and pred(s) else None
        return wait_until(check, timeout, what)

    def call_trigger(self, service: str, timeout: float = 20.0):
        """Call a std_srvs/Trigger service; its response (success, message)."""
        from std_srvs.srv import Trigger

        return self.call(Trigger, service, Trigger.Request(), timeout)

    def publish_estop(self, on: bool) -> None:
        from std_msgs.msg import Bool

        self.estop_pub.publish(Bool(data=on))


class Listener(OwnContextNode):
    """Records every message of one topic, in a participant of its own."""

    def __init__(self, msg_type, topic: str, qos_profile) -> None:
        super().__init__(f"xr1_test_listener_{os.getpid()}")
        self.msgs: list = []
        self.node.create_subscription(msg_type, topic, self.msgs.append, qos_profile)
        self.start()


def status_summary(s) -> str:
    return json.dumps({"mode": s.mode_name, "faults": list(s.faults),
                       "chunks": s.chunks_received, "cmds": s.commands_published})
