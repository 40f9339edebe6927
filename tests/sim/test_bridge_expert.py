"""The bridge's scripted expert over ROS: ActionChunks on /xr1/action_chunk."""

from __future__ import annotations

import numpy as np
import yaml
from sim_rosprobe import REPO, Probe, start_bridge, stop_bridge
from xr1_msgs.msg import ActionChunk

from xr1_msgs_py import CHUNK_QOS, msg_to_chunk

ORDER = yaml.safe_load((REPO / "config/robots/xr1_bimanual/robot.yaml").read_text())["joint_order"]


def test_expert_publishes_chunks_relative_to_the_current_state():
    proc = start_bridge("--speed", "2", "--no-cameras", "--expert", "--seed", "3")
    probe = Probe()
    chunks: list[ActionChunk] = []
    probe.node.create_subscription(ActionChunk, "/xr1/action_chunk",
                                   lambda m: probe._add(chunks, m), CHUNK_QOS)
    try:
        probe.wait_for(lambda: len(chunks) >= 6, 90, "six expert chunks")
        with probe.lock:
            got = [msg_to_chunk(m) for m in chunks]
    finally:
        probe.close()
        out = stop_bridge(proc)
    assert "Traceback" not in out, out
    for c in got:
        assert c.actions.shape == (30, 19)
        assert c.source == "scripted_expert" and c.layout_version == "1"
        assert abs(c.step_dt - 1 / 30) < 1e-9
        assert list(c.reference.names) == ORDER
        assert c.stamp == c.reference.stamp
    ids = [c.chunk_id for c in got]
    assert ids == sorted(ids) and len(set(ids)) == len(ids)
    gaps = np.diff([c.stamp for c in got])
    np.testing.assert_allclose(gaps, 10 / 30, atol=0.02)  # expert_replan_steps * chunk dt
    # the robot is not executing them here, so later chunks ask for more motion: the plan runs
    pos = np.linalg.norm(got[-1].actions[:, 0:3], axis=1).max() + np.linalg.norm(
        got[-1].actions[:, 7:10], axis=1).max()
    assert pos > 0.01
