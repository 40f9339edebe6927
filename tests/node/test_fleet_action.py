"""Each robot of a fleet node has its own execute_instruction action (/R/execute_instruction):
a goal is that robot's episode only; it ends on that robot's detector, its time limit, or as
REJECTED with a reason. One process, one context, one executor: no sim, no race."""

from __future__ import annotations

import time

import pytest

from xr1_policy_node.runtime.config import NodeConfig


@pytest.fixture
def fleet():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from xr1_policy_node.fleet_node import FleetNode

    ctx = rclpy.Context()
    rclpy.init(args=["test"], context=ctx)
    cfg = NodeConfig(role="fleet", robots=("robot1", "robot2"), scripted_policy="wave",
                     worker="thread", use_sim_time=False)
    node = FleetNode(cfg, "xr1_fleet_action_test", context=ctx)
    client = rclpy.create_node("xr1_fleet_action_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(client)
    node.trigger_configure()
    node.trigger_activate()
    yield node, client, ex
    node.trigger_deactivate()
    node.trigger_cleanup()
    ex.shutdown()
    node.destroy_node()
    client.destroy_node()
    ctx.try_shutdown()


def _run_goal(ex, client, robot: str, instruction: str, time_limit: float = 0.0, during=None):
    from builtin_interfaces.msg import Duration
    from rclpy.action import ActionClient
    from xr1_msgs.action import ExecuteInstruction

    ac = ActionClient(client, ExecuteInstruction, f"/{robot}/execute_instruction")
    assert ac.wait_for_server(timeout_sec=10.0)
    goal = ExecuteInstruction.Goal(instruction=instruction,
                                   time_limit=Duration(sec=int(time_limit),
                                                       nanosec=int(time_limit % 1 * 1e9)))
    sent = ac.send_goal_async(goal)  # sent and spun from this one thread
    ex.spin_until_future_complete(sent, timeout_sec=10.0)
    handle = sent.result()
    assert handle is not None and handle.accepted
    if during is not None:
        during()
    result = handle.get_result_async()
    ex.spin_until_future_complete(result, timeout_sec=20.0)
    assert result.done(), "no result"
    ac.destroy()
    return result.result().result


def test_a_goal_runs_one_robots_episode_and_ends_on_its_detector_or_time_limit(fleet):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_msgs.msg import Bool
    from xr1_msgs.action import ExecuteInstruction

    node, client, ex = fleet
    Outcome = ExecuteInstruction.Result
    r1, r2 = node.robots

    # No inputs reach robot1, so it waits; its time limit ends the goal and pauses it.
    res = _run_goal(ex, client, "robot1", "wave", time_limit=1.0)
    assert res.outcome == Outcome.OUTCOME_TIMED_OUT, res.reason
    s1, s2 = r1.status_snapshot(), r2.status_snapshot()
    assert s1.episode_id == 1 and s1.instruction == ""  # ran, then paused
    assert s2.episode_id == 0  # robot2's episode was never touched

    # robot2's detector says success after its goal started: SUCCEEDED, robot1 untouched.
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = client.create_publisher(Bool, "/robot2/sim/success", latched)

    def succeed_once_running():
        deadline = time.monotonic() + 10.0
        while r2.status_snapshot().episode_id != 1:  # the goal's episode has started
            assert time.monotonic() < deadline
            ex.spin_once(timeout_sec=0.05)
        pub.publish(Bool(data=True))

    res = _run_goal(ex, client, "robot2", "put the red cube in the bin",
                    during=succeed_once_running)
    assert res.outcome == Outcome.OUTCOME_SUCCEEDED, res.reason
    assert r2.status_snapshot().instruction == "put the red cube in the bin"
    assert r1.status_snapshot().episode_id == 1

    # A goal the robot cannot run ends at once as REJECTED, with the reason.
    res = _run_goal(ex, client, "robot1", "   ")
    assert res.outcome == Outcome.OUTCOME_REJECTED and "empty" in res.reason
    res = _run_goal(ex, client, "robot1", "x" * 5000)
    assert res.outcome == Outcome.OUTCOME_REJECTED and res.reason
    assert r1.status_snapshot().episode_id == 1
    # The oversized goal is robot1's bad input (a fault event in its status), not robot2's;
    # an empty goal is no fault (it only has nothing to do).
    f1, f2 = r1.status_snapshot().faults, r2.status_snapshot().faults
    assert "instruction_too_long" in f1, f1
    assert not any("instruction" in f for f in f2), f2
