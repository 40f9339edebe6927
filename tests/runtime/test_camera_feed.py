"""The inference worker's own camera subscriptions (runtime/camera_feed.py), over real rclpy.

A publisher in this process sends sensor_msgs/Image on resolved topic names; the process
worker (a real spawned child with a scripted policy) receives them, tells this side only each
frame's seq, stamp and receive time, and answers requests that name frames by seq. Nothing of
the image crosses the pipe.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from xr1_policy_node.harness import SpinningNode
from xr1_policy_node.kinematics import RobotDescription
from xr1_policy_node.kinematics.names import ROBOT_YAML
from xr1_policy_node.runtime.camera_feed import FRAMES_KEPT, FrameError, FrameInfo, FrameStore
from xr1_policy_node.runtime.jobs import InferRequest, PolicySpec
from xr1_policy_node.runtime.observation import CAMERA_KEYS
from xr1_policy_node.runtime.worker import READY, ProcessWorker

DESC = RobotDescription.load(ROBOT_YAML)
SHAPE = (32, 32)


def test_the_store_keeps_the_last_frames_by_seq_and_refuses_a_wrong_shape():
    store = FrameStore(("ego",), (*SHAPE, 3))
    seqs = [store.put("ego", np.full((*SHAPE, 3), i, np.uint8)) for i in range(FRAMES_KEPT + 3)]
    assert seqs == sorted(set(seqs))
    assert store.get("ego", seqs[0]) is None  # evicted
    assert int(store.get("ego", seqs[-1])[0, 0, 0]) == FRAMES_KEPT + 2
    assert store.images({"ego": seqs[-2]})["ego"][0, 0, 0] == FRAMES_KEPT + 1
    assert store.images({"ego": seqs[0]}) is None
    with pytest.raises(ValueError, match="expected uint8"):
        store.put("ego", np.zeros((16, 16, 3), np.uint8))
    # a second store (a restarted worker) never reuses the first one's numbers
    assert FrameStore(("ego",), (*SHAPE, 3)).put("ego", np.zeros((*SHAPE, 3), np.uint8)) > seqs[-1]


class _Publisher(SpinningNode):
    def __init__(self, ns: str) -> None:
        from sensor_msgs.msg import Image

        from xr1_msgs_py import qos, topics

        super().__init__("camera_feed_test_pub", namespace=ns)  # publishes only: never started
        self.pubs = {k: self.node.create_publisher(Image, t, qos.SENSOR_QOS)
                     for k, t in topics.CAMERAS.items()}
        self.topics = {k: self.node.resolve_topic_name(t) for k, t in topics.CAMERAS.items()}

    def send(self, key: str, value: int, shape=SHAPE, stamp: float = 12.5) -> None:
        from xr1_msgs_py.image import numpy_to_image

        msg = numpy_to_image(np.full((*shape, 3), value, np.uint8), "rgb8", stamp=stamp,
                             frame_id=key)
        self.pubs[key].publish(msg)

def _wait(pred, timeout: float = 30.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if (v := pred()) is not None:
            return v
        time.sleep(0.02)
    raise AssertionError("timed out")


@pytest.fixture
def feed_rig():
    pub = _Publisher("/feedtest")
    spec = PolicySpec(robot_description=str(ROBOT_YAML), scripted="wave")
    worker = ProcessWorker(spec, CAMERA_KEYS, SHAPE, camera_topics=pub.topics,
                           camera_node=("feed_test_worker_cameras", "/feedtest"))
    events: list = []

    def poll_events():
        res = worker.poll()
        events.extend(worker.take_camera_events())
        return res

    _wait(lambda: True if (poll_events() or worker.state == READY) and worker.state == READY
          else None, 120)
    yield pub, worker, events, poll_events
    worker.close()
    pub.close()


def _frames_of_every_camera(pub, events, poll_events, value: int) -> dict[str, FrameInfo]:
    """Publish until the worker reports a frame of each camera (discovery takes a moment)."""
    got: dict[str, FrameInfo] = {}

    def step():
        for key in CAMERA_KEYS:
            if key not in got:
                pub.send(key, value)
        poll_events()
        for ev in events:
            if isinstance(ev, FrameInfo):
                got[ev.key] = ev
        events.clear()
        return got if len(got) == len(CAMERA_KEYS) else None

    return _wait(step)


def test_the_worker_hears_the_cameras_and_serves_a_request_naming_its_frames(feed_rig):
    pub, worker, events, poll_events = feed_rig
    before = time.monotonic()
    frames = _frames_of_every_camera(pub, events, poll_events, 7)
    for key, f in frames.items():
        assert f.stamp == pytest.approx(12.5)  # the header's stamp, not a receive time
        assert before - 1.0 <= f.received_mono <= time.monotonic(), key
    q = DESC.home.copy()
    req = InferRequest(1, 1, 12.5, q, {}, "pick up the red cube", q,
                       frames={k: f.seq for k, f in frames.items()})
    assert worker.submit(req)
    res = _wait(poll_events)
    assert res.error == "" and res.request_id == 1
    assert res.positions is not None and np.all(np.isfinite(res.positions))


def test_a_request_naming_a_frame_the_worker_no_longer_has_is_answered_frame_lost(feed_rig):
    pub, worker, events, poll_events = feed_rig
    frames = _frames_of_every_camera(pub, events, poll_events, 3)
    q = DESC.home.copy()
    bad = {**{k: f.seq for k, f in frames.items()}, "ego": 1}  # seq 1 was never a frame
    assert worker.submit(InferRequest(2, 1, 0.0, q, {}, "x", q, frames=bad))
    res = _wait(poll_events)
    assert res.error == "frame_lost" and res.positions is None
    assert worker.can_submit()  # the worker is free again at once: the request can be redone


def test_a_wrong_sized_image_is_reported_as_that_cameras_bad_image(feed_rig):
    pub, worker, events, poll_events = feed_rig

    def step():
        pub.send("left_wrist", 1, shape=(16, 16))
        poll_events()
        errs = [e for e in events if isinstance(e, FrameError)]
        return errs or None

    errs = _wait(step)
    assert errs[0].key == "left_wrist" and errs[0].code == "bad_image:left_wrist"
    assert "expected uint8" in errs[0].detail
    assert not any(isinstance(e, FrameInfo) and e.key == "left_wrist" for e in events)
