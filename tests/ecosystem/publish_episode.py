"""Publisher process for the recording tests: publishes the episode of episode_data over ROS.

Usage: publish_episode.py STEPS RATE_HZ. Waits (bounded) until every topic has a subscriber,
publishes steps 0..STEPS-1 (all topics reliable, so nothing may be lost), then prints one JSON
line: {"published": {topic: count}, "times": [wall time of each step]}.
"""

import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import episode_data as ep  # noqa: E402
import rclpy  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402


def main() -> int:
    steps, rate = int(sys.argv[1]), float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("episode_publisher")
    qos = QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE)
    pubs = {t: node.create_publisher(ep.build(0, t).__class__, t, qos) for t in ep.TOPICS}
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() == 0 for p in pubs.values()):
        if time.monotonic() > deadline:
            missing = [t for t, p in pubs.items() if p.get_subscription_count() == 0]
            print(f"no subscriber on {missing} after 60 s", file=sys.stderr)
            return 3
        rclpy.spin_once(node, timeout_sec=0.1)
    time.sleep(0.5)  # let the subscriptions finish matching (reliable handshake)
    counts = dict.fromkeys(ep.TOPICS, 0)
    times = []
    t0 = time.monotonic()
    for step in range(steps):
        for topic in ep.topics_at(step):
            pubs[topic].publish(ep.build(step, topic))
            counts[topic] += 1
        times.append(time.time())
        rclpy.spin_once(node, timeout_sec=0)
        time.sleep(max(0.0, t0 + (step + 1) / rate - time.monotonic()))
    time.sleep(1.0)  # give reliable retransmissions time before the writers go away
    print(json.dumps({"published": counts, "times": times}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
