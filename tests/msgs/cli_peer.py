"""The ROS node the CLI tests query (plain rclpy, none of the CLI code): `/cli_test/peer`.

Parameters of each kind, one read-only, and a set-parameters callback that refuses a bad
value with a reason (as the policy node does); a publisher, a subscription, two services and
an action server (test_msgs/action/Fibonacci: order > 40 is rejected, order 0 aborts).

    python cli_peer.py      prints READY when everything exists; exits when stdin closes.
"""

import sys
import threading
import time

import rclpy
from geometry_msgs.msg import Twist
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.action import ActionServer, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from std_msgs.msg import String
from std_srvs.srv import SetBool, Trigger
from test_msgs.action import Fibonacci


def declare_parameters(node) -> None:
    node.declare_parameter("dry_run", False, ParameterDescriptor(description="publish no command"))
    node.declare_parameter("trigger_remaining", 10)
    node.declare_parameter("control_rate_hz", 100.0, ParameterDescriptor(
        description="control tick rate [Hz]", read_only=True))
    node.declare_parameter("mode", "slow")
    node.declare_parameter("cameras", ["ego", "left_wrist"])
    node.declare_parameter("limits.max_speed", 1.5)

    def check(params) -> SetParametersResult:
        for p in params:
            if p.name == "trigger_remaining" and p.value < 1:
                return SetParametersResult(successful=False,
                                           reason="trigger_remaining: must be >= 1")
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(check)


def fibonacci_server(node) -> ActionServer:
    def on_goal(goal) -> GoalResponse:
        return GoalResponse.REJECT if goal.order > 40 else GoalResponse.ACCEPT

    def execute(handle):
        sequence = [0, 1]
        for i in range(1, handle.request.order):
            sequence.append(sequence[i] + sequence[i - 1])
            handle.publish_feedback(Fibonacci.Feedback(sequence=sequence))
            time.sleep(0.1)
        if handle.request.order == 0:
            handle.abort()
        else:
            handle.succeed()
        return Fibonacci.Result(sequence=sequence)

    return ActionServer(node, Fibonacci, "fibonacci", execute, goal_callback=on_goal,
                        callback_group=ReentrantCallbackGroup())


def main() -> None:
    rclpy.init()
    node = rclpy.create_node("peer", namespace="/cli_test")
    declare_parameters(node)
    chatter = node.create_publisher(String, "chatter", 10)
    node.create_timer(0.05, lambda: chatter.publish(String(data="hello")))  # 20 Hz
    node.create_subscription(Twist, "cmd", lambda _m: None, 10)
    triggered = [0]

    def trigger(_req, res):
        triggered[0] += 1
        res.success, res.message = True, f"triggered {triggered[0]}"
        return res

    def set_bool(req, res):
        res.success, res.message = req.data, f"got {req.data}"
        return res

    node.create_service(Trigger, "trigger", trigger)
    node.create_service(SetBool, "set_bool", set_bool)
    fibonacci_server(node)
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    print("READY", flush=True)
    deadline = time.monotonic() + 600
    while not stop.is_set() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
