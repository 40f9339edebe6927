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
    node, context = bridge
    snap, images = frames(node)
    node._publish_images(snap, images)  # live: publishes
    context.shutdown()
    node._publish_images(snap, images)  # the Ctrl-C gap: no error


def test_a_publish_failure_on_a_live_context_still_raises(bridge):
    node, _ = bridge
    snap, images = frames(node)
    for pub in node.pub_images.values():
        node.destroy_publisher(pub)
    with pytest.raises(Exception):  # noqa: B017,PT011 - rclpy's InvalidHandle / RCLError
        node._publish_images(snap, images)
