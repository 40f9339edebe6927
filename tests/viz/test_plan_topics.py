"""The node's plan topics over a live graph: the sim bridge and the policy node (scripted
policy) in a robot namespace, a probe subscribing like RViz would. Every chunk the node runs
arrives as each arm's planned EE path (one pose per action, in the prefixed base frame,
stamped with the chunk's stamp) and as markers whose committed part is the chunk's prefix;
the executed path trails the measured EE. (publish_plans:=false, which every test in tests/node
runs with, publishes none of it: tests/node/test_node_sim.py checks.)"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from viz_wait import wait_until

from xr1_msgs_py.stamps import stamp_to_sec
from xr1_policy_node.harness import Children, SpinningNode, with_ros_params

ROOT = Path(__file__).resolve().parents[2]
PY = sys.executable
NS = "robot1"


class Probe(SpinningNode):
    def __init__(self) -> None:
        from nav_msgs.msg import Path as PathMsg
        from visualization_msgs.msg import MarkerArray
        from xr1_msgs.msg import ActionChunk, PolicyStatus

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_plan_probe", namespace=f"/{NS}")
        self.lock = threading.Lock()
        self.got: dict[str, list] = {}
        sub = self.node.create_subscription
        for arm in ("left", "right"):
            sub(PathMsg, topics.PLAN_PATHS[arm], self._keep(f"plan/{arm}"), qos.PLAN_QOS)
            sub(PathMsg, topics.EXECUTED_PATHS[arm], self._keep(f"executed/{arm}"), qos.PLAN_QOS)
        sub(MarkerArray, topics.PLAN_MARKERS, self._keep("markers"), qos.PLAN_QOS)
        sub(ActionChunk, topics.ACTION_CHUNK, self._keep("chunk"), qos.CHUNK_QOS)
        sub(PolicyStatus, topics.STATUS, self._keep("status"), qos.STATUS_QOS)
        self.start()

    def _keep(self, key: str):
        def cb(msg) -> None:
            with self.lock:
                self.got.setdefault(key, []).append((time.monotonic(), msg))
        return cb

    def msgs(self, key: str) -> list:
        with self.lock:
            return [m for _, m in self.got.get(key, [])]


def _run(tmp_path: Path):
    probe = Probe()
    kids = Children(tmp_path)
    ros = ["--ros-args", "-r", f"__ns:=/{NS}"]
    kids.start("bridge", with_ros_params(
        [PY, "-m", "sim_bridge", "--config", "config/sim.yaml", *ros, "-p",
         f"frame_prefix:={NS}/"], camera_msaa_samples=0, publish_instruction=False))
    kids.start("node", [PY, "-m", "xr1_policy_node", "--config", "config/node.yaml",
                        "--set", "scripted_policy=wave", "--set",
                        f"plan_frame_id={NS}/base_link", *ros])
    return probe, kids


def _instruct(probe: Probe, kids: Children) -> None:
    def up():
        kids.check_alive("the node's status")
        return probe.msgs("status")
    wait_until(up, 120, "the node's status", period=0.1)
    subprocess.run([PY, "-m", "xr1_msgs_py", "topic", "pub", f"/{NS}/instruction",
                    "std_msgs/msg/String", "{data: 'pick up the red cube'}", "--once",
                    "-w", "1"], cwd=ROOT, check=True, timeout=60)


def test_every_chunk_run_arrives_as_paths_and_markers_in_the_namespace(tmp_path):
    probe, kids = _run(tmp_path)
    try:
        _instruct(probe, kids)
        wait_until(lambda: len(probe.msgs("markers")) >= 4 and len(probe.msgs("executed/left")) >= 5,
                   90, "four plans and the executed path", period=0.1)
    finally:
        kids.stop_all()  # nothing more arrives: the lists below are complete
        chunks = {(c.episode_id, c.chunk_id): c for c in probe.msgs("chunk")}
        plans = {stamp_to_sec(p.header.stamp): p for p in probe.msgs("plan/left")}
        markers = probe.msgs("markers")
        executed = probe.msgs("executed/left")
        assert len(probe.msgs("plan/right")) == len(probe.msgs("plan/left"))
        probe.close()
    frame = f"{NS}/base_link"
    # Each plan is a chunk the node sent on /xr1/action_chunk (combined role: the accepted
    # ones), one pose per action, stamped with the chunk's stamp and each pose when due.
    matched = 0
    for arr in markers:
        label = next(m for m in arr.markers if m.ns == "label").text
        key = (int(label.split("episode ")[1].split(")")[0]),
               int(label.split("chunk ")[1].split(" ")[0]))
        ch = chunks.get(key)
        if ch is None:
            continue
        stamp = stamp_to_sec(ch.header.stamp)
        path = plans[min(plans, key=lambda t: abs(t - stamp))]
        assert stamp_to_sec(path.header.stamp) == pytest.approx(stamp, abs=1e-6)
        matched += 1
        assert path.header.frame_id == frame
        assert len(path.poses) == ch.horizon
        due = [stamp_to_sec(p.header.stamp) for p in path.poses]
        assert np.allclose(np.diff(due), ch.step_dt, atol=1e-6)
        by_ns = {m.ns: m for m in arr.markers}
        assert all(m.header.frame_id == frame for m in arr.markers)
        p = ch.prefix_length
        if p >= 2:
            assert len(by_ns["left/committed"].points) == p
        else:
            assert "left/committed" not in by_ns
        assert len(by_ns["left/new"].points) == ch.horizon - max(p - 1, 0)
        # an EE within reach of the base, the path continuous (a few cm per action)
        xyz = np.array([[q.pose.position.x, q.pose.position.y, q.pose.position.z]
                        for q in path.poses])
        assert np.all(np.linalg.norm(xyz, axis=1) < 1.5)
        steps = np.linalg.norm(np.diff(xyz, axis=0), axis=1)
        if p >= 1:
            # The splice: the scripted wave's new part starts from the state at inference, not
            # from where its prefix ends (it is no model), so under load the path may step
            # there; within each part it is continuous.
            assert steps[p - 1] < 0.15, (p, steps[p - 1])
            steps = np.delete(steps, p - 1)
        assert np.max(steps) < 0.05, steps
    assert matched >= 3, (len(plans), sorted(chunks))
    assert any(c.prefix_length >= 2 for c in chunks.values()), "no chunk with a prefix"
    ex = executed[-1]
    assert ex.header.frame_id == frame and len(ex.poses) >= 5
    t = [stamp_to_sec(q.header.stamp) for q in ex.poses]
    assert np.all(np.diff(t) > 0) and t[-1] - t[0] <= 5.0 + 1e-6
    assert stamp_to_sec(ex.header.stamp) == pytest.approx(t[-1])
    # The arm tracks its plan: the newest executed EE is near a planned pose due then.
    last_t = t[-1]
    last = np.array([ex.poses[-1].pose.position.x, ex.poses[-1].pose.position.y,
                     ex.poses[-1].pose.position.z])
    near = [np.linalg.norm(last - np.array([q.pose.position.x, q.pose.position.y,
                                            q.pose.position.z]))
            for path in plans.values() for q in path.poses
            if abs(stamp_to_sec(q.header.stamp) - last_t) < 0.2]
    assert near and min(near) < 0.05, near[:5]
