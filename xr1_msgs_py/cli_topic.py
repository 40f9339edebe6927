"""`topic pub|echo|list|hz|bw|info|type`: the `ros2 topic` verbs on real rclpy."""

from __future__ import annotations

import argparse
import copy
import sys
import time
from typing import Any

from xr1_msgs_py.bw import DEFAULT_WINDOW_SIZE as BW_WINDOW
from xr1_msgs_py.bw import TopicBandwidth
from xr1_msgs_py.cli_common import (
    CliError,
    CliNode,
    add_spin_time,
    full_name,
    message_from_yaml,
    nonnegative_int,
    positive_float,
    positive_int,
    settled,
)
from xr1_msgs_py.hz import DEFAULT_WINDOW_SIZE, TopicHz
from xr1_msgs_py.matching import wait_for_subscribers
from xr1_msgs_py.msgtools import get_field, get_message_class, message_to_yaml


def _add_qos_arguments(parser: argparse.ArgumentParser) -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPresetProfiles, ReliabilityPolicy

    parser.add_argument("--qos-profile", choices=QoSPresetProfiles.short_keys(),
                        help="QoS preset to start from")
    parser.add_argument("--qos-depth", type=nonnegative_int, help="queue depth")
    parser.add_argument("--qos-history", choices=HistoryPolicy.short_keys())
    parser.add_argument("--qos-reliability", choices=ReliabilityPolicy.short_keys())
    parser.add_argument("--qos-durability", choices=DurabilityPolicy.short_keys())


def _qos_from_args(args: argparse.Namespace, default: Any) -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPresetProfiles, ReliabilityPolicy

    profile = copy.copy(QoSPresetProfiles.get_from_short_key(args.qos_profile)
                        if args.qos_profile else default)
    if args.qos_history:
        profile.history = HistoryPolicy.get_from_short_key(args.qos_history)
    if args.qos_depth is not None:
        profile.depth = args.qos_depth
    if args.qos_reliability:
        profile.reliability = ReliabilityPolicy.get_from_short_key(args.qos_reliability)
    if args.qos_durability:
        profile.durability = DurabilityPolicy.get_from_short_key(args.qos_durability)
    return profile


def _qos_set(args: argparse.Namespace) -> bool:
    return bool(args.qos_profile or args.qos_reliability or args.qos_durability
                or args.qos_history or args.qos_depth is not None)


