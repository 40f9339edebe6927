"""Fixtures of the node tests: a tiny random checkpoint, real processes, an rclpy probe."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from node_helpers import Probe, Proc  # noqa: E402


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> str:
    from xr1_policy_node.sim_loop.demo import make_tiny_checkpoint

    return make_tiny_checkpoint(str(tmp_path_factory.mktemp("ckpt") / "tiny"))


@pytest.fixture
def procs(tmp_path):
    """start(name, args) -> Proc; every process is stopped (SIGINT, then kill) afterwards."""
    started: list[Proc] = []

    def start(name: str, args: list[str]) -> Proc:
        p = Proc(name, args, tmp_path)
        started.append(p)
        return p

    yield start
    for p in reversed(started):
        p.stop()


@pytest.fixture
def probe():
    p = Probe()
    yield p
    p.close()
