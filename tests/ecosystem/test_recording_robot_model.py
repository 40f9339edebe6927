"""A bag Foxglove can draw the robot from: the recorder (default topics) records a live bridge
that published robot_description and /tf_static before the recording began; read back with
rosbags and with mcap + mcap-ros2-support (decoding from the embedded schemas, as Foxglove
does), the TF chain in the bag composes to MuJoCo's EE pose."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import mujoco
import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mujoco_fk import mujoco_site_pose
from rclpy.executors import SingleThreadedExecutor
from rosbags.highlevel import AnyReader

from sim_bridge.tf_tree import chain, edges_of
from xr1_msgs_py import COMMAND_QOS

REPO = Path(__file__).resolve().parents[2]
SCENE = REPO / "sim_bridge/assets/pick_place.xml"
CAMERAS = ("ego", "left_wrist", "right_wrist")
PY = sys.executable


def stop(proc: subprocess.Popen, timeout: float = 30) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=10)
    return proc.stdout.read() if proc.stdout else ""


def wait_until(cond, timeout: float, what: str, executor) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        executor.spin_once(timeout_sec=0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def record_demo(bag: Path) -> None:
    """Bridge up first (latched topics sent), then the recorder, then 2 s of driving."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    bridge = subprocess.Popen([PY, "-m", "sim_bridge", "--config", "config/sim.yaml", "--speed", "1"],
                              cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True)
    recorder = None
    # A context of its own: the default one belongs to tests that init and shut it down.
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node(f"bag_test_driver_{os.getpid()}", context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    try:
        wait_until(lambda: node.count_publishers("/tf") and node.count_publishers("/camera/ego/camera_info"),
                   90, "the bridge's robot state", executor)
        time.sleep(1.0)  # robot_description and /tf_static were published well before recording
        recorder = subprocess.Popen(
            [PY, "-m", "xr1_policy_node.recording", "record", "--out", str(bag), "--use-sim-time",
             "--flush-interval", "0.2"],
            cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        wait_until(lambda: node.count_subscribers("/tf_static") and node.count_subscribers("/robot_description")
                   and node.count_subscribers("/camera/right_wrist/camera_info"), 60,
                   "the recorder's subscriptions", executor)
        pub = node.create_publisher(Twist, "/cmd_vel", COMMAND_QOS)
        twist = Twist()
        twist.linear.x, twist.angular.z = -0.15, 0.4  # backwards: forwards the arms meet the table
        for _ in range(40):
            pub.publish(twist)
            executor.spin_once(timeout_sec=0.05)
        pub.publish(Twist())
        time.sleep(0.5)
        out = stop(recorder, timeout=60)
        assert recorder.returncode == 0, out
    finally:
        if recorder is not None:
            recorder.kill()
        executor.shutdown()
        node.destroy_node()
        ctx.try_shutdown()
        out = stop(bridge)
        assert "Traceback" not in out, out


def test_a_recorded_demo_has_the_robot_model_tf_and_camera_info(tmp_path):
    bag = tmp_path / "bag"
    record_demo(bag)
    got: dict[str, list] = {}
    types: dict[str, str] = {}
    with AnyReader([bag]) as reader:
        for conn, _, raw in reader.messages():
            got.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
            types[conn.topic] = conn.msgtype
    # the latched ones, though sent before the recorder started
    assert len(got["/robot_description"]) == 1 and len(got["/tf_static"]) == 1
    assert ET.fromstring(got["/robot_description"][0].data).tag == "robot"
    assert types["/tf"] == types["/tf_static"] == "tf2_msgs/msg/TFMessage"
    assert types["/odom"] == "nav_msgs/msg/Odometry"
    for cam in CAMERAS:
        images, infos = got[f"/camera/{cam}/image_raw"], got[f"/camera/{cam}/camera_info"]
        assert len(images) > 10
        headers = {(i.header.stamp.sec, i.header.stamp.nanosec, i.header.frame_id) for i in infos}
        # each image has its camera info, with the same header (but where one of the two
        # subscriptions matched or ended a moment before the other)
        missing = [im for im in images[2:-2] if
                   (im.header.stamp.sec, im.header.stamp.nanosec, im.header.frame_id) not in headers]
        assert not missing, f"{cam}: {len(missing)} images without their camera info"
        assert infos[0].header.frame_id == f"{cam}_camera_optical_frame"
    # the TF chain odom -> ... -> EE at a joint state's stamp is MuJoCo's EE pose for it
    model = mujoco.MjModel.from_xml_path(str(SCENE))
    stamp = lambda m: (m.header.stamp.sec, m.header.stamp.nanosec)  # noqa: E731
    js = {stamp(m): m for m in got["/joint_states"]}
    tf = [m for m in got["/tf"] if stamp(m.transforms[0]) in js]
    assert len(tf) > 50
    static = edges_of(got["/tf_static"][0])
    for msg in (tf[len(tf) // 2], tf[-1]):
        state = js[stamp(msg.transforms[0])]
        edges = [*static, *edges_of(msg)]
        for site in ("left_ee", "right_ee"):
            np.testing.assert_allclose(chain(edges, "odom", site),
                                       mujoco_site_pose(model, state.name, state.position, site),
                                       atol=1e-6)
    final = js[stamp(tf[-1].transforms[0])]
    assert abs(final.position[list(final.name).index("base_yaw")]) > 0.2  # the base turned
    # Foxglove's way: the mcap reader decodes /tf from the schema embedded in the file alone
    with open(next(bag.glob("*.mcap")), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        decoded = next(m for _, ch, _, m in reader.iter_decoded_messages(topics=["/tf"]))
        schemas = {s.name for s in reader.get_summary().schemas.values()}
    assert {"tf2_msgs/msg/TFMessage", "sensor_msgs/msg/CameraInfo", "nav_msgs/msg/Odometry"} <= schemas
    assert decoded.transforms[0].header.frame_id == "odom"


def test_the_local_tf2_msgs_is_jazzys_tf2_msgs():
    """Built by scripts/build_msgs.sh from upstream's .msg files: the same type hashes as the
    tf2_msgs of a Jazzy install (rosbags ships those definitions), so peers match /tf."""
    from rosbags.typesys import Stores, get_typestore

    from xr1_msgs_py.bag.schema import message_schema

    jazzy = get_typestore(Stores.ROS2_JAZZY)
    for name in ("tf2_msgs/msg/TFMessage", "tf2_msgs/msg/TF2Error"):
        assert message_schema(name).type_hash == jazzy.hash_rihs01(name), name
