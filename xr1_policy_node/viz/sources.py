"""Where the viewer's messages come from: a recorded bag (read with xr1_msgs_py.bag, so a
truncated one shows up to where it reads) or the live ROS graph (subscribe only, in any
namespace, best effort where the publisher may be either).

Both hand each message to `RerunLogger.log` under its name relative to the robot's namespace.
The namespace is the one given, else that of the first message of the stack that arrives
(not the first topic the graph lists: a node that just ended stays listed until its lease
expires, and would claim the viewer while sending nothing).
"""

from __future__ import annotations

import importlib
import threading
import time
from collections.abc import Callable

# Topics the viewer shows, relative to a robot's namespace; the globals start with "/".
CAMERA_TOPICS = tuple(f"camera/{k}/image_raw" for k in ("ego", "left_wrist", "right_wrist"))
RELATIVE = (*CAMERA_TOPICS, "robot_description", "joint_states",
            "joint_trajectory_controller/joint_trajectory", "cmd_vel", "xr1/action_chunk",
            "xr1/status", "instruction", "xr1/plan/left", "xr1/plan/right",
            "xr1/plan/markers", "xr1/executed/left", "xr1/executed/right")
GLOBAL = ("/tf", "/tf_static", "/diagnostics")


def split_name(topic: str) -> tuple[str, str] | None:
    """'/robot1/xr1/status' -> ('/robot1', 'xr1/status'); a global -> ('', '/tf'); None for a
    topic the viewer does not show."""
    if topic in GLOBAL:
        return "", topic
    for rel in RELATIVE:
        if topic == "/" + rel:
            return "/", rel
        if topic.endswith("/" + rel):
            return topic[: -len(rel) - 1], rel
    return None


class NamespaceFilter:
    """Keeps one robot's topics: `namespace` as given ("/robot1"), or the first one a message
    arrives in."""

    def __init__(self, namespace: str | None) -> None:
        self.namespace = None if namespace is None else "/" + namespace.strip("/")
        if self.namespace == "/":
            self.namespace = "/"

    def split(self, topic: str) -> tuple[str, str] | None:
        """(namespace, relative name) of a topic that may be this robot's; None for one the
        viewer does not show or another robot's."""
        split = split_name(topic)
        if split is None or split[0] not in ("", self.namespace or split[0]):
            return None
        return split

    def accept(self, ns: str) -> bool:
        """Whether a message in `ns` is this robot's; the first one decides, when none was
        given. The globals ("") are every robot's and decide nothing."""
        if ns == "":
            return True
        if self.namespace is None:
            self.namespace = ns
        return ns == self.namespace

    def relative(self, topic: str) -> str | None:
        """The relative name of a message on `topic` that is this robot's (it may decide)."""
        split = self.split(topic)
        return split[1] if split is not None and self.accept(split[0]) else None


def _msg_class(type_name: str):
    pkg, _, name = type_name.partition("/msg/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        return None


def read_bag(path: str, log: Callable[[str, object, float], bool],
             namespace: str | None = None) -> dict[str, int]:
    """Every message of the bag the viewer shows, in file order; returns topic -> count
    logged. Types not installed here are skipped."""
    from rclpy.serialization import deserialize_message

    from xr1_msgs_py.bag.reader import iter_messages

    names = NamespaceFilter(namespace)
    classes: dict[str, object] = {}
    counts: dict[str, int] = {}
    for topic, type_name, log_ns, data in iter_messages(path):
        rel = names.relative(topic)
        if rel is None:
            continue
        if type_name not in classes:
            classes[type_name] = _msg_class(type_name)
        cls = classes[type_name]
        if cls is None:
            continue
        if log(rel, deserialize_message(data, cls), log_ns * 1e-9):
            counts[topic] = counts.get(topic, 0) + 1
    return counts


class LiveSource:
    """An rclpy node of its own that subscribes to the viewer's topics as they appear in the
    graph (checked every `discover_s`), and logs each message from its callback. Subscribes
    only: it publishes nothing and changes nothing in the graph."""

    def __init__(self, log: Callable[[str, object, float], bool], namespace: str | None = None,
                 discover_s: float = 1.0,
                 on_first: Callable[[str], None] | None = None) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._log = log
        self._names = NamespaceFilter(namespace)
        # on_first(topic): the first accepted message of each (relative) topic, so a user sees
        # what the viewer is hearing while it runs
        self._on_first = on_first
        self.heard: set[str] = set()
        from rclpy.signals import SignalHandlerOptions

        self.ctx = rclpy.Context()
        # Ctrl-C / SIGTERM are the viewer's (KeyboardInterrupt), not rclpy's: its handler
        # would stop only its default context and leave this loop spinning.
        rclpy.init(context=self.ctx, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("xr1_viz", context=self.ctx,
                                      start_parameter_services=False)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.subscribed: dict[str, object] = {}  # topic -> its subscription
        self._lock = threading.Lock()
        self.node.create_timer(discover_s, self.discover)

    @property
    def namespace(self) -> str | None:
        return self._names.namespace

    def discover(self) -> None:
        """Subscribe to the shown topics that appeared; while no message has decided the
        namespace, to every robot's, and once one has, drop the others'."""
        from xr1_msgs_py import qos

        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.subscribed or not types:
                continue
            split = self._names.split(topic)
            if split is None:
                continue
            ns, rel = split
            cls = _msg_class(types[0])
            if cls is None:
                continue
            if rel in ("robot_description", "/tf_static") and self._latched(topic):
                profile = qos.LATCHED_QOS  # transient local: the latched message arrives late too
            else:  # best effort (volatile) matches any publisher
                profile = qos.SENSOR_QOS if rel in CAMERA_TOPICS else _best_effort(
                    qos.QOS_BY_TOPIC.get(rel, qos.STATUS_QOS))
            self.subscribed[topic] = self.node.create_subscription(
                cls, topic, lambda m, n=ns, r=rel: self._on(n, r, m), profile)
        if self.namespace is not None:
            for topic in [t for t in self.subscribed if self._names.split(t) is None]:
                self.node.destroy_subscription(self.subscribed.pop(topic))

    def _latched(self, topic: str) -> bool:
        """Every publisher offers transient local (a volatile one, as `bag play` is, would not
        match a transient-local subscription; then the subscription is volatile)."""
        from rclpy.qos import DurabilityPolicy

        pubs = self.node.get_publishers_info_by_topic(topic)
        return bool(pubs) and all(p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                                  for p in pubs)

    def _on(self, ns: str, rel: str, msg) -> None:
        now = self.node.get_clock().now().nanoseconds * 1e-9
        with self._lock:
            if self._names.accept(ns):
                self._log(rel, msg, now)
                if rel not in self.heard:
                    self.heard.add(rel)
                    if self._on_first is not None:
                        self._on_first(rel)

    def spin(self, duration_s: float | None = None) -> None:
        end = None if duration_s is None else time.monotonic() + duration_s
        self.discover()
        while self.ctx.ok() and (end is None or time.monotonic() < end):
            self.executor.spin_once(timeout_sec=0.1)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _best_effort(profile):
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    return QoSProfile(history=profile.history, depth=max(profile.depth, 10),
                      reliability=ReliabilityPolicy.BEST_EFFORT, durability=profile.durability)
