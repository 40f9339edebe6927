"""The plan process on its own (no sim, no policy): PlanPublisher spawns it beside a node,
the tick's watch() hands it chunks and states, and it publishes the planned and executed EE
paths in the node's namespace. It ends when closed, and when the node's process is killed."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
from viz_wait import wait_until

from xr1_policy_node.harness import SpinningNode
from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML

ROOT = Path(__file__).resolve().parents[2]
NS = f"/plans_{os.getpid()}"
DESC = RobotDescription.load(ROBOT_YAML)


class Paths(SpinningNode):
    def __init__(self) -> None:
        from nav_msgs.msg import Path as PathMsg

        from xr1_msgs_py import qos, topics

        super().__init__("xr1_plan_process_probe", namespace=NS)
        self.lock = threading.Lock()
        self.plans: list = []
        self.executed: list = []
        self.node.create_subscription(PathMsg, topics.PLAN_PATHS["left"],
                                      self._keep(self.plans), qos.PLAN_QOS)
        self.node.create_subscription(PathMsg, topics.EXECUTED_PATHS["left"],
                                      self._keep(self.executed), qos.PLAN_QOS)
        self.start()

    def _keep(self, into: list):
        def cb(msg) -> None:
            with self.lock:
                into.append(msg)
        return cb


def _controller(chunk_id: int, stamp: float):
    """What watch() reads of the controller: the scheduler's chunk and the latest state."""
    q = DESC.home.copy()
    chunk = SimpleNamespace(actions=np.zeros((30, DESC.action_layout.dim), np.float32),
                            reference_q=q, chunk_id=chunk_id, episode_id=0, stamp=stamp,
                            step_dt=1 / 30, prefix_length=0, source="test")
    return SimpleNamespace(scheduler=SimpleNamespace(chunk=chunk, index=lambda: 0),
                           buffer=SimpleNamespace(latest_state=lambda: (q, stamp)))


def test_chunks_and_states_come_out_as_paths_from_the_plan_process():
    from xr1_policy_node.plan_publisher import PlanPublisher

    probe = Paths()
    owner = SpinningNode("xr1_plan_owner", namespace=NS)  # the policy node's place
    plans = PlanPublisher(owner.node, ROBOT_YAML, frame_id="base_link")
    try:
        assert plans.alive
        wait_until(lambda: probe.node.count_publishers(f"{NS}/xr1/plan/left") > 0, 60,
              "the plan process's publisher")
        for k in range(40):  # a chunk and a state sample per 0.1 s of node time
            plans.watch(_controller(1 + k // 10, 10.0 + 0.1 * k), 10.0 + 0.1 * k)
            time.sleep(0.05)
        wait_until(lambda: probe.plans and probe.executed, 30, "a plan and an executed path")
        plan = probe.plans[-1]
        assert plan.header.frame_id == "base_link" and len(plan.poses) == 30
        ee = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z]
                       for p in plan.poses])
        assert np.ptp(ee, axis=0).max() < 1e-6  # zero actions: the EE stays where it is
        assert len(probe.executed[-1].poses) >= 2
        assert plans.dropped == 0
    finally:
        plans.close()
        owner.close()
        probe.close()
    assert not plans.alive
    plans.watch(_controller(9, 20.0), 20.0)  # after close: a no-op, no error


KILLED_OWNER = f"""
import os, sys, time
from xr1_policy_node.harness import SpinningNode
from xr1_policy_node.plan_publisher import PlanPublisher
owner = SpinningNode("xr1_plan_owner_killed", namespace="{NS}_killed")
plans = PlanPublisher(owner.node, {str(ROBOT_YAML)!r})
print(plans._proc.pid, flush=True)
time.sleep(120)
"""


def test_the_plan_process_ends_when_its_node_is_killed():
    owner = subprocess.Popen([sys.executable, "-c", KILLED_OWNER], cwd=ROOT,
                             stdout=subprocess.PIPE, text=True)
    try:
        child = int(owner.stdout.readline())
        os.kill(child, 0)  # running
        owner.kill()
        owner.wait(timeout=10)
    finally:
        if owner.poll() is None:
            owner.kill()

    def gone() -> bool:
        try:
            os.kill(child, 0)
        except ProcessLookupError:
            return True
        # a zombie of init counts as gone: its state is Z
        with open(f"/proc/{child}/stat") as f:
            return f.read().split(") ", 1)[1].startswith("Z")
    wait_until(gone, 15, f"plan process {child} to end")
