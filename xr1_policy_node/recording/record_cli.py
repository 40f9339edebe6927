"""`record`: subscribe over rclpy like `ros2 bag record` and write a rosbag2 MCAP directory.

Subscriptions are raw (the CDR bytes from the wire are stored, never re-serialised), with the
reliability/durability the publishers offer (as rosbag2 adapts it), created as soon as a listed
topic appears in the graph. Log time = receive time on the node clock (sim time with
--use-sim-time); publish time = the publisher's source timestamp.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from pathlib import Path

from xr1_msgs_py import topics

# The robot's model, TF, odometry and camera info (sim_bridge/robot_state.py, or a real robot's
# robot_state_publisher and drivers): what RViz / Foxglove's 3D panel draw the robot from.
# robot_description and /tf_static are latched: recorded even when sent before recording began.
ROBOT_STATE_TOPICS = [topics.ROBOT_DESCRIPTION, topics.TF, topics.TF_STATIC, topics.ODOM,
                      *topics.CAMERA_INFOS.values()]
# The xr1 topics (INTERFACES.md): inputs, chunks, commands, health, and the robot state above.
DEFAULT_TOPICS = [
    topics.CAMERA_EGO, topics.CAMERA_LEFT_WRIST, topics.CAMERA_RIGHT_WRIST, topics.JOINT_STATES,
    topics.INSTRUCTION, topics.ESTOP, topics.ACTION_CHUNK, topics.JOINT_TRAJECTORY,
    topics.CMD_VEL, topics.STATUS, topics.DIAGNOSTICS, *ROBOT_STATE_TOPICS,
    # What the node planned and what the arms did (plan_publisher.py), for RViz / Foxglove.
    *topics.PLAN_PATHS.values(), topics.PLAN_MARKERS, *topics.EXECUTED_PATHS.values(),
]


def _msg_class(type_name: str):
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def _qos_dict(profile) -> dict:
    from xr1_msgs_py.bag.writer import qos_profile

    reliability = profile.reliability.name.lower()
    durability = profile.durability.name.lower()
    return qos_profile(reliability=reliability, durability=durability,
                       history=profile.history.name.lower(), depth=int(profile.depth))


def run(topics: list[str], out: Path, duration_s: float, use_sim_time: bool,
        all_topics: bool, queue_size: int, flush_interval_s: float, compression: str,
        ros_args: list[str] | None = None) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    from xr1_msgs_py.bag.writer import RecordingError

    from .recorder import EpisodeRecorder

    try:
        recorder = EpisodeRecorder(out, queue_size=queue_size, flush_interval_s=flush_interval_s,
                                   compression=compression)
    except RecordingError as exc:
        print(f"record: {exc}", file=sys.stderr)
        return 2
    rclpy.init(args=["xr1_recorder", *(ros_args or [])])
    node = rclpy.create_node("xr1_recorder", parameter_overrides=[
        Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)])
    log = node.get_logger()
    subscribed: dict[str, object] = {}
    # Relative names resolve like any node's (namespace, remaps): `camera/ego/image_raw` is
    # `/camera/ego/image_raw` here, `/robot1/camera/ego/image_raw` under `-r __ns:=/robot1`.
    wanted = {node.resolve_topic_name(t) for t in topics}

    def subscribe_new() -> None:
        for name, types in node.get_topic_names_and_types():
            if name in subscribed or (not all_topics and name not in wanted):
                continue
            if all_topics and name in ("/rosout", "/parameter_events"):
                continue
            if len(types) != 1:
                log.warn(f"{name} has {len(types)} types {types}; not recorded")
                subscribed[name] = None
                continue
            type_name = types[0]
            try:
                cls = _msg_class(type_name)
            except (ImportError, AttributeError) as exc:
                log.error(f"cannot record {name}: type {type_name} not importable ({exc})")
                subscribed[name] = None
                continue
            infos = node.get_publishers_info_by_topic(name)
            offered = [i.qos_profile for i in infos]
            reliable = offered and all(
                q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
            latched = offered and all(
                q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
            qos = QoSProfile(
                depth=100,
                reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
            recorder.add_topic(name, type_name, [_qos_dict(q) for q in offered] or None)

            def callback(data, info, topic=name, tname=type_name) -> None:
                now = node.get_clock().now().nanoseconds
                recorder.write_serialized(topic, tname, data, now,
                                          info.get("source_timestamp") if info else None)

            subscribed[name] = node.create_subscription(cls, name, callback, qos, raw=True)
            log.info(f"recording {name} [{type_name}]")

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    deadline = time.monotonic() + duration_s if duration_s > 0 else float("inf")
    next_scan = 0.0
    try:
        while not stop.is_set() and time.monotonic() < deadline:
            if time.monotonic() >= next_scan:
                subscribe_new()
                next_scan = time.monotonic() + 0.5
            rclpy.spin_once(node, timeout_sec=0.05)
            if recorder.error is not None:
                log.error(f"recording failed: {recorder.error}")
                break
    except ExternalShutdownException:
        pass
    finally:
        stats = recorder.close()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"record: {out}: {stats.flushed} messages written, "
          f"{stats.dropped_queue_full} dropped (queue full), "
          f"{stats.dropped_after_error} dropped after error {stats.error!r}")
    return 1 if stats.error else 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("record", help="record topics into a rosbag2 MCAP directory")
    p.add_argument("--topics", nargs="+", default=DEFAULT_TOPICS,
                   help="topics to record (default: the xr1 topics)")
    p.add_argument("-a", "--all", action="store_true", help="record every topic in the graph")
    p.add_argument("-o", "--out", type=Path, required=True, help="bag directory to create")
    p.add_argument("--duration", type=float, default=0.0, help="stop after this many s (0: on ^C)")
    p.add_argument("--use-sim-time", action="store_true", help="log times from /clock")
    p.add_argument("--queue-size", type=int, default=1024)
    p.add_argument("--flush-interval", type=float, default=1.0,
                   help="write the open chunk at least this often, s (bounds crash loss)")
    p.add_argument("--compression", choices=["zstd", "lz4", "none"], default="zstd")
    p.set_defaults(func=lambda a: run(a.topics, a.out, a.duration, a.use_sim_time, a.all,
                                      a.queue_size, a.flush_interval, a.compression,
                                      a.ros_args))
