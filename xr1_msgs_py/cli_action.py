"""`action send_goal ACTION TYPE [GOAL] [-f]`: `ros2 action send_goal` on rclpy's ActionClient.

Prints what ros2cli prints (the goal as YAML, `Goal accepted with ID: <uuid hex>`, each
`Feedback:` with -f, `Result:`, `Goal finished with status: SUCCEEDED`). Differences, for
scripts: the exit status is 1 unless the goal SUCCEEDED (ros2cli: always 0), and
`--timeout S` bounds the wait for the action server. Ctrl-C cancels the goal, as in ros2cli.
"""

from __future__ import annotations

import argparse
from typing import Any

from xr1_msgs_py.cli_common import (
    CliError,
    CliNode,
    full_name,
    interface_class,
    message_from_yaml,
    positive_float,
)
from xr1_msgs_py.msgtools import message_to_yaml

_STATUS = {1: "ACCEPTED", 2: "EXECUTING", 3: "CANCELING", 4: "SUCCEEDED", 5: "CANCELED",
           6: "ABORTED"}  # action_msgs/msg/GoalStatus


def _goal(args: argparse.Namespace) -> Any:
    return message_from_yaml(interface_class(args.action_type, "action").Goal, args.goal)


def _yaml(msg: Any) -> str:
    return message_to_yaml(msg, truncate_length=None)


def run_send_goal(cli: CliNode, args: argparse.Namespace) -> int:
    from rclpy.action import ActionClient

    cls = interface_class(args.action_type, "action")
    goal = _goal(args)
    name = full_name(args.action_name)
    client = ActionClient(cli.node, cls, name)
    handle = None
    try:
        print("Waiting for an action server to become available...", flush=True)
        if not client.wait_for_server(timeout_sec=args.timeout):
            raise CliError(f"action server {name} is not available (waited {args.timeout} s)")
        print(f"Sending goal:\n     {_yaml(goal)}", flush=True)
        feedback = (lambda fb: print(f"Feedback:\n    {_yaml(fb.feedback)}", flush=True)
                    ) if args.feedback else None
        handle = cli.result(client.send_goal_async(goal, feedback_callback=feedback), None,
                            f"goal to {name}")
        if not handle.accepted:
            handle = None
            print("Goal was rejected.", flush=True)
            return 1
        print(f"Goal accepted with ID: {bytes(handle.goal_id.uuid).hex()}\n", flush=True)
        result = cli.result(handle.get_result_async(), None, f"result of {name}")
        handle = None
        status = _STATUS.get(result.status, "UNKNOWN")
        print(f"Result:\n    {_yaml(result.result)}", flush=True)
        print(f"Goal finished with status: {status}", flush=True)
        return 0 if status == "SUCCEEDED" else 1
    finally:
        # Interrupted while the goal runs: cancel it rather than leave it running.
        if handle is not None and handle.status in (1, 2) and cli.ok():
            print("Canceling goal...", flush=True)
            try:
                cli.result(handle.cancel_goal_async(), 5.0, "cancel")
                print("Goal canceled.", flush=True)
            except CliError as e:
                print(f"error: {e}", flush=True)
        client.destroy()


def add_parsers(groups: Any) -> None:
    action = groups.add_parser("action", help="the ros2 action verbs")
    verbs = action.add_subparsers(dest="verb", required=True)
    send = verbs.add_parser("send_goal", help="send a goal and print its result")
    send.add_argument("action_name", help="e.g. /xr1_policy_node/execute_instruction")
    send.add_argument("action_type", help="e.g. xr1_msgs/action/ExecuteInstruction")
    send.add_argument("goal", nargs="?", default="{}", help="goal as YAML, e.g. '{order: 5}'")
    send.add_argument("-f", "--feedback", action="store_true", help="print the feedback")
    send.add_argument("--timeout", type=positive_float, default=None,
                      help="give up (exit 1) when no action server appears within this")
    send.set_defaults(run=run_send_goal, check=_goal)
