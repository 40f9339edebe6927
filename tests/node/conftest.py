"""Fixtures of the node tests: a tiny random checkpoint, real processes, an rclpy probe."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from node_helpers import PY, ROOT, Probe, Proc  # noqa: E402


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> str:
    out = tmp_path_factory.mktemp("ckpt") / "tiny"
    subprocess.run([PY, "-m", "xr1_policy_node.model", "init", "--preset", "tiny", "--seed", "0",
                    "--out", str(out)], cwd=ROOT, check=True, timeout=300,
                   stdout=subprocess.DEVNULL)
    return str(out)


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
