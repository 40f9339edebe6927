"""Parameters the ROS way, through the real parameter services of a running node: the command
line wins, live parameters apply at once, the rest is read-only, bad values are refused."""

from __future__ import annotations

import time

import pytest
from node_helpers import bridge_args, node_args, publish_cli, wait_until

pytestmark = pytest.mark.slow
NODE = "/xr1_policy_node"


def _call(probe, srv_type, name, request):
    return probe.call(srv_type, f"{NODE}/{name}", request)


def _set(probe, name, value):
    from rcl_interfaces.srv import SetParameters
    from rclpy.parameter import Parameter

    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return _call(probe, SetParameters, "set_parameters", req).results[0]


def _get(probe, name):
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python

    res = _call(probe, GetParameters, "get_parameters", GetParameters.Request(names=[name]))
    return parameter_value_to_python(res.values[0])


def test_parameters_the_ros_way(procs, probe):
    from rcl_interfaces.srv import DescribeParameters

    procs("bridge", bridge_args())
    # The config says sim time; the command line says otherwise, and the command line wins.
    node = procs("node", node_args("--set", "scripted_policy=wave", "--set", "use_sim_time=true",
                                   "--ros-args", "-p", "use_sim_time:=false",
                                   "-p", "time_base:=receive"))
    probe.wait_status(lambda s: s.commands_published > 0, 120, "node publishing")
    assert _get(probe, "use_sim_time") is False and _get(probe, "time_base") == "receive"
    publish_cli("/instruction", "std_msgs/msg/String", "{data: 'wave'}")
    # DEGRADED: running with late chunks, as a loaded machine makes them.
    probe.wait_status(lambda s: s.mode_name in ("RUNNING", "DEGRADED"), 60, "running")

    # A live parameter: dry_run stops the commands at once, and brings them back.
    res = _set(probe, "dry_run", True)
    assert res.successful, res.reason
    time.sleep(0.5)
    t0 = time.monotonic()
    time.sleep(1.0)
    assert probe.commands_since(t0) == [] and probe.last_status().dry_run
    assert _set(probe, "dry_run", False).successful
    wait_until(lambda: len(probe.commands_since(t0)) > 20, 10, "commands again")

    # Refused, with a reason, and nothing changes.
    res = _set(probe, "checkpoint", "/elsewhere")
    assert not res.successful and "read-only" in res.reason, res.reason
    res = _set(probe, "trigger_remaining", 0)
    assert not res.successful and "trigger_remaining" in res.reason, res.reason
    assert _get(probe, "trigger_remaining") == 10
    res = _set(probe, "dry_run", 3)  # wrong type
    assert not res.successful
    res = _set(probe, "use_sim_time", True)
    assert not res.successful and "cannot change while the node runs" in res.reason
    assert _set(probe, "trigger_remaining", 12).successful and _get(probe, "trigger_remaining") == 12

    d = _call(probe, DescribeParameters, "describe_parameters",
              DescribeParameters.Request(names=["dry_run", "checkpoint", "control_rate_hz"]))
    by = {x.name: x for x in d.descriptors}
    assert "publish no command" in by["dry_run"].description and not by["dry_run"].read_only
    assert by["checkpoint"].read_only and by["control_rate_hz"].read_only
    assert by["control_rate_hz"].description
    assert node.alive()


def test_relative_paths_resolve_from_any_directory(tmp_path, monkeypatch):
    from pathlib import Path

    from xr1_policy_node.__main__ import load_config, parse_args
    from xr1_policy_node.paths import REPO_ROOT, resolve_path

    monkeypatch.chdir(tmp_path)
    assert Path(resolve_path("config/node.yaml")) == REPO_ROOT / "config/node.yaml"
    cfg = load_config(parse_args([]))  # the default --config, from a foreign directory
    assert Path(resolve_path(cfg.robot_description)).is_file()
    (tmp_path / "config").mkdir()  # the working directory comes first
    (tmp_path / "config/node.yaml").write_text("xr1_policy_node:\n  ros__parameters:\n    dry_run: true\n")
    assert load_config(parse_args([])).dry_run is True
