"""A test-side ROS node that records what the bridge publishes (real rclpy, own thread)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import rclpy
import yaml
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Twist
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from sim_bridge.node import LATCHED_QOS
from xr1_msgs_py import CLOCK_QOS, COMMAND_QOS, SENSOR_QOS, stamp_to_sec
from xr1_policy_node.harness import with_ros_params

REPO = Path(__file__).resolve().parents[2]
CAMERA_TOPICS = {"ego": "/camera/ego/image_raw", "left_wrist": "/camera/left_wrist/image_raw",
                 "right_wrist": "/camera/right_wrist/image_raw"}


def start_bridge(*args: str) -> subprocess.Popen:
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(
        with_ros_params([sys.executable, "-m", "sim_bridge", "--config", "config/sim.yaml", *args],
                        camera_msaa_samples=0),  # cheaper renders; no trained policy looks
        cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def stop_bridge(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(2)  # SIGINT: the node's clean shutdown path
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    return proc.stdout.read() if proc.stdout else ""


class Probe:
    def __init__(self) -> None:
        if not rclpy.ok():
            rclpy.init()
        self.node = Node(f"sim_test_probe_{os.getpid()}_{int(time.monotonic() * 1e3)}")
        self.lock = threading.RLock()
        self.images: dict[str, list[Image]] = defaultdict(list)
        self.joint_states: list[JointState] = []
        self.clock: list[tuple[float, float]] = []  # (wall, sim)
        self.task: list[dict] = []
        self.stats: list[dict] = []
        self.success: list[bool] = []
        n = self.node
        for key, topic in CAMERA_TOPICS.items():
            n.create_subscription(Image, topic, self._keep(self.images[key]), SENSOR_QOS)
        n.create_subscription(JointState, "/joint_states", self._keep(self.joint_states),
                              SENSOR_QOS)
        n.create_subscription(Clock, "/clock", self._on_clock, CLOCK_QOS)
        n.create_subscription(String, "/sim/task", lambda m: self._add(self.task, json.loads(m.data)),
                              LATCHED_QOS)
        n.create_subscription(String, "/sim/stats",
                              lambda m: self._add(self.stats, json.loads(m.data)), 10)
        n.create_subscription(Bool, "/sim/success", lambda m: self._add(self.success, m.data),
                              LATCHED_QOS)
        self.pub_traj = n.create_publisher(JointTrajectory, "/joint_trajectory_controller/joint_trajectory", COMMAND_QOS)
        self.pub_twist = n.create_publisher(Twist, "/cmd_vel", COMMAND_QOS)
        self.pub_reset = n.create_publisher(String, "/sim/reset", 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(n)
        self._thread = threading.Thread(target=self.executor.spin, daemon=True)
        self._thread.start()

    def _add(self, seq: list, item: object) -> None:
        with self.lock:
            seq.append(item)

    def _keep(self, seq: list):
        return lambda m: self._add(seq, m)

    def _on_clock(self, m: Clock) -> None:
        self._add(self.clock, (time.monotonic(), stamp_to_sec(m.clock)))

    def sim_time(self) -> float:
        with self.lock:
            return self.clock[-1][1] if self.clock else 0.0

    def wait_for(self, cond, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if cond():
                    return
            time.sleep(0.05)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def wait_sim(self, seconds: float, timeout: float = 60.0) -> None:
        t_end = self.sim_time() + seconds
        self.wait_for(lambda: self.clock and self.clock[-1][1] >= t_end, timeout,
                      f"{seconds} s of sim time")

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()


ROBOT = yaml.safe_load((REPO / "config/robots/xr1_bimanual/robot.yaml").read_text())
ORDER = ROBOT["joint_order"]
FRAMES = {"ego": "ego_camera_optical_frame", "left_wrist": "left_wrist_camera_optical_frame",
          "right_wrist": "right_wrist_camera_optical_frame"}


def traj(names, positions, t: float, stamp=None) -> JointTrajectory:
    msg = JointTrajectory()
    msg.joint_names = list(names)
    if stamp is not None:
        msg.header.stamp = stamp
    pt = JointTrajectoryPoint()
    pt.positions = [float(p) for p in positions]
    pt.time_from_start = Duration(sec=int(t), nanosec=int((t % 1) * 1e9))
    msg.points = [pt]
    return msg


def latest_position(probe: Probe, joint: str) -> float:
    with probe.lock:
        js = probe.joint_states[-1]
    return js.position[list(js.name).index(joint)]
