"""ObservationBuffer: freshness per source, camera-to-state sync, bad inputs rejected."""

import numpy as np
import pytest

from xr1_policy_node.runtime.observation import CAMERA_KEYS, FreshnessLimits, ObservationBuffer

LIMITS = FreshnessLimits(camera_staleness_s=0.3, joint_state_staleness_s=0.1,
                         camera_state_tolerance_s=0.05)


def _img(v=0):
    return np.full((8, 8, 3), v, dtype=np.uint8)


def _full(buf, t):
    for k in CAMERA_KEYS:
        buf.put_image(k, _img(), stamp=t, received=t)
    buf.put_joint_state(np.zeros(4), stamp=t, received=t)


def test_snapshot_only_when_all_sources_fresh():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    assert buf.snapshot(0.0) is None
    buf.put_joint_state(np.zeros(4), 0.0, 0.0)
    buf.put_image("ego", _img(), 0.0, 0.0)
    assert buf.snapshot(0.01) is None
    assert "stale:left_wrist" in buf.faults(0.01)
    _full(buf, 0.0)
    snap = buf.snapshot(0.05)
    assert snap is not None and set(snap.images) == set(CAMERA_KEYS)
    assert snap.stamp == 0.0 and buf.faults(0.05) == []


def test_each_source_goes_stale_on_its_own_limit():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    _full(buf, 0.0)
    assert buf.faults(0.11) == ["stale:joint_states"]  # 0.1 s limit
    buf.put_joint_state(np.zeros(4), 0.25, 0.25)
    for k in ("left_wrist", "right_wrist"):
        buf.put_image(k, _img(), 0.2, 0.2)
    assert buf.faults(0.31) == ["stale:ego"]  # ego last seen at 0.0, limit 0.3
    assert buf.snapshot(0.31) is None


def test_camera_state_out_of_sync_blocks_observation():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    _full(buf, 1.0)
    buf.put_image("ego", _img(), stamp=0.9, received=1.0)  # 100 ms older than the state
    assert buf.snapshot(1.0) is None
    assert buf.faults(1.0) == ["camera_state_out_of_sync"]


@pytest.mark.parametrize("bad", [np.zeros((8, 9, 3), np.uint8), np.zeros((8, 8, 3), np.float32),
                                 np.zeros((8, 8), np.uint8)])
def test_bad_images_are_rejected_and_reported(bad):
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    _full(buf, 0.0)
    with pytest.raises(ValueError, match="camera ego"):
        buf.put_image("ego", bad, 0.01, 0.01)
    assert "bad_image:ego" in buf.faults(0.02)
    buf.put_image("ego", _img(), 0.02, 0.02)  # recovers with the next good frame
    assert buf.faults(0.02) == []


def test_bad_joint_state_rejected():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    with pytest.raises(ValueError, match="4 finite"):
        buf.put_joint_state(np.array([0, 0, np.nan, 0.0]), 0, 0)
    with pytest.raises(ValueError):
        buf.put_joint_state(np.zeros(3), 0, 0)
    assert buf.latest_q() is None


def test_clock_going_back_is_not_fresh():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    _full(buf, 10.0)
    assert buf.snapshot(2.0) is None  # received "in the future": not trusted


def test_state_matched_to_image_time_from_history():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    for i in range(20):  # states at 100 Hz, t = 0.00 .. 0.19
        buf.put_joint_state(np.full(4, float(i)), stamp=i * 0.01, received=i * 0.01)
    for k in CAMERA_KEYS:  # images rendered at 0.10, arriving late
        buf.put_image(k, _img(), stamp=0.10, received=0.19)
    snap = buf.snapshot(0.19)
    assert snap is not None and snap.stamp == 0.10 and np.all(snap.q == 10.0)


def test_history_cleared_when_stamps_go_back():
    buf = ObservationBuffer(4, (8, 8), LIMITS)
    _full(buf, 50.0)
    buf.put_joint_state(np.ones(4), stamp=0.5, received=50.1)  # a restarted simulator
    for k in CAMERA_KEYS:
        buf.put_image(k, _img(), stamp=50.0, received=50.1)
    assert buf.snapshot(50.1) is None  # the only state left is far from the images
