"""Fixtures of the msgs tests: subprocesses cleaned up after each test, one rclpy node."""

from __future__ import annotations

import pytest
from msgs_helpers import Proc


@pytest.fixture
def spawn():
    procs: list[Proc] = []

    def start(args: list[str], stdin: bool = False) -> Proc:
        proc = Proc(args, stdin)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.p.poll() is None:
            proc.p.kill()
        proc.p.wait(timeout=15)


@pytest.fixture(scope="session")
def ros_node():
    """One rclpy node in the test process (its context lives for the session)."""
    import rclpy

    rclpy.init()
    node = rclpy.create_node("msgs_test_driver")
    yield node
    node.destroy_node()
    rclpy.try_shutdown()
