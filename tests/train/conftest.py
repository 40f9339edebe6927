"""Fixtures of the fine-tuning tests: one short demonstration recorded through real topics."""

from __future__ import annotations

from pathlib import Path

import pytest

from sim_bridge.config import load_config

ROOT = Path(__file__).resolve().parents[2]
SIM_SMALL = ROOT / "checkpoints/sim_small.yaml"
FRAMES = 12  # camera frames (15 Hz) of the test recording: 12 chunks, 0.8 s of sim time


@pytest.fixture(scope="session")
def tiny_demo(tmp_path_factory):
    """(bag path, what the expert published: [(stamp, actions, reference_q)], episode spec)."""
    from xr1_policy_node.sim_loop.record import DemoOptions, DemoRecorder

    out = tmp_path_factory.mktemp("demos") / "demo_000005"
    rec = DemoRecorder(load_config(SIM_SMALL), DemoOptions(max_frames=FRAMES))
    try:
        result = rec.record(5, out)
        published = list(rec.published)
        spec = rec.sim.spec
    finally:
        rec.close()
    assert result.dropped == 0, f"{result.dropped} messages did not reach the recorder"
    return out, published, spec


@pytest.fixture(scope="session")
def tiny_teleop_demo(tmp_path_factory):
    """The same episode as tiny_demo recorded with only the bridge's topics (no chunk topic),
    as a teleoperator's bag: its path."""
    from xr1_policy_node.sim_loop.record import DemoOptions, DemoRecorder

    out = tmp_path_factory.mktemp("teleop") / "teleop_000005"
    rec = DemoRecorder(load_config(SIM_SMALL), DemoOptions(max_frames=FRAMES, record_chunks=False))
    try:
        result = rec.record(5, out)
    finally:
        rec.close()
    assert result.dropped == 0, f"{result.dropped} messages did not reach the recorder"
    return out
