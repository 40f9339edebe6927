"""Sim-in-the-loop fleet (#18 item 5): two bridges in /robot1 and /robot2, one fleet inference
node (scripted policy) serving both, two executors; real processes over rclpy.

Sized for a 2-core CI machine shared with other jobs: cameras 64x64 at 5 Hz, joint states at
50 Hz, the fleet node ticking at 50 Hz with generous staleness limits (a starved process must
not read as a fault), the fleet node and the executors on the wall clock (each bridge keeps its
own /robotN/clock; chunk stamps are receive times on the one machine clock). The fleet node's per-robot status is remapped to /robotN/xr1/inference/status,
as the split test does for its inference node, so that /robotN/xr1/status is the executor's.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from node_helpers import bridge_args, node_args, wait_until

pytestmark = pytest.mark.slow
ROBOTS = ("/robot1", "/robot2")
SIDE = 64  # camera width and height
WALL = ("--set", "use_sim_time=false", "--set", "time_base=receive",
        "--set", "joint_state_staleness_s=1.0")
# A 5 Hz camera frame is up to 0.2 s old when a request goes: a 15-step prefix budget (0.5 s)
# covers that, so the fleet's chunk clocks do not slow down (degrade) for it.
FLEET_LOAD = ("--set", "control_rate_hz=50.0", "--set", "camera_staleness_s=2.0",
              "--set", "camera_state_tolerance_s=1.0", "--set", "max_prefix_steps=15")


class FleetProbe:
    """Listens to both namespaces on the test's probe node; relays /robot2's ego camera so
    the test can replace its frames with wrong-sized ones."""

    def __init__(self, probe) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import Image
        from std_msgs.msg import String
        from trajectory_msgs.msg import JointTrajectory
        from xr1_msgs.msg import ActionChunk, PolicyStatus

        from xr1_msgs_py import qos, topics

        n = probe.node
        self.lock = threading.Lock()
        self.chunks = {ns: [] for ns in ROBOTS}  # (wall time, ActionChunk)
        self.status = {ns: [] for ns in ROBOTS}  # the fleet's, per robot
        self.executor_status = {ns: [] for ns in ROBOTS}
        self.commands = {ns: [] for ns in ROBOTS}  # (wall time, positions)
        self.instruction = {}
        self.bad_ego = False
        self.diagnostics = {}  # status name -> {key: value}, the latest
        n.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics,
                              qos.DIAGNOSTICS_QOS)
        for ns in ROBOTS:
            n.create_subscription(ActionChunk, f"{ns}/{topics.ACTION_CHUNK}",
                                  lambda m, ns=ns: self._add(self.chunks[ns], m), qos.CHUNK_QOS)
            n.create_subscription(PolicyStatus, f"{ns}/xr1/inference/status",
                                  lambda m, ns=ns: self._add(self.status[ns], m), qos.STATUS_QOS)
            n.create_subscription(PolicyStatus, f"{ns}/{topics.STATUS}",
                                  lambda m, ns=ns: self._add(self.executor_status[ns], m),
                                  qos.STATUS_QOS)
            n.create_subscription(JointTrajectory, f"{ns}/{topics.JOINT_TRAJECTORY}",
                                  lambda m, ns=ns: self._add(self.commands[ns],
                                                             np.array(m.points[0].positions)),
                                  qos.COMMAND_QOS)
            self.instruction[ns] = n.create_publisher(String, f"{ns}/{topics.INSTRUCTION}",
                                                      qos.INSTRUCTION_QOS)
        self._ego = n.create_publisher(Image, f"/robot2/{topics.CAMERA_EGO}", qos.SENSOR_QOS)
        n.create_subscription(Image, "/robot2/camera/ego/sim_image_raw", self._relay,
                              qos.SENSOR_QOS)

    def _add(self, where: list, item) -> None:
        with self.lock:
            where.append((time.monotonic(), item))

    def _on_diagnostics(self, m) -> None:
        with self.lock:
            for st in m.status:
                self.diagnostics[st.name] = {kv.key: kv.value for kv in st.values}

    def _relay(self, m) -> None:
        if self.bad_ego:  # the same stream, every frame the wrong size
            from xr1_msgs_py.image import numpy_to_image

            bad = numpy_to_image(np.zeros((SIDE // 2, SIDE // 2, 3), np.uint8), "rgb8")
            bad.header = m.header
            m = bad
        self._ego.publish(m)

    def instruct(self, ns: str, text: str) -> None:
        from std_msgs.msg import String

        pub = self.instruction[ns]
        wait_until(lambda: pub.get_subscription_count() >= 2, 60,
                   f"the fleet node and the executor on {ns}/instruction")
        pub.publish(String(data=text))

    def statuses_since(self, ns: str, t: float) -> list:
        with self.lock:
            return [m for w, m in self.status[ns] if w >= t]

    def last_status(self, ns: str):
        with self.lock:
            return self.status[ns][-1][1] if self.status[ns] else None

    def wait_status(self, ns: str, pred, timeout: float, what: str):
        def check():
            s = self.last_status(ns)
            return s if s is not None and pred(s) else None
        return wait_until(check, timeout, f"{ns}: {what}")

    def chunks_since(self, ns: str, t: float) -> list:
        with self.lock:
            return [m for w, m in self.chunks[ns] if w >= t]

    def commands_since(self, ns: str, t: float) -> np.ndarray:
        with self.lock:
            return np.array([p for w, p in self.commands[ns] if w >= t])


def _running(s) -> bool:
    return s.mode_name in ("RUNNING", "DEGRADED")


def _fine(s) -> bool:
    """No fault of its own: on this loaded 2-core machine a starved process may still see an
    input go stale, or a latency over the prefix budget."""
    return all(f.startswith("stale:") or f in ("latency_over_budget", "camera_state_out_of_sync")
               for f in s.faults)


def _summary(s) -> str:
    return f"{s.mode_name} episode {s.episode_id} {s.instruction!r} faults {list(s.faults)}"


def test_one_fleet_node_serves_two_robots_and_a_bad_camera_faults_only_its_robot(procs, probe):
    fp = FleetProbe(probe)
    t_start = time.monotonic()
    cameras = ["-p", f"camera_width:={SIDE}", "-p", f"camera_height:={SIDE}",
               "-p", "camera_rate_hz:=5.0", "-p", "joint_state_rate_hz:=50.0",
               "-p", "publish_instruction:=false"]
    for ns, seed in zip(ROBOTS, (3, 11), strict=True):
        remap = ["-r", f"__ns:={ns}", "-r", f"/clock:={ns}/clock"]
        relay = ["-p", "ego_camera_topic:=camera/ego/sim_image_raw"] if ns == "/robot2" else []
        procs(f"bridge{ns[-1]}", bridge_args("--seed", str(seed), "--ros-args", *cameras,
                                             *relay, *remap))
        procs(f"executor{ns[-1]}", node_args("--role", "executor", *WALL, "--ros-args",
                                             *remap))
    fleet = procs("fleet", node_args(
        "--role", "fleet", "--set", "robots=[robot1, robot2]", "--set", "scripted_policy=wave",
        "--set", f"image_width={SIDE}", "--set", f"image_height={SIDE}", *WALL, *FLEET_LOAD,
        "--ros-args",
        *[a for ns in ROBOTS for a in ("-r", f"{ns}/xr1/status:={ns}/xr1/inference/status")]))
    for ns in ROBOTS:
        fp.wait_status(ns, lambda s: s.mode_name == "IDLE", 150, "fleet node up, inputs fresh")
    fp.instruct("/robot1", "wave, robot one")
    fp.instruct("/robot2", "wave, robot two")
    for ns in ROBOTS:
        fp.wait_status(ns, lambda s: _running(s) and s.chunks_received >= 2, 90,
                       "chunks for its episode")
        wait_until(lambda ns=ns: len(fp.commands_since(ns, t_start)) > 50, 60,
                   f"{ns} executor commanding")
    # A second episode for robot1 only: episode ids and instructions are per namespace.
    fp.instruct("/robot1", "wave again, robot one")
    fp.wait_status("/robot1", lambda s: s.episode_id == 2 and _running(s), 60,
                   "robot1's second episode running")
    t_episode = time.monotonic()
    time.sleep(3.0)
    st1, st2 = fp.statuses_since("/robot1", t_episode), fp.statuses_since("/robot2", t_episode)
    assert {(s.episode_id, s.instruction) for s in st1} == {(2, "wave again, robot one")}
    assert {(s.episode_id, s.instruction) for s in st2} == {(1, "wave, robot two")}
    assert all(_fine(s) for s in st1 + st2), [_summary(s) for s in st1 + st2 if not _fine(s)]
    new1, new2 = fp.chunks_since("/robot1", t_episode), fp.chunks_since("/robot2", t_episode)
    assert len(new1) >= 2 and len(new2) >= 2
    assert {m.episode_id for m in new1} == {2} and {m.episode_id for m in new2} == {1}
    # Bad input on robot2: every ego frame the wrong size. Only robot2 faults and holds.
    fp.bad_ego = True
    fp.wait_status("/robot2", lambda s: s.mode_name == "HOLDING" and "bad_image:ego" in s.faults,
                   30, "robot2 holding on its bad camera")
    t_bad = time.monotonic()
    time.sleep(5.0)
    st1, st2 = fp.statuses_since("/robot1", t_bad), fp.statuses_since("/robot2", t_bad)
    assert st1 and all(_fine(s) and s.episode_id == 2 for s in st1), [_summary(s) for s in st1]
    assert any(_running(s) for s in st1), [_summary(s) for s in st1]
    assert st2 and all(s.mode_name == "HOLDING" and "bad_image:ego" in s.faults for s in st2)
    s1, s2 = st1[-1], st2[-1]
    after1 = fp.chunks_since("/robot1", t_bad)
    after2 = fp.chunks_since("/robot2", t_bad + 0.5)  # one may have been on its way
    # robot1's chunks keep flowing (a chunk per ~0.7 s of its 30-step horizon); robot2 none.
    assert len(after1) >= 3 and not after2, (len(after1), len(after2))
    # Commands reach only their own robot: robot1's executor keeps moving with robot1's
    # chunks, robot2's, without chunks of its own, has come to rest (its last chunk, at most
    # 1 s long, ended well before t_bad + 3 s).
    time.sleep(1.0)
    c1, c2 = fp.commands_since("/robot1", t_bad), fp.commands_since("/robot2", t_bad + 3.0)
    assert len(c1) > 100 and len(c2) > 50
    with fp.lock:
        ex1 = [(round(w - t_bad, 1), m.mode_name, m.chunks_received, m.chunks_dropped,
                m.actions_dropped, list(m.faults)) for w, m in fp.executor_status["/robot1"]
               if w >= t_bad]
    assert np.ptp(c1, axis=0).max() > 1e-2, (np.ptp(c1, axis=0).max(), ex1)  # wave: ~0.2 rad
    assert np.ptp(c2, axis=0).max() < 1e-4, np.ptp(c2, axis=0).max()
    # Nothing on the root namespace.
    assert probe.last_status() is None
    with probe.lock:
        assert not probe.commands
    assert fleet.alive(), fleet.tail()
    # One /diagnostics entry per robot, with the fleet's batch counters.
    with fp.lock:
        diag = {k: v for k, v in fp.diagnostics.items() if k.endswith(": fleet inference")}
    assert set(diag) == {"/xr1_policy_node/robot1: fleet inference",
                         "/xr1_policy_node/robot2: fleet inference"} or set(diag) == {
        "xr1_policy_node/robot1: fleet inference", "xr1_policy_node/robot2: fleet inference"}, diag
    d = next(iter(diag.values()))
    assert int(d["batches"]) >= len(fp.chunks["/robot1"]) // 2
    assert diag[min(diag)]["episode_id"] == "2" and diag[max(diag)]["episode_id"] == "1"
    print(f"fleet sim: {time.monotonic() - t_start:.0f} s; robot1 {_summary(s1)}; "
          f"robot2 {_summary(s2)}; chunks robot1 {len(fp.chunks['/robot1'])}, "
          f"robot2 {len(fp.chunks['/robot2'])}; batches {d['batches']} (size:count "
          f"{d['batch_sizes']}), longest wait {d['batch_max_wait_ms']} ms")
