"""Labels derived from recorded motion (data/labels.py) and any bag through a topic map
(data/mapped_reader.py): no /xr1/action_chunk needed; bad recordings skipped with reasons."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import FRAMES
from test_train_dataset import _rewrite

from xr1_policy_node.data.labels import LabelRules, chunk_from_motion, interpolate
from xr1_policy_node.data.mapped_reader import read_mapped_episode
from xr1_policy_node.data.reader import (
    DEFAULT_ROBOT,
    BadRecording,
    DatasetError,
    ReaderOptions,
    read_demos,
    read_episode,
)
from xr1_policy_node.data.topic_map import TopicMap, TopicMapError
from xr1_policy_node.kinematics.codec import ActionCodec
from xr1_policy_node.kinematics.description import RobotDescription

ROOT = Path(__file__).resolve().parents[2]
SIM_MAP = ROOT / "config/topic_maps/xr1_sim.yaml"
DESC = RobotDescription.load(DEFAULT_ROBOT)
CODEC = ActionCodec(DESC)
# The demo recorder publishes what the bridge does, odometry included: the sim's own map.
MAP = TopicMap.load(SIM_MAP)


def test_resampling_is_linear_between_stamps_and_holds_after_the_last():
    t = np.arange(0, 1.0001, 0.01)  # 100 Hz
    ramp = np.stack([2 * t, -t], axis=1)
    at = np.arange(0, 1.2, 1 / 30)  # 30 Hz, past the end
    got = interpolate(t, ramp, at)
    inside = at <= 1.0
    np.testing.assert_allclose(got[inside], np.stack([2 * at, -at], 1)[inside], atol=1e-12)
    np.testing.assert_allclose(got[~inside], np.tile(ramp[-1], (int((~inside).sum()), 1)))
    with pytest.raises(ValueError, match="before the first stamp"):
        interpolate(t, ramp, np.array([-0.1]))
    with pytest.raises(ValueError, match="strictly increasing"):
        interpolate(np.array([0.0, 0.0]), ramp[:2], np.array([0.0]))


def test_a_chunk_from_motion_decodes_back_to_the_recorded_future():
    rng = np.random.default_rng(0)
    t = np.arange(0, 2.0, 0.01)
    q0 = DESC.home
    wobble = 0.05 * np.sin(t[:, None] * rng.uniform(0.5, 2.0, len(DESC.joint_order)))
    q = q0 + wobble
    twist = np.stack([0.1 + 0 * t, 0.05 * t, -0.2 + 0 * t], 1)
    actions, ref = chunk_from_motion(CODEC, t, q, 0.3, 30, 1 / 30, t, twist)
    assert actions.shape == (30, CODEC.layout.dim)
    np.testing.assert_allclose(ref, interpolate(t, q, np.array([0.3]))[0])
    future = interpolate(t, q, 0.3 + np.arange(1, 31) / 30)
    dec = CODEC.decode(actions, ref)
    for arm in DESC.arms:
        want = np.stack([CODEC.model.ee_poses(f)[arm] for f in future])
        np.testing.assert_allclose(dec.ee[arm], want, atol=1e-6)
    # the base twist over step i: the recording's at the step's middle
    mid = 0.3 + (np.arange(30) + 0.5) / 30
    np.testing.assert_allclose(dec.base_twist, np.stack([0.1 + 0 * mid, 0.05 * mid, -0.2 + 0 * mid], 1),
                               atol=1e-6)


def test_label_rules_turn_a_stalled_grip_into_its_close_and_odometry_jitter_into_standstill():
    t = np.arange(0, 2.0, 0.01)
    q = np.tile(DESC.home, (len(t), 1))
    grip = DESC.index(DESC.arms["right"].gripper)
    q[:, grip] = np.clip(0.08 - 0.1 * t, 0.044, None)  # closes onto a 44 mm cube and stalls there
    twist = np.stack([0.3 * (t > 0.6), 0.004 * np.sin(40 * t), 0.03 * np.cos(40 * t)], 1)  # jitter, then a drive
    future = interpolate(t, q, 0.05 + np.arange(1, 31) / 30)[:, grip]
    plain = CODEC.decode(*chunk_from_motion(CODEC, t, q, 0.05, 30, 1 / 30, t, twist))
    np.testing.assert_allclose(plain.gripper["right"], future, atol=1e-6)  # off: as recorded
    rules = LabelRules(grasp_below=0.06, grasp_command=0.02, twist_deadband=(0.02, 0.02, 0.1))
    actions, ref = chunk_from_motion(CODEC, t, q, 0.05, 30, 1 / 30, t, twist, rules)
    dec = CODEC.decode(actions, ref)
    np.testing.assert_allclose(dec.gripper["right"], np.where(future < 0.06, 0.02, future), atol=1e-6)
    assert (future < 0.06).any() and (future >= 0.06).any()  # both sides of the threshold seen
    mid = 0.05 + (np.arange(30) + 0.5) / 30
    np.testing.assert_allclose(dec.base_twist[:, 1:], 0.0, atol=1e-9)  # the jitter: standing still
    np.testing.assert_allclose(dec.base_twist[mid < 0.58, 0], 0.0, atol=1e-9)
    np.testing.assert_allclose(dec.base_twist[mid > 0.62, 0], 0.3, atol=1e-6)  # the drive kept


def test_topic_maps_are_checked_naming_the_key(tmp_path):
    assert TopicMap.load(SIM_MAP).base_twist == "/odom"
    bad = {"cameras": {"ego": "/a"}}
    with pytest.raises(TopicMapError, match="cameras: needs exactly the views"):
        TopicMap.from_dict(bad)
    with pytest.raises(TopicMapError, match=r"unknown keys \['camras'\]"):
        TopicMap.from_dict({"camras": {}})
    with pytest.raises(TopicMapError, match="task: one of"):
        TopicMap.from_dict({"cameras": MAP.cameras, "task": {"prompt": "x"}})
    with pytest.raises(TopicMapError, match="action_rate_hz: a positive number"):
        TopicMap.from_dict({"cameras": MAP.cameras, "action_rate_hz": 0})
    with pytest.raises(TopicMapError, match="grasp_below and grasp_command go together"):
        TopicMap.from_dict({"cameras": MAP.cameras, "labels": {"grasp_below": 0.06}})
    with pytest.raises(TopicMapError, match=r"twist_deadband: \[vx, vy, wz\]"):
        TopicMap.from_dict({"cameras": MAP.cameras, "labels": {"twist_deadband": [0.1]}})
    with pytest.raises(TopicMapError, match="labels: a mapping of"):
        TopicMap.from_dict({"cameras": MAP.cameras, "labels": {"grasp": 1}})
    ok = TopicMap.from_dict({"cameras": MAP.cameras, "labels": {"grasp_below": 0.06, "grasp_command": 0.02}})
    assert ok.labels == LabelRules(0.06, 0.02) and MAP.labels == LabelRules()  # the sim map: off
    shipped = {p.name: TopicMap.load(p) for p in (ROOT / "config/topic_maps").glob("*.yaml")}
    assert shipped["xr1_sim_teleop.yaml"].labels.grasp_below > 0 and len(shipped) >= 2


def _strip_chunks(src, dst):
    return _rewrite(src, dst, lambda topic, t, ns, data: None if topic == "/xr1/action_chunk" else data)


def test_a_bag_without_the_chunk_topic_trains_on_its_recorded_motion(tiny_demo, tmp_path):
    bag, published, spec = tiny_demo
    plain = _strip_chunks(bag, tmp_path / "teleop_000")
    with pytest.raises(BadRecording, match="missing topics"):
        read_episode(plain, DESC, CODEC, ReaderOptions(require_success=False, min_samples=3))
    e = read_mapped_episode(plain, DESC, CODEC, MAP)
    c = read_episode(bag, DESC, CODEC, ReaderOptions(require_success=False, min_samples=3))
    assert len(e) == FRAMES and e.instruction == c.instruction == spec.instruction
    assert e.actions.shape == (FRAMES, 30, CODEC.layout.dim) and e.committed is None
    assert e.step_dt == pytest.approx(1 / 30)
    # one sample per ego frame, the same state as the expert's reference
    np.testing.assert_allclose(e.stamps, c.stamps)
    np.testing.assert_allclose(e.states, c.states, atol=1e-6)
    for view in e.images:
        np.testing.assert_array_equal(e.images[view], c.images[view])
    # the recorded motion follows the expert's plan: the first actions within the recorder's
    # executed-offset noise (DemoOptions.noise_m, 5 mm), against motions of centimetres
    for arm in DESC.arms:
        pos = CODEC.layout.find("ee_delta_pos", arm).slice
        assert np.abs(e.actions[:, :6, pos] - c.actions[:, :6, pos]).mean() < 0.006, arm
    moving = max(DESC.arms, key=lambda a: np.abs(c.actions[:, :, CODEC.layout.find("ee_delta_pos", a).slice]).sum())
    pos = CODEC.layout.find("ee_delta_pos", moving).slice
    assert np.abs(e.actions[:, 5, pos]).mean() > 0.002  # the moving arm's labels move


def _edit_joint_states(edit):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    def keep(topic, t, ns, data):
        if topic != "/joint_states":
            return data
        msg = deserialize_message(data, JointState)
        msg = edit(msg)
        return None if msg is None else serialize_message(msg)

    return keep


def test_bad_recordings_are_skipped_with_reasons_and_counted(tiny_demo, tmp_path):
    bag, _, _ = tiny_demo
    root = tmp_path / "bags"
    root.mkdir()
    good = _strip_chunks(bag, root / "ep_good")
    _rewrite(good, root / "ep_no_wrist", lambda topic, t, ns, d: None if "left_wrist" in topic else d)

    def rename(msg):
        msg.name = ["joint_that_is_not_there" if n == msg.name[0] else n for n in msg.name]
        return msg
    _rewrite(good, root / "ep_joint", _edit_joint_states(rename))
    count = [0]

    def gap(msg):
        count[0] += 1
        return None if 3 <= count[0] <= 11 else msg  # 9 of 12 states at 15 Hz: 0.6 s missing
    _rewrite(good, root / "ep_gap", _edit_joint_states(gap))
    seen = [0]

    def back(msg):
        seen[0] += 1
        if seen[0] == 6:
            msg.header.stamp.sec, msg.header.stamp.nanosec = 0, 10_000_000
        return msg
    _rewrite(good, root / "ep_back", _edit_joint_states(back))
    hit = [0]

    def nan(msg):
        hit[0] += 1
        if hit[0] == 4:
            msg.position = [float("nan")] + list(msg.position[1:])
        return msg
    _rewrite(good, root / "ep_nan", _edit_joint_states(nan))
    (root / "ep_corrupt").mkdir()
    (root / "ep_corrupt" / "ep_corrupt_0.mcap").write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 64)

    map_file = SIM_MAP  # the shipped map: the recordings have /odom, as the bridge's do
    demos = read_demos([root], DEFAULT_ROBOT, ReaderOptions(topic_map=str(map_file)))
    assert [e.path.name for e in demos.episodes] == ["ep_good"]
    reasons = {Path(k).name: v for k, v in demos.skipped.items()}
    assert reasons["ep_no_wrist"].startswith("missing topics: ['/camera/left_wrist/image_raw']")
    assert reasons["ep_joint"].startswith("unknown joints:") and "joint_names" in reasons["ep_joint"]
    assert reasons["ep_gap"].startswith("gap:")
    assert reasons["ep_back"].startswith("non-monotonic stamps: /joint_states")
    assert reasons["ep_nan"].startswith("NaN: /joint_states")
    assert reasons["ep_corrupt"].startswith("unreadable:")
    report = demos.report()
    assert report["used"] == 1 and report["skipped"] == 6
    assert report["skip_reasons"] == {"missing topics": 1, "unknown joints": 1, "gap": 1,
                                      "non-monotonic stamps": 1, "NaN": 1, "unreadable": 1}
    # nothing usable: one line naming why
    (root / "ep_good" / next(p.name for p in (root / "ep_good").iterdir() if p.suffix == ".mcap")).unlink()
    with pytest.raises(DatasetError) as err:
        read_demos([root], DEFAULT_ROBOT, ReaderOptions(topic_map=str(map_file)))
    assert len(str(err.value).splitlines()) == 1
    assert "no usable recording among 6" in str(err.value) and "NaN: /joint_states" in str(err.value)


def test_train_takes_a_bag_without_chunks_through_a_topic_map(tiny_demo, tiny_teleop_demo,
                                                             tmp_path):
    """`data record --no-chunk-topic` bags (the bridge's topics only) train through a map."""
    import shutil

    from rosbags.highlevel import AnyReader

    from xr1_policy_node.model import Policy
    from xr1_policy_node.train.__main__ import main
    from xr1_policy_node.train.preset import init_small_checkpoint

    bag, _, spec = tiny_demo
    with AnyReader([tiny_teleop_demo]) as r:
        topics = set(r.topics)
    assert "/xr1/action_chunk" not in topics and "/joint_states" in topics
    assert {"/camera/ego/image_raw", "/instruction", "/sim/milestones"} <= topics
    # the same episode as the chunk-recording: the same samples and motion, the labels derived
    e = read_mapped_episode(tiny_teleop_demo, DESC, CODEC, MAP)
    c = read_mapped_episode(_strip_chunks(bag, tmp_path / "stripped"), DESC, CODEC, MAP)
    np.testing.assert_allclose(e.stamps, c.stamps)
    np.testing.assert_allclose(e.actions, c.actions, atol=1e-6)
    shutil.copytree(tiny_teleop_demo, tmp_path / "bags" / "teleop_000")
    map_file = SIM_MAP  # the shipped map: the recordings have /odom, as the bridge's do
    init = init_small_checkpoint(tmp_path / "init", seed=1, instructions=[spec.instruction])
    args = ["--data", str(tmp_path / "bags"), "--init", str(init), "--out", str(tmp_path / "run"),
            "--steps", "2", "--batch-size", "2", "--val-episodes", "0", "--include-failed",
            "--export", str(tmp_path / "policy")]
    with pytest.raises(DatasetError, match="missing topics"):  # without the map: no chunk topic
        main(args)
    assert main([*args, "--topic-map", str(map_file)]) == 0
    policy = Policy.from_checkpoint(tmp_path / "policy")
    assert policy.cfg.chunk_size == 30
