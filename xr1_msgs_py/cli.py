"""`python -m xr1_msgs_py GROUP VERB ...`: the everyday ros2cli verbs on real rclpy.

    topic pub|echo|list|hz|bw|info|type    node list|info
    param list|get|set|describe|dump       interface show
    service call                           action send_goal
    bag play

Same grammar and output as ros2cli (message values as YAML, --once, -r RATE, --qos-*, ...)
for any installed interface named `pkg/msg/Type` or `pkg/Type` (srv, action alike). xr1
additions, for scripts and tests: `echo --timeout S`, `hz|bw --duration S`, `--spin-time S`
(longest wait for discovery), `--timeout S` on service/action/param calls. Errors print one
line and exit non-zero. ros2cli asks its daemon about the graph; this CLI has none, so each
command discovers the graph itself (well under a second on one machine).
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from xr1_msgs_py import (
    cli_action,
    cli_bag,
    cli_interface,
    cli_node,
    cli_param,
    cli_service,
    cli_topic,
)
from xr1_msgs_py.cli_common import CliError, CliNode, own_node_name
from xr1_msgs_py.msgtools import FieldError, MessageTypeError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m xr1_msgs_py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    groups = parser.add_subparsers(dest="group", required=True)
    for module in (cli_topic, cli_node, cli_param, cli_interface, cli_service, cli_action,
                   cli_bag):
        module.add_parsers(groups)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if hasattr(args, "offline"):  # needs no ROS graph (interface show)
            return args.offline(args)
        # Check what needs no ROS graph first (types, YAML values), so a typo fails at once.
        if getattr(args, "check", None):
            args.check(args)
        return _with_node(args)
    except (CliError, MessageTypeError, FieldError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:  # `... | head` closed the pipe: stop quietly (Python's docs recipe)
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


def _with_node(args: argparse.Namespace) -> int:
    from rclpy.executors import ExternalShutdownException

    cli = CliNode(getattr(args, "own_node_name", None) or own_node_name(args.verb))
    try:
        return args.run(cli, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        cli.close()
