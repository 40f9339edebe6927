"""set_message_fields / message_to_yaml / get_message_class and the TopicHz logic (no ROS graph)."""

from __future__ import annotations

import math

import pytest
import yaml

from xr1_msgs_py.hz import TopicHz
from xr1_msgs_py.msgtools import (
    FieldError,
    MessageTypeError,
    get_field,
    get_message_class,
    message_to_dict,
    message_to_yaml,
    set_message_fields,
    type_name_of,
)


def test_type_names_in_both_spellings():
    assert get_message_class("std_msgs/msg/String") is get_message_class("std_msgs/String")
    assert type_name_of(get_message_class("xr1_msgs/ActionChunk")) == "xr1_msgs/msg/ActionChunk"
    for bad in ("String", "std_msgs/srv/String", "a/b/c/d", "std_msgs/msg/Nope", "nopkg/msg/X"):
        with pytest.raises(MessageTypeError):
            get_message_class(bad)


def test_nested_fill_and_yaml_round_trip():
    cls = get_message_class("trajectory_msgs/msg/JointTrajectory")
    values = {"header": {"frame_id": "base"}, "joint_names": ["a", "b"],
              "points": [{"positions": [1, 2.5], "time_from_start": {"sec": 1, "nanosec": 5}}]}
    msg = set_message_fields(cls(check_fields=True), values)
    assert msg.points[0].positions.tolist() == [1.0, 2.5]
    again = set_message_fields(cls(check_fields=True), yaml.safe_load(message_to_yaml(msg)))
    assert again == msg


def test_now_and_auto_stamps():
    header = get_message_class("std_msgs/Header")
    m = set_message_fields(header(check_fields=True), {"stamp": "now"})
    assert m.stamp.sec > 1_600_000_000
    js = set_message_fields(get_message_class("sensor_msgs/JointState")(check_fields=True),
                            {"header": "auto"})
    assert js.header.stamp.sec > 1_600_000_000


@pytest.mark.parametrize(("type_name", "values", "path"), [
    ("std_msgs/String", {"dat": "x"}, "dat"),
    ("geometry_msgs/Twist", {"linear": {"w": 1.0}}, "linear.w"),
    ("geometry_msgs/Twist", {"linear": 3}, "linear"),
    ("geometry_msgs/Twist", {"linear": {"x": "fast"}}, "linear.x"),
    ("std_msgs/Bool", {"data": 1}, "data"),
    ("std_msgs/Int32", {"data": 1.5}, "data"),
    ("std_msgs/UInt8", {"data": 256}, "data"),
    ("sensor_msgs/JointState", {"position": "1, 2"}, "position"),
    ("sensor_msgs/Imu", {"orientation_covariance": [0.0] * 8}, "orientation_covariance"),
    ("trajectory_msgs/JointTrajectory", {"points": [{"positions": [1, None]}]}, "points[0].positions[1]"),
])
def test_bad_values_name_the_dotted_field(type_name, values, path):
    with pytest.raises(FieldError) as err:
        set_message_fields(get_message_class(type_name)(check_fields=True), values)
    assert err.value.path == path


def test_echo_style_truncation_and_field_access():
    js = set_message_fields(get_message_class("sensor_msgs/JointState")(check_fields=True),
                            {"name": ["j"] * 3, "position": [0.5] * 200})
    d = message_to_dict(js, truncate_length=128)
    assert len(d["position"]) == 129 and d["position"][-1] == "..."
    assert len(message_to_dict(js, truncate_length=None)["position"]) == 200
    assert message_to_dict(js, no_arr=True)["position"] == "<sequence length: 200>"
    assert get_field(js, "header.frame_id") == ""
    with pytest.raises(FieldError, match="'stmp' is not a field of header"):
        get_field(js, "header.stmp")


def test_hz_rate_and_window():
    hz = TopicHz(window_size=10)
    assert hz.stats() is None
    hz.record(0)
    assert hz.stats() is None
    for i in range(1, 50):
        hz.record(i * 50_000_000 + (5_000_000 if i % 2 else 0))  # 20 Hz with jitter
    s = hz.stats()
    assert s.window == 10 and math.isclose(s.rate, 20.0, rel_tol=0.01)
    assert math.isclose(s.min_delta, 0.045) and math.isclose(s.max_delta, 0.055)
    assert math.isclose(s.std_dev, 0.005, rel_tol=1e-6)
    assert s.format().startswith("average rate: 20.000")
    hz.record(10)  # clock went backwards: start over
    assert hz.stats() is None
    with pytest.raises(ValueError):
        TopicHz(0)
