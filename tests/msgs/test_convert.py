"""numpy <-> message conversions: exact round trips (hypothesis) and loud failures."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sensor_msgs.msg import Image, JointState

from xr1_msgs_py import (
    ENCODINGS,
    ActionChunkData,
    JointArrays,
    MessageError,
    chunk_to_msg,
    image_to_numpy,
    joint_state_to_numpy,
    msg_to_chunk,
    ns_to_stamp,
    numpy_to_image,
    numpy_to_joint_state,
    sec_to_stamp,
    stamp_to_ns,
    stamp_to_sec,
)

_DTYPES = {"u1": np.uint8, "u2": np.uint16, "f4": np.float32}


@st.composite
def images(draw):
    encoding = draw(st.sampled_from(sorted(ENCODINGS)))
    enc = ENCODINGS[encoding]
    h = draw(st.integers(1, 24))
    w = draw(st.integers(1, 24))
    byteorder = draw(st.sampled_from("<>"))
    dtype = np.dtype(_DTYPES[enc.dtype]).newbyteorder(byteorder)
    seed = draw(st.integers(0, 2**32 - 1))
    raw = np.random.default_rng(seed).integers(0, 256, h * w * enc.channels * enc.itemsize,
                                               dtype=np.uint8)
    arr = raw.view(dtype).reshape(h, w, enc.channels)
    if enc.dtype == "f4":
        arr = np.nan_to_num(arr, nan=0.5, posinf=1.0, neginf=-1.0)  # NaN != NaN; keep exactness checkable
    return encoding, arr


@settings(max_examples=150, deadline=None)
@given(images(), st.floats(0, 2e9, allow_nan=False))
def test_image_round_trip_is_exact(case, stamp):
    encoding, arr = case
    msg = numpy_to_image(arr, encoding, stamp=stamp, frame_id="cam")
    assert msg.step == arr.shape[1] * arr.shape[2] * arr.dtype.itemsize
    assert msg.is_bigendian == int(arr.dtype.byteorder == ">" and arr.dtype.itemsize > 1)
    back = image_to_numpy(msg)
    assert back.shape == arr.shape and back.dtype == arr.dtype
    np.testing.assert_array_equal(back, arr)
    assert msg.header.frame_id == "cam"
    assert abs(stamp_to_sec(msg.header.stamp) - stamp) < 1e-6


@settings(max_examples=80, deadline=None)
@given(st.integers(1, 16), st.integers(1, 16), st.integers(0, 9), st.sampled_from(["rgb8", "mono8", "mono16"]))
def test_image_with_row_padding_is_read_through_step(h, w, pad, encoding):
    enc = ENCODINGS[encoding]
    arr = np.arange(h * w * enc.channels, dtype=_DTYPES[enc.dtype]).reshape(h, w, enc.channels)
    row = w * enc.channels * enc.itemsize
    step = row + pad * enc.itemsize
    padded = np.full((h, step), 0xAB, dtype=np.uint8)
    padded[:, :row] = arr.view(np.uint8).reshape(h, row)
    msg = Image(height=h, width=w, encoding=encoding, step=step, data=padded.tobytes(),
                is_bigendian=0)
    np.testing.assert_array_equal(image_to_numpy(msg), arr)


def test_image_view_shares_memory_and_bgr_view_reorders():
    arr = np.random.default_rng(1).integers(0, 256, (4, 5, 3), dtype=np.uint8)
    msg = numpy_to_image(arr, "bgr8")
    view = image_to_numpy(msg)
    assert np.shares_memory(view, np.frombuffer(msg.data, np.uint8))
    np.testing.assert_array_equal(image_to_numpy(msg, "rgb8"), arr[:, :, ::-1])
    with pytest.raises(MessageError, match="encoding"):
        image_to_numpy(msg, "mono8")


def test_big_endian_mono16_values_are_honoured():
    msg = Image(height=1, width=2, encoding="mono16", step=4, is_bigendian=1,
                data=bytes([0x01, 0x02, 0x00, 0x03]))
    assert image_to_numpy(msg)[0, :, 0].tolist() == [0x0102, 0x0003]
    msg.is_bigendian = 0
    assert image_to_numpy(msg)[0, :, 0].tolist() == [0x0201, 0x0300]


@pytest.mark.parametrize(("change", "field"), [
    ({"encoding": "yuv422_fancy"}, "encoding"),
    ({"step": 11}, "step"),               # less than width 4 x 3 bytes
    ({"data": bytes(12 * 3 - 1)}, "data"),  # truncated
    ({"data": bytes(12 * 3 + 12)}, "data"),  # one row too many: no silent reshape
    ({"encoding": "mono16", "step": 7, "data": bytes(21)}, "step"),  # odd step for 2-byte pixels
])
def test_bad_image_raises_naming_the_field(change, field):
    values = {"height": 3, "width": 4, "encoding": "rgb8", "step": 12, "data": bytes(36)}
    values.update(change)
    with pytest.raises(MessageError) as err:
        image_to_numpy(Image(**values))
    assert err.value.field == field and f"Image.{field}" in str(err.value)


@pytest.mark.parametrize(("array", "encoding", "problem"), [
    (np.zeros((4, 4, 3), np.uint8), "weird8", "unsupported encoding"),
    (np.zeros((4, 4, 4), np.uint8), "rgb8", "shape"),
    (np.zeros((4, 4), np.uint8), "rgb8", "shape"),
    (np.zeros((4, 4, 3), np.float32), "rgb8", "dtype"),
    (np.zeros((4, 4), np.uint8), "mono16", "dtype"),
])
def test_bad_array_for_image_raises(array, encoding, problem):
    with pytest.raises(MessageError, match=problem):
        numpy_to_image(array, encoding)


_NAMES = st.lists(st.text("abcdefghij_", min_size=1, max_size=8), min_size=1, max_size=12,
                  unique=True)


@settings(max_examples=150, deadline=None)
@given(_NAMES, st.data())
def test_joint_state_round_trip_in_any_order(names, data):
    n = len(names)
    floats = st.floats(allow_nan=False, width=64)
    pos = np.array(data.draw(st.lists(floats, min_size=n, max_size=n)))
    vel = data.draw(st.one_of(st.none(), st.lists(floats, min_size=n, max_size=n)))
    order = data.draw(st.permutations(names))
    subset = order[: data.draw(st.integers(1, n))]
    msg = numpy_to_joint_state(names, pos, vel, stamp=3.5)
    got = joint_state_to_numpy(msg, subset)
    index = [names.index(j) for j in subset]
    assert got.names == tuple(subset)
    np.testing.assert_array_equal(got.position, pos[index])
    if vel is None:
        assert got.velocity is None
    else:
        np.testing.assert_array_equal(got.velocity, np.array(vel)[index])
    assert got.effort is None and got.stamp == 3.5
    assert not got.position.flags.writeable
    own = joint_state_to_numpy(msg)
    assert own.names == tuple(names)
    np.testing.assert_array_equal(own.position, pos)


@pytest.mark.parametrize(("kwargs", "field", "problem"), [
    ({"name": ["a", "a"], "position": [1.0, 2.0]}, "name", "duplicate"),
    ({"name": ["a", "b"], "position": [1.0]}, "position", "1 values for 2 names"),
    ({"name": ["a", "b"], "position": [1.0, 2.0], "velocity": [1.0]}, "velocity", "1 values"),
    ({"name": ["a", "b"], "position": [1.0, 2.0], "effort": [1.0, 2.0, 3.0]}, "effort", "3 values"),
    ({"name": ["a", "b"], "position": []}, "position", "required"),
    ({"name": ["a"], "position": [1.0]}, "name", "missing joints ['b']"),
])
def test_bad_joint_state_raises_naming_the_field(kwargs, field, problem):
    with pytest.raises(MessageError, match=re.escape(problem)) as err:
        joint_state_to_numpy(JointState(**kwargs), ["a", "b"])
    assert err.value.field == field


def test_joint_order_errors_and_array_shape_errors():
    msg = numpy_to_joint_state(["a", "b"], [1.0, 2.0])
    with pytest.raises(MessageError, match="duplicate"):
        joint_state_to_numpy(msg, ["a", "a"])
    with pytest.raises(MessageError, match="position"):
        numpy_to_joint_state(["a", "b"], [1.0, 2.0, 3.0])
    with pytest.raises(MessageError, match="velocity"):
        numpy_to_joint_state(["a", "b"], [1.0, 2.0], velocity=np.zeros((2, 1)))
    with pytest.raises(MessageError, match="duplicate"):
        numpy_to_joint_state(["a", "a"], [1.0, 2.0])
    # Empty velocity / effort are fine, as in ROS.
    assert joint_state_to_numpy(msg, ["b"]).velocity is None


def _chunk(actions: np.ndarray, **kw) -> ActionChunkData:
    values = dict(actions=actions, stamp=10.25, chunk_id=3, episode_id=1, step_dt=1 / 30,
                  layout_version="v1", prefix_length=2, source="ckpt", inference_latency=0.1,
                  reference=JointArrays(("base_x", "torso_lift"), np.array([0.5, 0.1]),
                                        np.array([0.0, 0.2]), stamp=10.25))
    values.update(kw)
    return ActionChunkData(**values)


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 40), st.integers(1, 64), st.integers(0, 2**32 - 1), st.integers(0, 2**64 - 1))
def test_chunk_round_trip_is_exact(h, d, seed, chunk_id):
    actions = np.random.default_rng(seed).normal(size=(h, d)).astype(np.float32)
    sent = _chunk(actions, chunk_id=chunk_id, prefix_length=min(2, h))
    msg = chunk_to_msg(sent)
    assert (msg.horizon, msg.action_dim) == (h, d)
    got = msg_to_chunk(msg)
    np.testing.assert_array_equal(got.actions, actions)
    assert got.actions.dtype == np.float32 and not got.actions.flags.writeable
    assert (got.chunk_id, got.episode_id, got.prefix_length) == (chunk_id, 1, min(2, h))
    assert (got.step_dt, got.layout_version, got.source, got.inference_latency) == (
        1 / 30, "v1", "ckpt", 0.1)
    assert got.stamp == 10.25 and got.horizon == h and got.action_dim == d
    assert got.reference.names == ("base_x", "torso_lift")
    np.testing.assert_array_equal(got.reference.position, [0.5, 0.1])
    np.testing.assert_array_equal(got.reference.velocity, [0.0, 0.2])


@pytest.mark.parametrize(("kw", "field"), [
    ({"actions": np.zeros(5, np.float32)}, "actions"),
    ({"actions": np.full((3, 2), np.nan, np.float32)}, "actions"),
    ({"actions": np.zeros((3, 0), np.float32)}, "action_dim"),
    ({"prefix_length": 4}, "prefix_length"),
    ({"step_dt": 0.0}, "step_dt"),
    ({"chunk_id": -1}, "chunk_id"),
])
def test_bad_chunk_raises_naming_the_field(kw, field):
    values = {"actions": np.zeros((3, 2), np.float32)}
    values.update(kw)
    with pytest.raises(MessageError) as err:
        chunk_to_msg(_chunk(**values))
    assert err.value.field == field


def test_bad_chunk_message_raises_naming_the_field():
    msg = chunk_to_msg(_chunk(np.zeros((3, 2), np.float32)))
    msg.horizon = 4
    with pytest.raises(MessageError, match="actions: has 6 values, expected horizon 4"):
        msg_to_chunk(msg)
    msg = chunk_to_msg(_chunk(np.zeros((3, 2), np.float32)))
    msg.reference_state.position = [1.0]
    with pytest.raises(MessageError) as err:
        msg_to_chunk(msg)
    assert err.value.field == "reference_state.position"


def test_the_runtime_chunk_converts_both_ways_in_joint_order():
    """ChunkFields (the runtime's Chunk extends it) <-> message: the reference state is named
    on the way out and put back in the asked joint order; joints the message lacks are a
    MessageError on reference_state.name, and the message's own checks still apply."""
    from dataclasses import dataclass

    from xr1_msgs_py.chunk import chunk_fields_to_msg, msg_to_chunk_fields
    from xr1_msgs_py.chunk_fields import ChunkFields

    @dataclass(frozen=True)
    class Extended(ChunkFields):  # as runtime.chunk.Chunk extends it
        image_stamp: float = math.nan

    names = ("a", "b", "c")
    sent = ChunkFields(chunk_id=7, episode_id=2, stamp=4.5, step_dt=1 / 30,
                       actions=np.arange(6, dtype=np.float32).reshape(3, 2),
                       reference_q=np.array([0.1, 0.2, 0.3]), prefix_length=1, source="s",
                       inference_latency=0.05, layout_version="1")
    msg = chunk_fields_to_msg(sent, names)
    assert list(msg.reference_state.name) == list(names) and msg.layout_version == "1"
    got = msg_to_chunk_fields(msg, ("c", "a"), Extended, image_stamp=4.0)
    assert type(got) is Extended and got.image_stamp == 4.0
    np.testing.assert_array_equal(got.reference_q, [0.3, 0.1])
    np.testing.assert_array_equal(got.actions, sent.actions)
    assert (got.chunk_id, got.episode_id, got.stamp, got.step_dt, got.prefix_length, got.source,
            got.inference_latency) == (7, 2, 4.5, 1 / 30, 1, "s", 0.05)
    with pytest.raises(MessageError) as err:
        msg_to_chunk_fields(msg, ("a", "z"))
    assert err.value.field == "reference_state.name" and "'z'" in str(err.value)
    msg.horizon = 4
    with pytest.raises(MessageError, match="actions: has 6 values"):
        msg_to_chunk_fields(msg, names)
    with pytest.raises(MessageError) as err:
        chunk_fields_to_msg(ChunkFields(1, 1, 0.0, 0.0, sent.actions, sent.reference_q), names)
    assert err.value.field == "step_dt"


@given(st.integers(-(2**31) * 10**9, (2**31 - 1) * 10**9 + 999_999_999))
def test_stamp_ns_round_trip_is_exact(ns):
    stamp = ns_to_stamp(ns)
    assert 0 <= stamp.nanosec < 10**9
    assert stamp_to_ns(stamp) == ns


@given(st.floats(-2e9, 2e9, allow_nan=False))
def test_stamp_seconds_round_trip_to_the_nanosecond(sec):
    assert abs(stamp_to_sec(sec_to_stamp(sec)) - sec) <= 1e-9 + abs(sec) * 1e-15


def test_bad_stamps_raise():
    with pytest.raises(MessageError, match="finite"):
        sec_to_stamp(math.inf)
    with pytest.raises(MessageError, match="int32"):
        sec_to_stamp(3e9)
