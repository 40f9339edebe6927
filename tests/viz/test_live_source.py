"""The live viewer's namespace, when none is given: the first message decides, not the first
topic the graph lists. A robot that lists its topics and sends nothing (as a node that just
ended does, until its lease expires) must not claim the viewer."""

from __future__ import annotations

import time

import rclpy
from std_msgs.msg import String

from xr1_policy_node.viz.sources import LiveSource, NamespaceFilter


def test_the_filter_locks_onto_the_first_message_not_the_first_topic():
    names = NamespaceFilter(None)
    assert names.split("/robot1/xr1/status") == ("/robot1", "xr1/status")
    assert names.split("/xr1/status") == ("/", "xr1/status")
    assert names.accept("") and names.namespace is None  # /tf decides nothing
    assert names.accept("/") and names.namespace == "/"
    assert not names.accept("/robot1")
    assert names.split("/robot1/xr1/status") is None and names.split("/tf") == ("", "/tf")
    assert NamespaceFilter("robot1/").relative("/robot1/instruction") == "instruction"


def test_a_silent_robot_listed_first_does_not_claim_the_live_viewer():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    silent = rclpy.create_node("silent", namespace="/robot9", context=ctx)
    talker = rclpy.create_node("talker", context=ctx)
    silent.create_publisher(String, "instruction", 10)  # listed, never sends
    pub = talker.create_publisher(String, "instruction", 10)
    logged: list[tuple[str, str]] = []
    first: list[str] = []
    live = LiveSource(lambda rel, msg, t: logged.append((rel, msg.data)) or True,
                      discover_s=0.2, on_first=first.append)
    try:
        deadline = time.monotonic() + 30
        while "/robot9/instruction" not in live.subscribed:  # both robots listed first
            assert time.monotonic() < deadline, live.subscribed
            live.executor.spin_once(timeout_sec=0.1)
        assert live.namespace is None and "/instruction" in live.subscribed
        while not logged:
            assert time.monotonic() < deadline, live.subscribed
            pub.publish(String(data="pick up the cube"))
            live.executor.spin_once(timeout_sec=0.1)
        assert live.namespace == "/" and logged[0] == ("instruction", "pick up the cube")
        end = time.monotonic() + 1.0
        while time.monotonic() < end:  # the next discovery drops the other robot's topics
            live.executor.spin_once(timeout_sec=0.1)
        assert "/robot9/instruction" not in live.subscribed and "/instruction" in live.subscribed
        # each heard topic is announced once, however many of its messages arrived
        assert first == ["instruction"] and live.heard == {"instruction"}, (first, len(logged))
    finally:
        live.close()
        silent.destroy_node()
        talker.destroy_node()
        ctx.try_shutdown()