def _adapted_qos(node: Any, topic: str) -> Any:
    """Reader QoS that matches the topic's publishers, as ros2cli's echo does."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    pubs = node.get_publishers_info_by_topic(topic)
    reliable = bool(pubs) and all(p.qos_profile.reliability == ReliabilityPolicy.RELIABLE for p in pubs)
    latched = bool(pubs) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in pubs)
    return QoSProfile(
        depth=10,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def _topic_types(node: Any, topic: str) -> list[str] | None:
    for name, types in node.get_topic_names_and_types():
        if name == topic:
            return types
    return None


def _wait_topic_type(node: Any, topic: str, timeout: float | None) -> type:
    """Class of the one type published on `topic`, waiting for it to appear."""
    deadline = None if timeout is None else time.monotonic() + timeout
    warned = False
    while True:
        types = _topic_types(node, topic)
        if types is not None:
            if len(types) > 1:
                raise CliError(f"topic {topic} has more than one type: {types}; give TYPE")
            return get_message_class(types[0])
        if deadline is not None and time.monotonic() > deadline:
            raise CliError(f"topic {topic} is not published (waited {timeout} s); give TYPE")
        if not warned:
            print(f"WARNING: topic [{topic}] does not appear to be published yet", file=sys.stderr)
            warned = True
        time.sleep(0.1)


def run_pub(cli: CliNode, args: argparse.Namespace) -> int:
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    cls = get_message_class(args.message_type)
    msg = message_from_yaml(cls, args.values)
    qos = _qos_from_args(args, QoSProfile(depth=10))
    pub = cli.node.create_publisher(cls, args.topic_name, qos)
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions
    if wait_for is None:
        wait_for = 1 if times else 0
    if wait_for_subscribers([pub], args.max_wait_time_secs, minimum=wait_for, ok=cli.ok) and cli.ok():
        print(f"WARNING: {pub.get_subscription_count()} of {wait_for} matching subscriptions "
              f"after {args.max_wait_time_secs} s; publishing anyway", file=sys.stderr)
    print("publisher: beginning loop", flush=True)
    period = 1.0 / args.rate
    start = time.monotonic()
    count = 0
    while cli.ok() and (times == 0 or count < times):
        # Absolute deadlines: the average rate stays exact even when a sleep runs late.
        delay = start + count * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        pub.publish(msg)
        count += 1
        if args.print and count % args.print == 0:
            print(f"publishing #{count}: {msg!r}\n", flush=True)
    if qos.reliability == ReliabilityPolicy.RELIABLE:
        pub.wait_for_all_acked(Duration(seconds=args.max_wait_time_secs))
    else:
        time.sleep(0.1)  # let the last sample reach the wire before the process exits
    return 0


def run_echo(cli: CliNode, args: argparse.Namespace) -> int:
    node = cli.node
    topic = full_name(args.topic_name)
    cls = (get_message_class(args.message_type) if args.message_type
           else _wait_topic_type(node, topic, args.timeout))
    if args.field:
        get_field(cls(), args.field)  # fail now, not at the first message
    qos = _qos_from_args(args, _adapted_qos(node, topic)) if _qos_set(args) else _adapted_qos(node, topic)
    truncate = None if args.full_length else args.truncate_length
    received = 0

    def callback(msg: Any) -> None:
        nonlocal received
        if args.once and received:
            return
        received += 1
        if args.field:
            value = get_field(msg, args.field)
            if hasattr(value, "get_fields_and_field_types"):
                text = message_to_yaml(value, truncate, args.no_arr, args.no_str, args.flow_style)
            else:
                text = str(value) + "\n"
        else:
            text = message_to_yaml(msg, truncate, args.no_arr, args.no_str, args.flow_style)
        sys.stdout.write(text + "---\n")
        sys.stdout.flush()

    node.create_subscription(cls, topic, callback, qos)
    if args.once:
        if not cli.spin_until(lambda: received > 0, args.timeout):
            raise CliError(f"no message on {topic} within {args.timeout} s")
        return 0
    cli.spin_until(lambda: False, args.timeout)
    return 0


def _measure(cli: CliNode, args: argparse.Namespace, on_message, report) -> None:
    """Raw subscription to the topic (sizes and times without deserialising, as ros2cli),
    `report()` once a second, for --duration seconds once subscribed, or until Ctrl-C.
    The topic must appear within --spin-time (default: --duration, or no limit)."""
    topic = full_name(args.topic_name)
    cls = _wait_topic_type(cli.node, topic, args.spin_time or args.duration)
    cli.node.create_subscription(cls, topic, on_message, _adapted_qos(cli.node, topic), raw=True)
    start = printed_at = time.monotonic()
    while cli.ok():
        if args.duration is not None and time.monotonic() - start > args.duration:
            break
        cli.executor.spin_once(timeout_sec=0.05)
        if time.monotonic() - printed_at >= 1.0:
            printed_at = time.monotonic()
            report()


def run_hz(cli: CliNode, args: argparse.Namespace) -> int:
    hz = TopicHz(args.window_size)
    printed = {"count": 0, "any": False}

    def report() -> None:
        stats = hz.stats()
        if stats is not None and hz.count != printed["count"]:
            printed.update(count=hz.count, any=True)
            print(stats.format(), flush=True)
        else:
            print("no new messages", flush=True)

    _measure(cli, args, lambda _m: hz.record(time.monotonic_ns()), report)
    if not printed["any"]:
        raise CliError(f"no messages measured on {full_name(args.topic_name)}")
    return 0


def run_bw(cli: CliNode, args: argparse.Namespace) -> int:
    bw = TopicBandwidth(args.window_size)
    printed = {"any": False}
    print(f"Subscribed to [{full_name(args.topic_name)}]", flush=True)

    def report() -> None:
        stats = bw.stats(time.monotonic())
        if stats is not None:  # ros2cli prints nothing until two messages arrived
            printed["any"] = True
            print(stats.format(), flush=True)

    _measure(cli, args, lambda raw: bw.record(time.monotonic(), len(raw)), report)
    if not printed["any"]:
        raise CliError(f"no messages measured on {full_name(args.topic_name)}")
    return 0


def run_list(cli: CliNode, args: argparse.Namespace) -> int:
    time.sleep(args.spin_time)  # discovery runs in the middleware's threads
    topics = sorted(cli.node.get_topic_names_and_types())
    if not args.include_hidden_topics:
        topics = [(n, t) for n, t in topics if not any(p.startswith("_") for p in n.split("/"))]
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def run_type(cli: CliNode, args: argparse.Namespace) -> int:
    topic = full_name(args.topic_name)
    types = settled(lambda: _topic_types(cli.node, topic), args.spin_time)
    if types is None:
        raise CliError(f"Unknown topic '{topic}'")
    for t in types:
        print(t)
    return 0


UNKNOWN_NODE = "_NODE_NAME_UNKNOWN_"  # rmw's placeholder for a node not yet discovered


def run_info(cli: CliNode, args: argparse.Namespace) -> int:
    node = cli.node
    topic = full_name(args.topic_name)

    def snapshot():
        types = _topic_types(node, topic)
        if types is None:
            return None
        pubs = node.get_publishers_info_by_topic(topic)
        subs = node.get_subscriptions_info_by_topic(topic)
        return tuple(types), tuple(map(str, pubs)), tuple(map(str, subs))

    # The middleware can list an endpoint before the owning node's name reaches it (that comes
    # on a topic of its own), and then names it _NODE_NAME_UNKNOWN_: wait for the name too.
    found = settled(snapshot, args.spin_time, settle=0.5,
                    complete=lambda found: UNKNOWN_NODE not in "".join(found[1] + found[2]))
    if found is None:
        raise CliError(f"Unknown topic '{topic}'")
    types, pubs, subs = found
    # ros2cli's layout: blank lines between the blocks in verbose mode; the endpoint blocks
    # are rclpy's TopicEndpointInfo text (node, type, type hash, GID, QoS).
    end = "\n\n" if args.verbose else "\n"
    print(f"Type: {types[0] if len(types) == 1 else list(types)}", end=end)
    print(f"Publisher count: {len(pubs)}", end=end)
    for info in pubs if args.verbose else ():
        print(info, end=end)
    print(f"Subscription count: {len(subs)}", end=end)
    for info in subs if args.verbose else ():
        print(info, end=end)
    return 0


def add_parsers(groups: Any) -> None:
    topic = groups.add_parser("topic", help="the ros2 topic verbs")
    verbs = topic.add_subparsers(dest="verb", required=True)

    pub = verbs.add_parser("pub", help="publish a message to a topic")
    pub.add_argument("topic_name", help="e.g. /instruction")
    pub.add_argument("message_type", help="e.g. std_msgs/msg/String")
    pub.add_argument("values", nargs="?", default="{}", help='YAML, e.g. "{data: hello}"')
    pub.add_argument("-r", "--rate", type=positive_float, default=1.0, help="Hz (default 1)")
    pub.add_argument("-p", "--print", type=nonnegative_int, default=1, metavar="N",
                     help="print every N-th published message (0: never)")
    once = pub.add_mutually_exclusive_group()
    once.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    once.add_argument("-t", "--times", type=nonnegative_int, default=0,
                      help="publish this many times and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=nonnegative_int, default=None,
                     help="wait for N matching subscriptions (default 1 with --once/--times, else 0)")
    pub.add_argument("--max-wait-time-secs", type=positive_float, default=10.0,
                     help="bound on that wait and on acknowledgement (default 10)")
    pub.add_argument("-n", "--node-name", dest="own_node_name",
                     help="name of the publishing node")
    _add_qos_arguments(pub)
    pub.set_defaults(run=run_pub, check=lambda a: message_from_yaml(
        get_message_class(a.message_type), a.values))

    echo = verbs.add_parser("echo", help="print messages of a topic as YAML")
    echo.add_argument("topic_name")
    echo.add_argument("message_type", nargs="?", help="default: the type published on the topic")
    echo.add_argument("--once", action="store_true", help="print one message and exit")
    echo.add_argument("--field", help="print only this (dotted) field, e.g. header.stamp")
    echo.add_argument("--timeout", type=positive_float, default=None,
                      help="give up after this many seconds (exit 1 with --once)")
    echo.add_argument("-f", "--full-length", action="store_true", help="do not truncate arrays")
    echo.add_argument("-l", "--truncate-length", type=nonnegative_int, default=128)
    echo.add_argument("--no-arr", action="store_true", help="do not print arrays")
    echo.add_argument("--no-str", action="store_true", help="do not print strings")
    echo.add_argument("--flow-style", action="store_true", help="YAML flow style")
    _add_qos_arguments(echo)
    echo.set_defaults(run=run_echo, check=_check_echo)

    lst = verbs.add_parser("list", help="list topics")
    lst.add_argument("-t", "--show-types", action="store_true")
    lst.add_argument("-c", "--count-topics", action="store_true")
    lst.add_argument("--include-hidden-topics", action="store_true")
    lst.add_argument("--spin-time", type=positive_float, default=1.5,
                     help="seconds to wait for discovery (default 1.5)")
    lst.set_defaults(run=run_list)

    for name, run, window, what in (("hz", run_hz, DEFAULT_WINDOW_SIZE, "receive rate"),
                                    ("bw", run_bw, BW_WINDOW, "bandwidth")):
        p = verbs.add_parser(name, help=f"print the {what} of a topic")
        p.add_argument("topic_name")
        p.add_argument("-w", "--window", dest="window_size", type=positive_int, default=window,
                       help=f"messages in the window (default {window})")
        p.add_argument("--duration", type=positive_float, default=None,
                       help="stop after measuring this many seconds")
        p.add_argument("--spin-time", type=positive_float, default=None,
                       help="longest wait for the topic to appear (default: --duration, "
                            "or no limit)")
        p.set_defaults(run=run)

    info = verbs.add_parser("info", help="type, publishers and subscriptions of a topic")
    info.add_argument("topic_name")
    info.add_argument("-v", "--verbose", action="store_true",
                      help="each endpoint: node, type hash, GID, QoS")
    add_spin_time(info)
    info.set_defaults(run=run_info)

    typ = verbs.add_parser("type", help="print the type of a topic")
    typ.add_argument("topic_name")
    add_spin_time(typ)
    typ.set_defaults(run=run_type)


def _check_echo(args: argparse.Namespace) -> None:
    if args.message_type:
        cls = get_message_class(args.message_type)
        if args.field:
            get_field(cls(), args.field)
