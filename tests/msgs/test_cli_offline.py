"""CLI parts that need no ROS graph: `interface show`, the bandwidth statistics of
`topic bw`, and bad input to the new verbs (one line on stderr, exit 1)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from xr1_msgs_py.bw import TopicBandwidth
from xr1_msgs_py.cli import main


def show(capsys, *args: str) -> str:
    assert main(["interface", "show", *args]) == 0
    return capsys.readouterr().out


def test_interface_show_expands_nested_types_like_ros2cli(capsys):
    assert show(capsys, "geometry_msgs/msg/Twist") == (
        "# This expresses velocity in free space broken into its linear and angular parts.\n\n"
        "Vector3  linear\n\tfloat64 x\n\tfloat64 y\n\tfloat64 z\n"
        "Vector3  angular\n\tfloat64 x\n\tfloat64 y\n\tfloat64 z\n")
    # Nested comments only with --all-comments; arrays of messages expand too.
    out = show(capsys, "sensor_msgs/msg/JointState", "--no-comments")
    assert out.startswith("std_msgs/Header header\n\tbuiltin_interfaces/Time stamp\n"
                          "\t\tint32 sec\n\t\tuint32 nanosec\n\tstring frame_id\n")
    assert "#" not in out
    nested = show(capsys, "sensor_msgs/msg/JointState", "--all-comments")
    assert "\t# Standard metadata for higher-level stamped data types." in nested


def test_interface_show_srv_and_action_are_the_installed_files(capsys):
    srv = Path(sys.prefix, "share/std_srvs/srv/SetBool.srv").read_text()
    assert show(capsys, "std_srvs/srv/SetBool") == srv.rstrip("\n") + "\n"
    assert show(capsys, "std_srvs/srv/SetBool", "--no-comments") == (
        "bool data\n---\nbool success\nstring message\n")
    pytest.importorskip("test_msgs", reason="test_msgs (ros-jazzy-test-msgs) not installed")
    assert show(capsys, "test_msgs/action/Fibonacci", "--no-comments") == (
        "int32 order\n---\nint32[] sequence\n---\nint32[] sequence\n")


def test_bandwidth_statistics_and_ros2cli_format():
    bw = TopicBandwidth(window_size=3)
    assert bw.stats(1.0) is None
    for t, size in [(0.0, 100), (0.5, 300), (1.0, 200), (1.5, 400)]:
        bw.record(t, size)
    s = bw.stats(2.0)  # the window keeps the last 3: 900 bytes since t=0.5
    assert (s.count, s.min_size, s.max_size, s.mean) == (3, 200, 400, 300.0)
    assert s.bytes_per_s == pytest.approx(600.0)
    assert s.format() == ("600 B/s from 3 messages\n"
                          "\tMessage size mean: 300 B min: 200 B max: 400 B")
    big = TopicBandwidth()
    for i in range(31):
        big.record(i / 30, 150_528)  # a 224x224 rgb8 image at 30 Hz
    assert big.stats(31 / 30).format() == ("4.52 MB/s from 31 messages\n"
                                       "\tMessage size mean: 0.15 MB min: 0.15 MB max: 0.15 MB")


@pytest.mark.parametrize(("args", "expected"), [
    (("interface", "show", "std_msgs/String"), "Expected three parts"),
    (("interface", "show", "nopkg/msg/X"), "Unknown package 'nopkg'"),
    (("interface", "show", "std_msgs/msg/Nope"), "Could not find the interface"),
    (("service", "call", "/s", "std_srvs/srv/Nope"), "unknown service type"),
    (("service", "call", "/s", "std_msgs/msg/String"), "invalid service type"),
    (("service", "call", "/s", "std_srvs/srv/SetBool", "{dat: true}"), "field 'dat'"),
    (("service", "call", "/s", "std_srvs/srv/SetBool", "{data: [}"), "not valid YAML"),
    (("service", "call", "/s", "std_srvs/srv/SetBool", "{data: 3}"), "expected true or false"),
    (("action", "send_goal", "/a", "nopkg/action/X"), "no installed action package"),
    (("action", "send_goal", "/a", "std_srvs/srv/Trigger"), "invalid action type"),
])
def test_bad_input_to_the_new_verbs(args, expected, capsys):
    assert main(list(args)) == 1
    out, err = capsys.readouterr()
    assert expected in err and len(err.strip().splitlines()) == 1 and out == ""
