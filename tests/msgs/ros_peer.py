"""A second ROS process for the msgs tests (plain rclpy, none of the CLI code).

    python ros_peer.py sub '[{"topic": "/a", "type": "std_msgs/msg/String", "reliability": "reliable"}]'
        prints READY, then one JSON line {"topic", "msg"} per message; exits when stdin closes.
    python ros_peer.py pub '{"topic": "/a", "type": "std_msgs/msg/String", "values": {"data": "x"},
                             "rate": 20, "duration": 8}'
        publishes at `rate` Hz on absolute deadlines, then prints {"sent": n, "rate": measured}.
"""

import json
import sys
import threading
import time

import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy

from xr1_msgs_py.msgtools import get_message_class, message_to_dict, set_message_fields


def _qos(reliability: str) -> QoSProfile:
    return QoSProfile(depth=10, reliability=ReliabilityPolicy.get_from_short_key(reliability))


def sub(spec: list[dict]) -> None:
    node = rclpy.create_node("msgs_test_sub")
    lock = threading.Lock()

    def make_cb(topic: str):
        def cb(msg) -> None:
            line = json.dumps({"topic": topic, "msg": message_to_dict(msg, truncate_length=None)})
            with lock:
                sys.stdout.write(line + "\n")
                sys.stdout.flush()
        return cb

    for s in spec:
        node.create_subscription(get_message_class(s["type"]), s["topic"], make_cb(s["topic"]),
                                 _qos(s["reliability"]))
    stop = threading.Event()
    threading.Thread(target=lambda: (sys.stdin.read(), stop.set()), daemon=True).start()
    print("READY", flush=True)
    deadline = time.monotonic() + 300
    while not stop.is_set() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)


def pub(spec: dict) -> None:
    node = rclpy.create_node("msgs_test_pub")
    cls = get_message_class(spec["type"])
    msg = set_message_fields(cls(check_fields=True), spec.get("values", {}))
    publisher = node.create_publisher(cls, spec["topic"], _qos(spec.get("reliability", "reliable")))
    period = 1.0 / spec["rate"]
    start = time.monotonic()
    n = 0
    while time.monotonic() - start < spec["duration"]:
        delay = start + n * period - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        publisher.publish(msg)
        n += 1
    elapsed = time.monotonic() - start
    print(json.dumps({"sent": n, "rate": (n - 1) / elapsed if n > 1 else 0.0}), flush=True)


if __name__ == "__main__":
    rclpy.init()
    try:
        {"sub": sub, "pub": pub}[sys.argv[1]](json.loads(sys.argv[2]))
    finally:
        rclpy.try_shutdown()
