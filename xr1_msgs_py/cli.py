"""`python -m xr1_msgs_py topic pub|echo|list|hz`: the `ros2 topic` verbs on real rclpy.

Same grammar as ros2cli (message values as YAML, --once, -r RATE, -t TIMES, --qos-*),
for any installed message type named `pkg/msg/Type` or `pkg/Type`. xr1 additions, for
scripts and tests: `echo --timeout S` (with --once: exit 1 if nothing arrived) and
`hz --duration S` (stop after S seconds). Errors print one line and exit non-zero.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

import yaml

from xr1_msgs_py.hz import DEFAULT_WINDOW_SIZE, TopicHz
from xr1_msgs_py.msgtools import (
    FieldError,
    MessageTypeError,
    get_field,
    get_message_class,
    message_to_yaml,
    set_message_fields,
)


class CliError(Exception):
    """A user error: printed as one line, exit status 1."""


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be positive, got {text}")
    return value


def _nonnegative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be non-negative, got {text}")
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be a positive integer, got {text}")
    return value


def _add_qos_arguments(parser: argparse.ArgumentParser) -> None:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSPresetProfiles, ReliabilityPolicy

    parser.add_argument("--qos-profile", choices=QoSPresetProfiles.short_keys(),
                        help="QoS preset to start from")
    parser.add_argument("--qos-depth", type=_nonnegative_int, help="queue depth")
    parser.add_argument("--qos-history", choices=HistoryPolicy.short_keys())
    parser.add_argument("--qos-reliability", choices=ReliabilityPolicy.short_keys())
    parser.add_argument("--qos-durability", choices=DurabilityPolicy.short_keys())


def _qos_from_args(args: argparse.Namespace, default: Any) -> Any:
    import copy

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


def _full_name(topic: str) -> str:
    return topic if topic.startswith("/") else "/" + topic


def _wait_topic_type(node: Any, topic: str, timeout: float | None) -> type:
    """Class of the one type published on `topic`, waiting for it to appear."""
    deadline = None if timeout is None else time.monotonic() + timeout
    warned = False
    while True:
        for name, types in node.get_topic_names_and_types():
            if name == topic:
                if len(types) > 1:
                    raise CliError(f"topic {topic} has more than one type: {types}; give TYPE")
                return get_message_class(types[0])
        if deadline is not None and time.monotonic() > deadline:
            raise CliError(f"topic {topic} is not published (waited {timeout} s); give TYPE")
        if not warned:
            print(f"WARNING: topic [{topic}] does not appear to be published yet", file=sys.stderr)
            warned = True
        time.sleep(0.1)


def _spin_until(node: Any, done: Callable[[], bool], timeout: float | None) -> bool:
    import rclpy

    deadline = None if timeout is None else time.monotonic() + timeout
    while rclpy.ok() and not done():
        if deadline is not None and time.monotonic() > deadline:
            return False
        rclpy.spin_once(node, timeout_sec=0.05)
    return done()


def _run_pub(node: Any, args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.duration import Duration
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    cls = get_message_class(args.message_type)
    msg = _message_from_yaml(cls, args.values)
    qos = _qos_from_args(args, QoSProfile(depth=10))
    pub = node.create_publisher(cls, args.topic_name, qos)
    times = 1 if args.once else args.times
    wait_for = args.wait_matching_subscriptions
    if wait_for is None:
        wait_for = 1 if times else 0
    deadline = time.monotonic() + args.max_wait_time_secs
    while pub.get_subscription_count() < wait_for and rclpy.ok():
        if time.monotonic() > deadline:
            print(f"WARNING: {pub.get_subscription_count()} of {wait_for} matching subscriptions "
                  f"after {args.max_wait_time_secs} s; publishing anyway", file=sys.stderr)
            break
        time.sleep(0.02)
    print("publisher: beginning loop", flush=True)
    period = 1.0 / args.rate
    start = time.monotonic()
    count = 0
    while rclpy.ok() and (times == 0 or count < times):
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


def _message_from_yaml(cls: type, text: str) -> Any:
    try:
        values = yaml.safe_load(text)
    except yaml.YAMLError as e:
        raise CliError(f"values are not valid YAML: {' '.join(str(e).split())}") from None
    if values is None:
        values = {}
    if not isinstance(values, dict):
        raise CliError(f"values must be a YAML mapping such as \"{{data: hi}}\", got {text!r}")
    msg = cls(check_fields=True)
    set_message_fields(msg, values)
    return msg


def _run_echo(node: Any, args: argparse.Namespace) -> int:
    topic = _full_name(args.topic_name)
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
        if not _spin_until(node, lambda: received > 0, args.timeout):
            raise CliError(f"no message on {topic} within {args.timeout} s")
        return 0
    _spin_until(node, lambda: False, args.timeout)
    return 0


def _run_hz(node: Any, args: argparse.Namespace) -> int:
    import rclpy

    topic = _full_name(args.topic_name)
    start = time.monotonic()
    cls = _wait_topic_type(node, topic, args.duration)
    hz = TopicHz(args.window_size)
    # raw=True: count serialized messages without deserializing them (as ros2cli does).
    node.create_subscription(cls, topic, lambda _m: hz.record(time.monotonic_ns()),
                             _adapted_qos(node, topic), raw=True)
    printed_at = time.monotonic()
    printed_count = 0
    printed_any = False
    while rclpy.ok():
        if args.duration is not None and time.monotonic() - start > args.duration:
            break
        rclpy.spin_once(node, timeout_sec=0.05)
        if time.monotonic() - printed_at >= 1.0:
            printed_at = time.monotonic()
            stats = hz.stats()
            if stats is not None and hz.count != printed_count:
                printed_count = hz.count
                printed_any = True
                print(stats.format(), flush=True)
            else:
                print("no new messages", flush=True)
    if not printed_any:
        raise CliError(f"no messages measured on {topic}")
    return 0


def _run_list(node: Any, args: argparse.Namespace) -> int:
    time.sleep(args.spin_time)  # discovery runs in the middleware's threads
    topics = sorted(node.get_topic_names_and_types())
    if not args.include_hidden_topics:
        topics = [(n, t) for n, t in topics if not any(p.startswith("_") for p in n.split("/"))]
    if args.count_topics:
        print(len(topics))
        return 0
    for name, types in topics:
        print(f"{name} [{', '.join(types)}]" if args.show_types else name)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m xr1_msgs_py", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    groups = parser.add_subparsers(dest="group", required=True)
    topic = groups.add_parser("topic", help="the ros2 topic verbs")
    verbs = topic.add_subparsers(dest="verb", required=True)

    pub = verbs.add_parser("pub", help="publish a message to a topic")
    pub.add_argument("topic_name", help="e.g. /instruction")
    pub.add_argument("message_type", help="e.g. std_msgs/msg/String")
    pub.add_argument("values", nargs="?", default="{}", help='YAML, e.g. "{data: hello}"')
    pub.add_argument("-r", "--rate", type=_positive_float, default=1.0, help="Hz (default 1)")
    pub.add_argument("-p", "--print", type=_nonnegative_int, default=1, metavar="N",
                     help="print every N-th published message (0: never)")
    once = pub.add_mutually_exclusive_group()
    once.add_argument("-1", "--once", action="store_true", help="publish one message and exit")
    once.add_argument("-t", "--times", type=_nonnegative_int, default=0,
                      help="publish this many times and exit")
    pub.add_argument("-w", "--wait-matching-subscriptions", type=_nonnegative_int, default=None,
                     help="wait for N matching subscriptions (default 1 with --once/--times, else 0)")
    pub.add_argument("--max-wait-time-secs", type=_positive_float, default=10.0,
                     help="bound on that wait and on acknowledgement (default 10)")
    pub.add_argument("-n", "--node-name", help="name of the publishing node")
    _add_qos_arguments(pub)

    echo = verbs.add_parser("echo", help="print messages of a topic as YAML")
    echo.add_argument("topic_name")
    echo.add_argument("message_type", nargs="?", help="default: the type published on the topic")
    echo.add_argument("--once", action="store_true", help="print one message and exit")
    echo.add_argument("--field", help="print only this (dotted) field, e.g. header.stamp")
    echo.add_argument("--timeout", type=_positive_float, default=None,
                      help="give up after this many seconds (exit 1 with --once)")
    echo.add_argument("-f", "--full-length", action="store_true", help="do not truncate arrays")
    echo.add_argument("-l", "--truncate-length", type=_nonnegative_int, default=128)
    echo.add_argument("--no-arr", action="store_true", help="do not print arrays")
    echo.add_argument("--no-str", action="store_true", help="do not print strings")
    echo.add_argument("--flow-style", action="store_true", help="YAML flow style")
    _add_qos_arguments(echo)

    lst = verbs.add_parser("list", help="list topics")
    lst.add_argument("-t", "--show-types", action="store_true")
    lst.add_argument("-c", "--count-topics", action="store_true")
    lst.add_argument("--include-hidden-topics", action="store_true")
    lst.add_argument("--spin-time", type=_positive_float, default=1.5,
                     help="seconds to wait for discovery (default 1.5)")

    hz = verbs.add_parser("hz", help="print the receive rate of a topic")
    hz.add_argument("topic_name")
    hz.add_argument("-w", "--window", dest="window_size", type=_positive_int,
                    default=DEFAULT_WINDOW_SIZE, help="messages in the rate window")
    hz.add_argument("--duration", type=_positive_float, default=None,
                    help="stop after this many seconds")
    return parser


_VERBS = {"pub": _run_pub, "echo": _run_echo, "list": _run_list, "hz": _run_hz}


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        # Check what needs no ROS graph first, so a typo fails in milliseconds.
        if getattr(args, "message_type", None):
            get_message_class(args.message_type)
        if args.verb == "pub":
            _message_from_yaml(get_message_class(args.message_type), args.values)
        return _with_node(args)
    except (CliError, MessageTypeError, FieldError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 1


def _with_node(args: argparse.Namespace) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from xr1_msgs_py.transport import configure_fastdds

    configure_fastdds()
    rclpy.init(args=[sys.argv[0]])
    name = getattr(args, "node_name", None) or f"_xr1_topic_{args.verb}_{os.getpid()}"
    node = rclpy.create_node(name, start_parameter_services=False)
    try:
        return _VERBS[args.verb](node, args)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
