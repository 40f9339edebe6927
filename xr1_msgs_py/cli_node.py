"""`node list|info`: the `ros2 node` verbs, from rclpy's graph queries."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from xr1_msgs_py.cli_common import (
    CliError,
    CliNode,
    add_spin_time,
    full_name,
    node_names,
    settled,
    split_node_name,
)


def run_list(cli: CliNode, args: argparse.Namespace) -> int:
    names = settled(lambda: tuple(sorted(node_names(cli.node, args.all))) or None,
                    args.spin_time, settle=0.5) or ()
    if args.count_nodes:
        print(len(names))
        return 0
    for name in names:
        print(name)
    if len(names) != len(set(names)):
        print("WARNING: Be aware that there are nodes in the graph that share an exact name, "
              "which can have unintended side effects.", file=sys.stderr)
    return 0


def _hidden(name: str) -> bool:
    return any(part.startswith("_") for part in name.split("/"))


def _sections(node: Any, target: str, include_hidden: bool) -> tuple | None:
    """(title, [(name, types)]) per section of `ros2 node info`; None if the node is gone."""
    from rclpy.action.graph import (
        get_action_client_names_and_types_by_node,
        get_action_server_names_and_types_by_node,
    )
    from rclpy.node import NodeNameNonExistentError

    name, namespace = split_node_name(target)
    queries = (
        ("Subscribers", node.get_subscriber_names_and_types_by_node),
        ("Publishers", node.get_publisher_names_and_types_by_node),
        ("Service Servers", node.get_service_names_and_types_by_node),
        ("Service Clients", node.get_client_names_and_types_by_node),
        ("Action Servers", lambda n, ns: get_action_server_names_and_types_by_node(node, n, ns)),
        ("Action Clients", lambda n, ns: get_action_client_names_and_types_by_node(node, n, ns)),
    )
    out = []
    try:
        for title, query in queries:
            entries = sorted((n, tuple(t)) for n, t in query(name, namespace)
                             if include_hidden or not _hidden(n))
            out.append((title, tuple(entries)))
    except NodeNameNonExistentError:
        return None
    return tuple(out)


def run_info(cli: CliNode, args: argparse.Namespace) -> int:
    target = full_name(args.node_name)

    def snapshot():
        count = node_names(cli.node, include_hidden=True).count(target)
        return None if count == 0 else (count, _sections(cli.node, target, args.include_hidden))

    found = settled(snapshot, args.spin_time, settle=0.5)
    if found is None or found[1] is None:
        raise CliError(f"Unable to find node '{target}'")
    count, sections = found
    if count > 1:
        print(f"There are {count} nodes in the graph with the exact name \"{target}\". You are "
              "seeing information about only one of them.", file=sys.stderr)
    print(target)
    for title, entries in sections:
        print(f"  {title}:")
        for name, types in entries:
            print(f"    {name}: {', '.join(types)}")
        if not entries:
            print()  # ros2cli prints an empty line for an empty section
    return 0


def add_parsers(groups: Any) -> None:
    node = groups.add_parser("node", help="the ros2 node verbs")
    verbs = node.add_subparsers(dest="verb", required=True)
    lst = verbs.add_parser("list", help="list the nodes of the graph")
    lst.add_argument("-a", "--all", action="store_true", help="also hidden nodes (_name)")
    lst.add_argument("-c", "--count-nodes", action="store_true", help="only their number")
    add_spin_time(lst)
    lst.set_defaults(run=run_list)
    info = verbs.add_parser("info", help="topics, services and actions of a node")
    info.add_argument("node_name", help="full node name, e.g. /xr1_policy_node")
    info.add_argument("--include-hidden", action="store_true",
                      help="also hidden topics, services and actions")
    add_spin_time(info)
    info.set_defaults(run=run_info)
