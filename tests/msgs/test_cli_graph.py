"""The graph verbs of `python -m xr1_msgs_py` (topic info/type/bw, node, param, service,
action) against a real rclpy node in another process (cli_peer.py, one per module).

Each command is the real one, in its own process: it creates a DDS participant and discovers
the graph itself, which on this machine takes 0.1 to 3 s (Fast DDS's announcement period), so
the commands of a test run side by side. Positive lookups pass a long --spin-time (they return
as soon as the graph has settled), negative ones a short one (they wait it out).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from msgs_helpers import ROOT, Proc, cli_args

pytest.importorskip("test_msgs", reason="test_msgs (ros-jazzy-test-msgs) brings the action type")

PEER = Path(__file__).with_name("cli_peer.py")
NODE = "/cli_test/peer"
FOUND = ("--spin-time", "30")
ABSENT = ("--spin-time", "1")


@pytest.fixture(scope="module")
def peer():
    proc = Proc([sys.executable, str(PEER)], stdin=True)
    proc.wait_line(lambda line: line == "READY", timeout=60)
    yield proc
    proc.stop()


def run_all(*commands: tuple[str, ...], timeout: float = 120) -> list[subprocess.CompletedProcess]:
    """Run CLI commands side by side; their results in order."""
    procs = [subprocess.Popen(cli_args(*c), cwd=ROOT, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for c in commands]
    try:
        done = []
        for c, p in zip(commands, procs, strict=True):
            out, err = p.communicate(timeout=timeout)
            done.append(subprocess.CompletedProcess(c, p.returncode, out, err))
        return done
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()


def section(lines: list[str], title: str) -> list[str]:
    """The entries under `  title:` in `node info` output."""
    rest = lines[lines.index(f"  {title}:") + 1:]
    return rest[:next((i for i, line in enumerate(rest) if not line.startswith("    ")), len(rest))]


def test_topic_and_node_verbs(peer):
    (typ, info, info_v, typ_absent, info_absent, nodes, nodes_all, node_info, node_hidden,
     node_absent) = run_all(
        ("topic", "type", "/cli_test/chatter", *FOUND),
        ("topic", "info", "/cli_test/chatter", *FOUND),
        ("topic", "info", "-v", "/cli_test/cmd", *FOUND),
        ("topic", "type", "/cli_test/nope", *ABSENT),
        ("topic", "info", "/cli_test/nope", *ABSENT),
        ("node", "list", *FOUND),
        ("node", "list", "--all", *FOUND),
        ("node", "info", NODE, *FOUND),
        ("node", "info", NODE, "--include-hidden", *FOUND),
        ("node", "info", "/cli_test/nope", *ABSENT))
    assert (typ.returncode, typ.stdout) == (0, "std_msgs/msg/String\n"), typ.stderr
    assert info.stdout == "Type: std_msgs/msg/String\nPublisher count: 1\nSubscription count: 0\n"

    blocks = info_v.stdout.split("\n\n")
    assert blocks[:3] == ["Type: geometry_msgs/msg/Twist", "Publisher count: 0",
                          "Subscription count: 1"], info_v.stdout
    endpoint = blocks[3].splitlines()
    assert endpoint[:3] == ["Node name: peer", "Node namespace: /cli_test",
                            "Topic type: geometry_msgs/msg/Twist"]
    assert re.fullmatch(r"Topic type hash: RIHS01_[0-9a-f]{64}", endpoint[3])
    assert endpoint[4] == "Endpoint type: SUBSCRIPTION"
    assert re.fullmatch(r"GID: ([0-9a-f]{2}\.){15}[0-9a-f]{2}", endpoint[5])
    assert endpoint[6:8] == ["QoS profile:", "  Reliability: RELIABLE"]
    assert "  Durability: VOLATILE" in endpoint
    for absent in (typ_absent, info_absent):
        assert absent.returncode == 1 and absent.stdout == ""
        assert absent.stderr == "error: Unknown topic '/cli_test/nope'\n"

    assert NODE in nodes.stdout.splitlines(), nodes.stdout
    assert not any(line.startswith("/_") for line in nodes.stdout.splitlines())  # hidden
    assert any(line.startswith("/_xr1_cli_list_") for line in nodes_all.stdout.splitlines())
    lines = node_info.stdout.splitlines()
    assert lines[0] == NODE
    assert [line for line in lines if re.fullmatch(r"  \S.*:", line)] == [
        "  Subscribers:", "  Publishers:", "  Service Servers:", "  Service Clients:",
        "  Action Servers:", "  Action Clients:"]
    assert section(lines, "Subscribers") == ["    /cli_test/cmd: geometry_msgs/msg/Twist"]
    assert "    /cli_test/chatter: std_msgs/msg/String" in section(lines, "Publishers")
    servers = section(lines, "Service Servers")
    assert "    /cli_test/trigger: std_srvs/srv/Trigger" in servers
    assert f"    {NODE}/set_parameters: rcl_interfaces/srv/SetParameters" in servers
    assert section(lines, "Service Clients") == []
    assert section(lines, "Action Servers") == [
        "    /cli_test/fibonacci: test_msgs/action/Fibonacci"]
    assert "_action" not in node_info.stdout  # hidden topics and services
    assert ("    /cli_test/fibonacci/_action/send_goal: test_msgs/action/Fibonacci_SendGoal"
            in node_hidden.stdout.splitlines())
    assert node_absent.returncode == 1
    assert node_absent.stderr == "error: Unable to find node '/cli_test/nope'\n"


def test_param_list_get_set_describe_dump(peer):
    gets = [("dry_run", "Boolean value is: False"), ("trigger_remaining", "Integer value is: 10"),
            ("control_rate_hz", "Double value is: 100.0"), ("mode", "String value is: slow"),
            ("cameras", "String values are: ['ego', 'left_wrist']")]
    lst, typed, hidden_type, describe, unset, no_node, *got = run_all(
        ("param", "list", NODE, *FOUND),
        ("param", "list", NODE, "--param-type", "--param-prefixes", "limits", *FOUND),
        ("param", "get", NODE, "trigger_remaining", "--hide-type", *FOUND),
        ("param", "describe", NODE, "control_rate_hz", *FOUND),
        ("param", "get", NODE, "nope", *FOUND),
        ("param", "get", "/cli_test/nope", "x", *ABSENT),
        *[("param", "get", NODE, name, *FOUND) for name, _ in gets])
    assert lst.stdout.splitlines() == [f"  {n}" for n in (
        "cameras", "control_rate_hz", "dry_run", "limits.max_speed", "mode",
        "start_type_description_service", "trigger_remaining", "use_sim_time")], lst.stderr
    assert typed.stdout == "  limits.max_speed (type: double)\n"
    assert hidden_type.stdout == "10\n"
    assert describe.stdout == ("Parameter name: control_rate_hz\n  Type: double\n  Description: "
                               "control tick rate [Hz]\n  Constraints:\n    Read only: true\n")
    assert (unset.returncode, unset.stderr) == (1, "error: Parameter not set\n")
    assert (no_node.returncode, no_node.stderr) == (1, "error: Node not found: /cli_test/nope\n")
    for (_name, shown), done in zip(gets, got, strict=True):
        assert (done.returncode, done.stdout) == (0, shown + "\n"), done.stderr

    ok, *refused = run_all(
        ("param", "set", NODE, "dry_run", "true", *FOUND),
        ("param", "set", NODE, "trigger_remaining", "0", *FOUND),
        ("param", "set", NODE, "control_rate_hz", "50.0", *FOUND),
        ("param", "set", NODE, "mode", "7", *FOUND))
    assert (ok.returncode, ok.stdout, ok.stderr) == (0, "Set parameter successful\n", "")
    reasons = ["trigger_remaining: must be >= 1",  # the node's callback
               "Trying to set a read-only parameter: control_rate_hz.",
               "Wrong parameter type, expected 'Type.STRING' got 'Type.INTEGER'"]
    for done, reason in zip(refused, reasons, strict=True):
        assert (done.returncode, done.stdout) == (1, "")
        assert done.stderr == f"Setting parameter failed: {reason}\n"

    (dump,) = run_all(("param", "dump", NODE, *FOUND))
    assert dump.stdout.startswith(f"{NODE}:\n  ros__parameters:\n    cameras:\n    - ego\n")
    assert yaml.safe_load(dump.stdout) == {NODE: {"ros__parameters": {  # only dry_run changed
        "cameras": ["ego", "left_wrist"], "control_rate_hz": 100.0, "dry_run": True,
        "limits": {"max_speed": 1.5}, "mode": "slow", "start_type_description_service": True,
        "trigger_remaining": 10, "use_sim_time": False}}}


def test_service_call_action_send_goal_and_bw(peer):
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    fib = ("action", "send_goal", "/cli_test/fibonacci", "test_msgs/action/Fibonacci")
    set_bool, trigger, no_service, goal, rejected, aborted, bw = run_all(
        ("service", "call", "/cli_test/set_bool", "std_srvs/srv/SetBool", "{data: true}",
         "--timeout", "30"),
        ("service", "call", "/cli_test/trigger", "std_srvs/Trigger", "--timeout", "30"),
        ("service", "call", "/cli_test/none", "std_srvs/srv/Trigger", "--timeout", "1"),
        (*fib, "{order: 5}", "--feedback", "--timeout", "30"),
        (*fib, "{order: 50}", "--timeout", "30"),
        (*fib, "{order: 0}", "--timeout", "30"),
        ("topic", "bw", "/cli_test/chatter", "--duration", "3", *FOUND))
    assert set_bool.returncode == 0, set_bool.stderr
    assert set_bool.stdout.removeprefix("waiting for service to become available...\n") == (
        "requester: making request: std_srvs.srv.SetBool_Request(data=True)\n\n"
        "response:\nstd_srvs.srv.SetBool_Response(success=True, message='got True')\n\n")
    assert trigger.returncode == 0 and re.search(
        r"response:\nstd_srvs.srv.Trigger_Response\(success=True, message='triggered \d+'\)",
        trigger.stdout)
    assert no_service.returncode == 1
    assert "error: service /cli_test/none is not offered (waited 1.0 s)" in no_service.stderr

    out = goal.stdout
    assert goal.returncode == 0, goal.stderr
    assert out.startswith("Waiting for an action server to become available...\n"
                          "Sending goal:\n     order: 5\n\n")
    assert re.search(r"\nGoal accepted with ID: [0-9a-f]{32}\n\n", out)
    assert out.endswith("Result:\n    sequence:\n- 0\n- 1\n- 1\n- 2\n- 3\n- 5\n\n"
                        "Goal finished with status: SUCCEEDED\n")
    feedback = [yaml.safe_load(block)["sequence"] for block in
                re.findall(r"Feedback:\n    (sequence:\n(?:- \d+\n)+)", out)]
    assert feedback and all(f == [0, 1, 1, 2, 3, 5][:len(f)] for f in feedback), out
    assert feedback[-1] == [0, 1, 1, 2, 3, 5]
    assert rejected.returncode == 1 and rejected.stdout.endswith("Goal was rejected.\n")
    assert aborted.returncode == 1
    assert aborted.stdout.endswith("Goal finished with status: ABORTED\n")

    assert bw.returncode == 0 and bw.stdout.startswith("Subscribed to [/cli_test/chatter]\n")
    reports = re.findall(r"([0-9.]+) B/s from (\d+) messages\n\tMessage size mean: ([0-9.]+) B "
                         r"min: (\d+) B max: (\d+) B", bw.stdout)
    assert reports, bw.stdout
    rate, count, mean, lo, hi = reports[-1]
    # The sample on the wire: the CDR of the message, padded to a multiple of 4 bytes.
    size = len(serialize_message(String(data="hello")))
    assert float(mean) == int(lo) == int(hi) and size <= int(lo) < size + 4
    assert int(count) >= 20
    assert abs(float(rate) - 20 * int(lo)) < 0.3 * 20 * int(lo)  # the peer publishes at 20 Hz
