"""`robots` as a ROS parameter: a read-only string array, set (empty) in every role, so that
get_parameters / `param dump` answer for every parameter; overrides from the command line."""

from __future__ import annotations

import dataclasses

import pytest

from xr1_policy_node.runtime.config import NodeConfig


@pytest.mark.parametrize("cfg, ros_args, robots", [
    (NodeConfig(), [], ()),
    (NodeConfig(role="fleet", robots=("robot1", "robot2")), [], ("robot1", "robot2")),
    (NodeConfig(), ["-p", "role:=fleet", "-p", "robots:=[a, /site/b]"], ("a", "site/b")),
])
def test_robots_parameter_is_a_read_only_string_array(cfg, ros_args, robots):
    import rclpy
    from rclpy.parameter import Parameter

    from xr1_msgs_py.params import declare_params
    from xr1_policy_node.node import LIVE_PARAMETERS

    ctx = rclpy.Context()
    rclpy.init(args=["test", "--ros-args", *ros_args], context=ctx)
    try:
        node = rclpy.create_node("xr1_fleet_params_test", context=ctx)
        got = declare_params(node, cfg, live=LIVE_PARAMETERS)
        assert got.robots == robots
        names = [f.name for f in dataclasses.fields(NodeConfig)]
        assert len(node.get_parameters(names)) == len(names)  # none unset
        p = node.get_parameter("robots")
        # (as given: the config drops the leading "/" of a namespace)
        assert p.type_ == Parameter.Type.STRING_ARRAY
        assert tuple(r.lstrip("/") for r in p.value) == robots
        assert node.describe_parameter("robots").read_only
        res = node.set_parameters([Parameter("robots", Parameter.Type.STRING_ARRAY, ["x"])])
        assert not res[0].successful
        node.destroy_node()
    finally:
        ctx.try_shutdown()
