"""`python -m xr1_msgs_py topic ...` against plain-rclpy peers in other processes."""

from __future__ import annotations

import json
import re
import subprocess

import pytest
from msgs_helpers import ROOT, cli_args, peer_args

from xr1_msgs_py.cli import main


def _run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(cli_args(*args), cwd=ROOT, capture_output=True, text=True,
                          timeout=timeout)


def test_pub_once_reaches_a_subscriber_in_another_process(spawn):
    peer = spawn(peer_args("sub", [{"topic": "/cli/pub", "type": "geometry_msgs/msg/Twist",
                                    "reliability": "reliable"}]), stdin=True)
    peer.wait_line(lambda line: line == "READY", timeout=60)
    done = _run("topic", "pub", "--once", "/cli/pub", "geometry_msgs/Twist",
                "{linear: {x: 0.5}, angular: {z: -1}}")
    assert done.returncode == 0, done.stderr
    line = peer.wait_line(lambda line: line.startswith("{"), timeout=30)
    msg = json.loads(line)["msg"]
    assert msg["linear"] == {"x": 0.5, "y": 0.0, "z": 0.0}
    assert msg["angular"]["z"] == -1.0


def test_echo_once_prints_a_message_of_another_process_with_and_without_type(spawn):
    spawn(peer_args("pub", {"topic": "/cli/echo", "type": "std_msgs/msg/String",
                            "values": {"data": "from the peer"}, "rate": 5, "duration": 60}))
    typed = spawn(cli_args("topic", "echo", "/cli/echo", "std_msgs/msg/String", "--once",
                           "--timeout", "45"))
    untyped = spawn(cli_args("topic", "echo", "/cli/echo", "--once", "--field", "data",
                             "--timeout", "45"))
    listing = spawn(cli_args("topic", "list", "-t", "--spin-time", "4"))
    assert typed.p.wait(timeout=60) == 0, typed.stderr_if_done()
    assert "".join(typed.all) == "data: from the peer\n---\n"
    assert untyped.p.wait(timeout=60) == 0, untyped.stderr_if_done()
    assert "".join(untyped.all) == "from the peer\n---\n"
    assert listing.p.wait(timeout=60) == 0, listing.stderr_if_done()
    assert "/cli/echo [std_msgs/msg/String]\n" in listing.all


def test_hz_reports_the_true_rate_within_ten_percent(spawn):
    publisher = spawn(peer_args("pub", {"topic": "/cli/hz", "type": "std_msgs/msg/String",
                                        "values": {"data": "tick"}, "rate": 20, "duration": 14}))
    hz = spawn(cli_args("topic", "hz", "/cli/hz", "--window", "60", "--duration", "12"))
    assert hz.p.wait(timeout=60) == 0, hz.stderr_if_done()
    assert publisher.p.wait(timeout=60) == 0, publisher.stderr_if_done()
    true_rate = json.loads(publisher.all[-1])["rate"]
    rates = [float(m.group(1)) for m in re.finditer(r"average rate: ([0-9.]+)", "".join(hz.all))]
    assert rates, hz.all
    assert abs(rates[-1] - true_rate) < 0.1 * true_rate, (rates, true_rate)
    assert abs(true_rate - 20.0) < 1.0  # the peer kept its schedule


@pytest.mark.parametrize(("args", "expected"), [
    (("topic", "pub", "/x", "std_msgs/msg/Nope", "{data: a}"), "unknown message type"),
    (("topic", "pub", "/x", "nopkg/msg/String", "{data: a}"), "no installed message package"),
    (("topic", "pub", "/x", "std_msgs/msg/String", "{data: [}"), "not valid YAML"),
    (("topic", "pub", "/x", "std_msgs/msg/String", "- a list"), "YAML mapping"),
    (("topic", "pub", "/x", "std_msgs/msg/String", "{dat: a}"), "field 'dat'"),
    (("topic", "pub", "/x", "geometry_msgs/msg/Twist", "{linear: {x: fast}}"), "linear.x"),
    (("topic", "pub", "/x", "std_msgs/msg/UInt8", "{data: 300}"), "field 'data'"),
    (("topic", "echo", "/x", "std_msgs/msg/String", "--field", "nope"), "'nope' is not a field"),
    (("topic", "echo", "/x", "bad_type_name"), "invalid message type"),
])
def test_bad_input_exits_non_zero_and_says_what_is_wrong(args, expected, capsys):
    assert main(list(args)) == 1
    assert expected in capsys.readouterr().err


def test_bad_input_exit_status_of_the_real_command():
    done = _run("topic", "pub", "/x", "std_msgs/msg/String", "{nope: 1}")
    assert done.returncode == 1
    assert "field 'nope'" in done.stderr and done.stdout == ""
    done = _run("topic", "pub", "/x", "std_msgs/msg/Strin", "{data: a}")
    assert done.returncode == 1 and "unknown message type 'std_msgs/msg/Strin'" in done.stderr
    done = _run("topic", "echo", "/cli/silent", "std_msgs/msg/String", "--once", "--timeout", "2")
    assert done.returncode == 1 and "no message on /cli/silent" in done.stderr
