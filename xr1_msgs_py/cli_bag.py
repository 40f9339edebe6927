"""`bag play BAG [--rate R] [--clock [HZ]] [--loop]`: `ros2 bag play` for rosbag2 MCAP bags.

Each recorded message goes out on its topic with its recorded type, as the recorded CDR
bytes (no deserialisation), at its recorded time relative to the first message, divided by
--rate. `--clock` also publishes /clock (rosgraph_msgs/Clock) with the playback time, at HZ
(40 without a value, as rosbag2), for use_sim_time nodes. Publishers take the recorded QoS
when all recorded offers agree (metadata.yaml), else reliable + volatile, as rosbag2.

The file is read by xr1's bag reader (xr1_msgs_py.bag), which also reads a
truncated or torn bag up to its last readable record: play then sends what is readable,
prints on stderr where and why reading stopped, and exits 0, as ros2 bag play warns and
goes on; exit 1 only when nothing at all is readable. Messages are played in file order
(xr1's recorder writes them in time order).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from xr1_msgs_py.cli_common import CliError, CliNode, nonnegative_float, positive_float
from xr1_msgs_py.matching import wait_for_subscribers
from xr1_msgs_py.msgtools import MessageTypeError, get_message_class

CLOCK_HZ = 40.0  # rosbag2's default for a bare --clock


def _recorded_qos(bag: Path) -> dict[str, list[dict]]:
    """topic -> offered QoS profiles from metadata.yaml ({} when there is none)."""
    meta = bag / "metadata.yaml" if bag.is_dir() else bag.with_name("metadata.yaml")
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        out = {}
        for entry in info.get("topics_with_message_count", []):
            t = entry["topic_metadata"]
            offered = t.get("offered_qos_profiles") or []
            out[t["name"]] = yaml.safe_load(offered) if isinstance(offered, str) else offered
        return out
    except (OSError, KeyError, TypeError, yaml.YAMLError):
        return {}


def _qos(offered: list[dict]) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    def agreed(key: str, names: dict) -> Any:
        # metadata v9 writes names ("reliable"), older rosbag2 the rmw enum numbers.
        values = {names.get(str(p.get(key)).lower()) for p in offered if isinstance(p, dict)}
        return values.pop() if len(values) == 1 and None not in values else None

    reliability = agreed("reliability", {"reliable": ReliabilityPolicy.RELIABLE, "1":
                                         ReliabilityPolicy.RELIABLE, "best_effort":
                                         ReliabilityPolicy.BEST_EFFORT, "2":
                                         ReliabilityPolicy.BEST_EFFORT})
    durability = agreed("durability", {"transient_local": DurabilityPolicy.TRANSIENT_LOCAL,
                                       "1": DurabilityPolicy.TRANSIENT_LOCAL,
                                       "volatile": DurabilityPolicy.VOLATILE,
                                       "2": DurabilityPolicy.VOLATILE})
    # Deep history: a bag replays bursts (faster with --rate) that a depth-10 reliable writer
    # would overwrite before its readers acknowledged them.
    return QoSProfile(depth=1000, reliability=reliability or ReliabilityPolicy.RELIABLE,
                      durability=durability or DurabilityPolicy.VOLATILE)


class _Clock:
    """Publishes the playback time on /clock every 1/HZ seconds of wall time."""

    def __init__(self, cli: CliNode, hz: float) -> None:
        from rosgraph_msgs.msg import Clock

        from xr1_msgs_py.qos import CLOCK_QOS

        self._msg = Clock()
        self.pub = cli.node.create_publisher(Clock, "/clock", CLOCK_QOS)
        self.period = 1.0 / hz
        self.next_due = 0.0

    def publish(self, bag_ns: int, now: float) -> None:
        self._msg.clock.sec, self._msg.clock.nanosec = divmod(bag_ns, 1_000_000_000)
        self.pub.publish(self._msg)
        self.next_due = now + self.period


def run_play(cli: CliNode, args: argparse.Namespace) -> int:
    from xr1_msgs_py.bag import inspect, iter_messages

    try:
        report = inspect(args.bag)
    except (FileNotFoundError, ValueError) as e:
        raise CliError(str(e)) from None
    if report.message_count == 0:
        raise CliError(f"nothing to play in {args.bag}: "
                       f"{report.error or 'the bag holds no messages'}")
    offered = _recorded_qos(Path(args.bag))
    publishers = {}
    for topic, type_name in sorted(report.types.items()):
        if args.topics and topic not in args.topics:
            continue
        try:
            cls = get_message_class(type_name)
        except MessageTypeError as e:  # as rosbag2: skip the topic, play the rest
            print(f"WARNING: ignoring topic {topic}: {e}", file=sys.stderr)
            continue
        publishers[topic] = cli.node.create_publisher(cls, topic, _qos(offered.get(topic, [])))
    clock = _Clock(cli, args.clock) if args.clock else None
    if args.wait_for_subscribers:
        _wait_for_subscribers([*publishers.values(), *([clock.pub] if clock else [])],
                              args.wait_for_subscribers)
    first = report.first_ns
    span = (report.last_ns - first) / 1e9
    print(f"Playing {report.path}: {report.message_count} messages on {len(publishers)} "
          f"topics, {span:.3f} s of recording at rate {args.rate:g}", flush=True)
    # Ctrl-C ends the playback between two messages. An interrupt raised inside rclpy's calls
    # (its default) could leave a handle lock held, and the process then hung on exit.
    stop = threading.Event()
    if threading.current_thread() is threading.main_thread():  # (main() called in-process)
        signal.signal(signal.SIGINT, lambda *_: stop.set())
    while not stop.wait(args.delay):  # the delay gives subscribers time to match
        start = time.monotonic()
        played = 0
        for topic, _type, stamp, data in iter_messages(args.bag):
            pub = publishers.get(topic)
            if pub is None:
                continue
            due = start + (stamp - first) / 1e9 / args.rate
            while clock is not None and clock.next_due < due and not stop.is_set():
                _sleep_until(clock.next_due, stop)
                clock.publish(first + int((time.monotonic() - start) * args.rate * 1e9),
                              time.monotonic())
            if _sleep_until(due, stop):
                break
            pub.publish(data)
            played += 1
        if clock is not None:
            clock.publish(report.last_ns, time.monotonic())
        elapsed = time.monotonic() - start
        print(f"Played {played} messages in {elapsed:.3f} s", flush=True)
        if report.error:
            print(f"WARNING: {report.path} is damaged, playback stopped there: {report.error} "
                  f"({report.message_count} readable messages)", file=sys.stderr, flush=True)
        if not args.loop or not cli.ok():
            break
    _drain(publishers.values())
    return 0


def _wait_for_subscribers(publishers: list, timeout: float) -> None:
    missing = wait_for_subscribers(publishers, timeout)
    if missing:
        print(f"WARNING: no subscriber on {missing} after {timeout:g} s; playing anyway",
              file=sys.stderr)


def _sleep_until(deadline: float, stop: threading.Event) -> bool:
    """Wait until `deadline` (monotonic); True when interrupted first."""
    return stop.wait(max(0.0, deadline - time.monotonic()))


def _drain(publishers) -> None:
    """Let reliable readers get the last messages before the process exits."""
    from rclpy.duration import Duration

    for pub in publishers:
        pub.wait_for_all_acked(Duration(seconds=2))


def add_parsers(groups: Any) -> None:
    bag = groups.add_parser("bag", help="the ros2 bag verbs (play)")
    verbs = bag.add_subparsers(dest="verb", required=True)
    play = verbs.add_parser("play", help="replay a rosbag2 MCAP bag onto its topics")
    play.add_argument("bag", help="rosbag2 directory or .mcap file")
    play.add_argument("-r", "--rate", type=positive_float, default=1.0,
                      help="playback speed factor (default 1: recorded rate)")
    play.add_argument("--clock", type=positive_float, nargs="?", const=CLOCK_HZ, default=None,
                      metavar="HZ", help=f"publish /clock at HZ (default {CLOCK_HZ:g})")
    play.add_argument("-l", "--loop", action="store_true", help="play again and again")
    play.add_argument("--topics", nargs="+", default=None, help="play only these topics")
    play.add_argument("--wait-for-subscribers", type=positive_float, default=None, metavar="S",
                      help="first wait (up to S seconds) until every played topic has a "
                           "subscriber (xr1 addition; discovery can take seconds)")
    play.add_argument("-d", "--delay", type=nonnegative_float, default=0.5,
                      help="seconds to wait before playing, each loop (default 0.5)")
    play.set_defaults(run=run_play)
