"""cmd_vel as TwistStamped. A module of its own: the commands module keeps a bridge running
for all its tests, and a second bridge on the domain would mix its joint states in."""

from __future__ import annotations

import time

from sim_rosprobe import ORDER, Probe, start_bridge, stop_bridge


def test_cmd_vel_as_twist_stamped_when_configured():
    """cmd_vel_stamped: the bridge takes geometry_msgs/TwistStamped, as Jazzy's mobile base
    controllers do, and drives the base by it."""
    import rclpy
    from geometry_msgs.msg import TwistStamped

    from xr1_msgs_py.qos import COMMAND_QOS

    proc = start_bridge("--speed", "3", "--no-cameras", "--ros-args", "-p", "cmd_vel_stamped:=true")
    probe = Probe()
    ctx = rclpy.Context()  # a participant of its own: the probe has a Twist on /cmd_vel
    rclpy.init(context=ctx)
    sender = rclpy.create_node("stamped_sender", context=ctx)
    try:
        probe.wait_for(lambda: probe.joint_states and probe.task, 60, "bridge start")
        pub = sender.create_publisher(TwistStamped, "/cmd_vel", COMMAND_QOS)
        # At 3x speed the 2 sim-s drive lasts 0.7 s: send only once the bridge is matched.
        probe.wait_for(lambda: pub.get_subscription_count() > 0, 30, "bridge subscribed")
        with probe.lock:
            probe.joint_states.clear()
        t0 = probe.sim_time()
        while probe.sim_time() - t0 < 2.0:
            msg = TwistStamped()
            msg.header.frame_id = "base_link"
            msg.twist.linear.x = -0.2
            pub.publish(msg)
            time.sleep(0.02)
        pub.publish(TwistStamped())
        probe.wait_sim(1.0)
        with probe.lock:
            js = list(probe.joint_states)
        ix = ORDER.index("base_x")
        assert js[-1].position[ix] < js[0].position[ix] - 0.1, "the base did not drive backwards"
    finally:
        sender.destroy_node()
        ctx.try_shutdown()
        probe.close()
        out = stop_bridge(proc)
        assert "Traceback" not in out, out
