"""The execute_instruction action of the policy node, driven by a real rclpy action client.

One bridge and one node (the scripted "wave" policy, cheap) serve every case in turn. The task
detector is a topic of this test (success_topic), so success is ours to announce.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from node_helpers import bridge_args, node_args, publish_cli, wait_until

pytestmark = pytest.mark.slow
SUCCESS_TOPIC = "xr1_test/success"
EXECUTING = ("RUNNING", "DEGRADED")  # DEGRADED: chunks late on a loaded machine, still running


class GoalClient:
    def __init__(self, probe) -> None:
        from rclpy.action import ActionClient
        from std_msgs.msg import Bool
        from xr1_msgs.action import ExecuteInstruction

        from xr1_msgs_py.qos import LATCHED_QOS

        self.probe = probe
        self.Action = ExecuteInstruction
        self.client = ActionClient(probe.node, ExecuteInstruction, "execute_instruction")
        self.success_pub = probe.node.create_publisher(Bool, SUCCESS_TOPIC, LATCHED_QOS)
        self.feedback: list = []

    def send(self, instruction: str, time_limit: float = 0.0):
        from builtin_interfaces.msg import Duration

        assert self.client.wait_for_server(timeout_sec=60), "execute_instruction not offered"
        goal = self.Action.Goal(instruction=instruction, time_limit=Duration(
            sec=int(time_limit), nanosec=int(round((time_limit % 1) * 1e9))))
        future = self.probe.on_executor(lambda: self.client.send_goal_async(
            goal, feedback_callback=lambda m: self.feedback.append((time.monotonic(), m.feedback))))
        wait_until(future.done, 30, "goal response")
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle, timeout: float = 30.0):
        future = self.probe.on_executor(handle.get_result_async)
        wait_until(future.done, timeout, "goal result")
        return future.result().result

    def announce_success(self, value: bool) -> None:
        from std_msgs.msg import Bool

        self.success_pub.publish(Bool(data=value))


@pytest.fixture
def serving(procs, probe):
    procs("bridge", bridge_args())
    node = procs("node", node_args("--set", "scripted_policy=wave",
                                   "--set", f"success_topic={SUCCESS_TOPIC}"))
    wait_until(lambda: len(probe.commands_since(time.monotonic() - 1.0)) > 20, 90, "commands")
    # Warm up (the worker process's first chunk), then pause: the goals start from IDLE.
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'wave'}")
    probe.wait_status(lambda s: s.mode_name in EXECUTING, 90, "the first chunk")
    publish_cli("/instruction", "std_msgs/msg/String", "{data: ''}")
    probe.wait_status(lambda s: s.mode_name == "IDLE", 30, "paused")
    return node, GoalClient(probe)


def test_goal_outcomes_success_timeout_cancel_replace_and_bad_goals(serving, probe):
    node, goals = serving
    R = goals.Action.Result

    # Bad goals: accepted, then ended at once with a reason (a bare rejection has none).
    empty = goals.result(goals.send("   "))
    assert empty.outcome == R.OUTCOME_REJECTED and "empty" in empty.reason
    huge = goals.result(goals.send("wave " * 400))
    assert huge.outcome == R.OUTCOME_REJECTED and "exceeds" in huge.reason
    assert probe.last_status().mode_name == "IDLE"  # nothing was started

    # Time limit: feedback while it runs, then TIMED_OUT and the robot paused (holding).
    goals.feedback.clear()
    res = goals.result(goals.send("wave", time_limit=2.0))
    assert res.outcome == R.OUTCOME_TIMED_OUT, res.reason
    assert 2.0 <= res.elapsed.sec + res.elapsed.nanosec * 1e-9 < 6.0
    assert res.chunks > 0
    assert goals.feedback and {f.mode_name for _, f in goals.feedback} & {*EXECUTING, "WAITING"}
    probe.wait_status(lambda s: s.mode_name == "IDLE", 30, "paused after the time limit")

    # Success: a true from the detector after the goal started.
    handle = goals.send("wave")
    probe.wait_status(lambda s: s.mode_name in EXECUTING, 30, "running")
    goals.announce_success(True)
    res = goals.result(handle)
    assert res.outcome == R.OUTCOME_SUCCEEDED and res.chunks > 0, res.reason
    goals.announce_success(False)

    # The latched true of the last episode does not end the next goal; a cancel does, and holds.
    handle = goals.send("wave")
    probe.wait_status(lambda s: s.mode_name in EXECUTING, 30, "running again")
    time.sleep(1.0)
    cancel = probe.on_executor(handle.cancel_goal_async)
    wait_until(cancel.done, 10, "cancel response")
    res = goals.result(handle)
    assert res.outcome == R.OUTCOME_CANCELED, res.reason
    probe.wait_status(lambda s: s.mode_name == "IDLE", 30, "holding after cancel")

    def standing_still():
        held = probe.commands_since(time.monotonic() - 0.5)
        return held and np.abs(np.array([c[2] for c in held])).max() < 1e-3
    wait_until(standing_still, 15, "the robot standing still after the cancel")

    # Replaced by a newer goal, and by an /instruction message.
    first = goals.send("wave")
    second = goals.send("wave again")
    res = goals.result(first)
    assert res.outcome == R.OUTCOME_REPLACED and "wave again" in res.reason, res.reason
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'wave from the topic'}")
    res = goals.result(second)
    assert res.outcome == R.OUTCOME_REPLACED and "from the topic" in res.reason, res.reason

    # E-stop aborts the goal.
    handle = goals.send("wave")
    probe.wait_status(lambda s: s.mode_name in EXECUTING, 30, "running before the e-stop")
    probe.publish_estop(True)
    res = goals.result(handle)
    assert res.outcome == R.OUTCOME_ABORTED and "e-stop" in res.reason, res.reason
    probe.publish_estop(False)
    assert node.alive(), node.log()[-3000:]
