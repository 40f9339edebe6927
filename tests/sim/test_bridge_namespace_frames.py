"""A namespaced bridge with a frame prefix: its robot_description and odom move into the
namespace, /tf stays global with prefixed frames. A module of its own: beside another module's
bridge in the root namespace, that one's /odom and /tf would mix in."""

from __future__ import annotations

from nav_msgs.msg import Odometry
from sim_rosprobe import Probe, start_bridge, stop_bridge
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from sim_bridge.robot_state import LATCHED_QOS, TF_QOS


def test_namespace_moves_the_robot_topics_and_frame_prefix_the_frames():
    proc = start_bridge("--speed", "1", "--no-cameras", "--ros-args", "-r", "__ns:=/robot1",
                        "-p", "frame_prefix:=robot1/")
    probe = Probe()
    try:
        got = {"description": [], "tf": [], "odom": []}
        n = probe.node
        n.create_subscription(String, "/robot1/robot_description", probe._keep(got["description"]),
                              LATCHED_QOS)
        n.create_subscription(TFMessage, "/tf", probe._keep(got["tf"]), TF_QOS)
        n.create_subscription(Odometry, "/robot1/odom", probe._keep(got["odom"]), 10)
        probe.wait_for(lambda: got["description"] and got["tf"] and got["odom"], 90,
                       "robot1's robot state")
        names = {name for name, _ in n.get_topic_names_and_types()}
        assert {"/tf", "/tf_static", "/robot1/odom", "/robot1/robot_description"} <= names
        assert not {"/odom", "/robot_description"} & names
        assert not [t for t in names if t.endswith("camera_info")]  # no cameras, no camera info
        with probe.lock:
            t = got["tf"][-1].transforms[0]
            o = got["odom"][-1]
        assert (t.header.frame_id, t.child_frame_id) == ("robot1/odom", "robot1/base_link")
        assert (o.header.frame_id, o.child_frame_id) == ("robot1/odom", "robot1/base_link")
    finally:
        probe.close()
        out = stop_bridge(proc)
        assert "Traceback" not in out, out
