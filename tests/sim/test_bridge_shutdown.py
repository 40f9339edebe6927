"""Ctrl-C shuts rclpy down before the bridge stops its threads: a camera frame published in
that gap must end the run quietly, while a publish that fails on a live context still raises."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy

from sim_bridge.config import SimConfig
from sim_bridge.node import SimBridgeNode


@pytest.fixture
def bridge():
    context = rclpy.Context()
    rclpy.init(context=context)
    # the cameras on, so their publishers exist; the node's own threads stopped, so only the
    # test publishes
    node = SimBridgeNode(SimConfig(cameras_enabled=True, speed=1.0), context=context)
    node.shutdown()
    try:
        yield node, context
    finally:
        node.destroy_node()
        context.try_shutdown()


def frames(node: SimBridgeNode):
    snap = node.sim.snapshot()
    images = {k: np.zeros((8, 8, 3), np.uint8) for k in node.pub_images}
    return snap, images


def test_a_frame_published_after_rclpy_shut_down_is_dropped_quietly(bridge):
    import time

    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    node, context = bridge
    snap, images = frames(node)
    key = next(iter(node.pub_images))
    got: list = []
    node.create_subscription(Image, node.pub_images[key].topic_name, got.append, qos_profile_sensor_data)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + 10.0
    while not got and time.monotonic() < deadline:  # live: the frames reach a subscriber
        node._publish_images(snap, images)
        executor.spin_once(timeout_sec=0.05)
    assert got and got[-1].height == 8 and got[-1].encoding == "rgb8"
    executor.shutdown()
    context.shutdown()
    with pytest.raises(Exception):  # noqa: B017,PT011 - the gap is real: a bare publish fails
        node.pub_images[key].publish(got[-1])
    node._publish_images(snap, images)  # the Ctrl-C gap: dropped, no error


def test_a_publish_failure_on_a_live_context_still_raises(bridge):
    node, _ = bridge
    snap, images = frames(node)
    for pub in node.pub_images.values():
        node.destroy_publisher(pub)
    with pytest.raises(Exception):  # noqa: B017,PT011 - rclpy's InvalidHandle / RCLError
        node._publish_images(snap, images)
