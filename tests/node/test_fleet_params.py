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


def test_fleet_takes_live_parameters_for_every_robot_and_refuses_the_rest():
    """`ros2 param set` on the fleet node: a live parameter reaches every robot's controller
    at once; an out-of-range value, or a parameter that cannot change while running, is
    refused with a reason and changes nothing."""
    import rclpy
    from rclpy.parameter import Parameter

    from xr1_policy_node.fleet_node import FleetNode

    ctx = rclpy.Context()
    rclpy.init(args=["test"], context=ctx)
    cfg = NodeConfig(role="fleet", robots=("robot1", "robot2"), scripted_policy="wave",
                     worker="thread", use_sim_time=False)
    node = FleetNode(cfg, "xr1_fleet_live_params_test", context=ctx)
    try:
        node.trigger_configure()
        assert all(r.ctl is not None for r in node.robots)
        res = node.set_parameters([Parameter("trigger_remaining", Parameter.Type.INTEGER, 5),
                                   Parameter("max_prefix_steps", Parameter.Type.INTEGER, 3)])
        assert all(r.successful for r in res), res
        for r in node.robots:
            assert (r.ctl.cfg.trigger_remaining, r.ctl.cfg.max_prefix_steps) == (5, 3)
            assert r.ctl.cfg.role == "inference" and r.ctl.loop.cfg.trigger_remaining == 5
        bad = node.set_parameters([Parameter("trigger_remaining", Parameter.Type.INTEGER, 0)])
        assert not bad[0].successful and "trigger_remaining" in bad[0].reason
        ro = node.set_parameters([Parameter("control_rate_hz", Parameter.Type.DOUBLE, 50.0)])
        assert not ro[0].successful
        for r in node.robots:
            assert r.ctl.cfg.trigger_remaining == 5 and r.ctl.cfg.control_rate_hz == 100.0
        node.trigger_cleanup()
    finally:
        node.destroy_node()
        ctx.try_shutdown()
