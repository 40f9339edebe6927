"""robot_description, /tf, /tf_static, odom and camera_info from a live bridge (a `python -m
sim_bridge` subprocess), read by a real rclpy probe that joins after they were published."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET

import mujoco
import numpy as np
import pytest
from geometry_msgs.msg import Twist
from mujoco_fk import mujoco_site_pose
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo
from sim_rosprobe import CAMERA_TOPICS, REPO, Probe, start_bridge, stop_bridge, traj
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

from sim_bridge.robot_state import LATCHED_QOS, TF_QOS
from sim_bridge.tf_tree import chain, edges_of
from xr1_msgs_py import stamp_to_sec

SCENE = REPO / "sim_bridge/assets/pick_place.xml"


def watch(probe: Probe) -> dict[str, list]:
    """Subscribe the probe to the robot-state topics (late: the latched ones were sent already)."""
    got: dict[str, list] = {"description": [], "static": [], "tf": [], "odom": [],
                            **{f"info/{k}": [] for k in CAMERA_TOPICS}}
    n = probe.node
    n.create_subscription(String, "robot_description", probe._keep(got["description"]), LATCHED_QOS)
    n.create_subscription(TFMessage, "/tf_static", probe._keep(got["static"]), LATCHED_QOS)
    n.create_subscription(TFMessage, "/tf", probe._keep(got["tf"]), TF_QOS)
    n.create_subscription(Odometry, "odom", probe._keep(got["odom"]), 10)
    for key, topic in CAMERA_TOPICS.items():
        n.create_subscription(CameraInfo, topic.replace("image_raw", "camera_info"),
                              probe._keep(got[f"info/{key}"]), 10)
    return got


@pytest.fixture(scope="module")
def bridge():
    proc = start_bridge("--speed", "1")
    probe = Probe()
    try:
        probe.wait_for(lambda: len(probe.images["ego"]) >= 2 and probe.joint_states, 90,
                       "first images and joint states")
        got = watch(probe)
        probe.wait_for(lambda: got["description"] and got["static"] and len(got["tf"]) > 10
                       and all(got[f"info/{k}"] for k in CAMERA_TOPICS), 30, "robot state topics")
        yield probe, got
    finally:
        probe.close()
        out = stop_bridge(proc)
        assert "Traceback" not in out, out


def test_robot_description_is_latched_urdf_of_the_sim_model(bridge):
    probe, got = bridge
    from xr1_policy_node.kinematics import RobotDescription
    from xr1_policy_node.kinematics.urdf import robot_urdf

    desc = RobotDescription.load(REPO / "config/robots/xr1_bimanual/robot.yaml")
    assert got["description"][0].data == robot_urdf(desc, mujoco.MjModel.from_xml_path(str(SCENE)))
    for topic in ("/robot_description", "/tf_static"):
        (info,) = probe.node.get_publishers_info_by_topic(topic)
        qos = info.qos_profile
        assert qos.durability == DurabilityPolicy.TRANSIENT_LOCAL, topic
        assert qos.reliability == ReliabilityPolicy.RELIABLE, topic  # (depth is not discovered)


def test_tf_static_holds_the_fixed_frames(bridge):
    _, got = bridge
    static = {t.child_frame_id: t for t in got["static"][0].transforms}
    optical = {"ego_camera_optical_frame", "left_wrist_camera_optical_frame",
               "right_wrist_camera_optical_frame"}
    assert optical | {"left_ee", "right_ee", "ego_camera"} <= set(static)
    assert static["ego_camera_optical_frame"].header.frame_id == "ego_camera"
    links = {link.get("name") for link in ET.fromstring(got["description"][0].data).iter("link")}
    assert set(static) <= links


def test_tf_chain_to_the_ee_is_mujocos_ee_pose_while_the_robot_drives(bridge):
    probe, got = bridge
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    twist = Twist()
    twist.linear.x, twist.angular.z = -0.2, 0.3  # backwards: forwards the arms meet the table
    for _ in range(40):  # 2 s: the base drives and turns, the left arm moves
        probe.pub_twist.publish(twist)
        probe.pub_traj.publish(traj(["left_arm_joint1", "left_arm_joint4"], [0.6, -1.5], 0.3))
        time.sleep(0.05)
    with probe.lock:
        js = {stamp_to_sec(m.header.stamp): m for m in probe.joint_states[-100:]}
        tf = [m for m in got["tf"][-100:] if stamp_to_sec(m.transforms[0].header.stamp) in js]
        odom = list(got["odom"][-50:])
        static = edges_of(got["static"][0])
    assert len(tf) > 20, "the /tf stamps are the joint states' stamps"
    msg = tf[-1]
    state = js[stamp_to_sec(msg.transforms[0].header.stamp)]
    assert abs(state.position[list(state.name).index("base_x")]) > 0.05  # the base moved
    edges = [*static, *edges_of(msg)]
    for site in ("left_ee", "right_ee"):
        expected = mujoco_site_pose(model, state.name, state.position, site)
        np.testing.assert_allclose(chain(edges, "odom", site), expected, atol=1e-6)
    # odom: REP-105 frames, the base's pose, and its twist in base_link
    o = odom[-1]
    assert (o.header.frame_id, o.child_frame_id) == ("odom", "base_link")
    assert o.twist.twist.linear.x == pytest.approx(-0.2, abs=0.02)
    assert o.twist.twist.linear.y == pytest.approx(0.0, abs=0.02)
    assert o.twist.twist.angular.z == pytest.approx(0.3, abs=0.03)
    probe.pub_twist.publish(Twist())


def test_camera_info_beside_each_image_with_the_same_header(bridge):
    probe, got = bridge
    probe.wait_sim(0.5)
    with probe.lock:
        images = {k: list(v[-10:]) for k, v in probe.images.items()}
        infos = {k: list(got[f"info/{k}"]) for k in CAMERA_TOPICS}
    for key in CAMERA_TOPICS:
        by_stamp = {(stamp_to_sec(i.header.stamp), i.header.frame_id): i for i in infos[key]}
        matched = [by_stamp.get((stamp_to_sec(im.header.stamp), im.header.frame_id))
                   for im in images[key]]
        assert sum(m is not None for m in matched) >= len(images[key]) - 2, key  # in flight
        info = next(m for m in matched if m is not None)
        assert (info.width, info.height) == (224, 224)
        fy = 112.0 / np.tan(np.radians({"ego": 70.0}.get(key, 75.0) / 2))
        np.testing.assert_allclose(info.k, [fy, 0, 111.5, 0, fy, 111.5, 0, 0, 1])
