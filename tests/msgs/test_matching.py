"""wait_for_subscribers: real rclpy endpoints, matched or not within the timeout."""

from __future__ import annotations

import time

from std_msgs.msg import String

from xr1_msgs_py.matching import wait_for_subscribers


def test_it_returns_the_topics_nothing_subscribes_to_after_the_timeout(ros_node):
    lonely = ros_node.create_publisher(String, "/matching_test/lonely", 10)
    t0 = time.monotonic()
    assert wait_for_subscribers([lonely], 0.3) == ["/matching_test/lonely"]
    assert time.monotonic() - t0 >= 0.3
    ros_node.destroy_publisher(lonely)


def test_it_returns_nothing_once_every_publisher_is_matched(ros_node):
    pubs = [ros_node.create_publisher(String, f"/matching_test/t{i}", 10) for i in range(2)]
    subs = [ros_node.create_subscription(String, f"/matching_test/t{i}", lambda _m: None, 10)
            for i in range(2)]
    assert wait_for_subscribers(pubs, 10.0) == []
    # two subscriptions wanted on one topic that has one: short, and ok() ends the wait early
    t0 = time.monotonic()
    assert wait_for_subscribers(pubs[:1], 10.0, minimum=2, ok=lambda: time.monotonic() - t0 < 0.2) \
        == ["/matching_test/t0"]
    assert time.monotonic() - t0 < 5.0
    for s in subs:
        ros_node.destroy_subscription(s)
    for p in pubs:
        ros_node.destroy_publisher(p)
