"""The robot's model, TF, odometry and camera info on the ROS graph (the sim bridge's stand-in
for robot_state_publisher, the base controller and the camera drivers of a real robot).

- `robot_description` (std_msgs/String): the URDF generated from the sim's MJCF
  (xr1_policy_node.kinematics.urdf), latched (reliable, transient local, depth 1) as
  robot_state_publisher publishes it.
- `/tf_static`: the URDF's fixed joints (sites, cameras, optical frames), latched, once.
- `/tf`: the moving joints from each joint state (same stamp), plus REP-105 odom -> base_link.
- `odom` (nav_msgs/Odometry): frame odom, child base_link, twist in base_link.
- `<camera>/camera_info` beside each `<camera>/image_raw`: the intrinsics MuJoCo renders with,
  the same header as the image.
/tf and /tf_static are global as tf2 has them; the other names are relative (a namespace moves
them). `frame_prefix` is put before every frame id, like robot_state_publisher's, so several
robots can share one /tf.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import mujoco
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header, String
from tf2_msgs.msg import TFMessage

from sim_bridge.camera_info import Intrinsics, camera_intrinsics
from sim_bridge.odometry import PlanarOdometry
from sim_bridge.sim import JointStateSample
from sim_bridge.tf_tree import Edge, TfTree
from xr1_msgs_py import qos, topics

TF_TOPIC, TF_STATIC_TOPIC = topics.TF, topics.TF_STATIC
ODOM_FRAME = "odom"
LATCHED_QOS, TF_QOS = qos.LATCHED_QOS, qos.TF_QOS
camera_info_topic = topics.camera_info_topic


def camera_info_msg(k: Intrinsics, header: Header) -> CameraInfo:
    msg = CameraInfo(header=header, width=k.width, height=k.height, distortion_model="plumb_bob")
    msg.d = [0.0] * 5
    msg.k = k.k.ravel().tolist()
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return msg


class RobotStatePublisher:
    """Publishes robot_description, /tf_static at construction; tf + odom per joint state;
    CameraInfo for the images. Call from any one thread per method family."""

    def __init__(self, node: Node, model: mujoco.MjModel, urdf: str, *, frame_prefix: str,
                 description_topic: str, odom_topic: str,
                 cameras: Mapping[str, tuple[str, str, str]], width: int, height: int) -> None:
        """cameras: key -> (MJCF camera, frame id, image topic) of the cameras that render."""
        self.tree = TfTree(urdf)
        self.prefix = frame_prefix
        self.odometry = PlanarOdometry(model, self.tree.root)
        self.intrinsics = {k: camera_intrinsics(model, cam, width, height)
                           for k, (cam, _, _) in cameras.items()}
        missing = sorted(f for _, f, _ in cameras.values() if f not in self.tree.links)
        if missing:
            raise ValueError(f"image frame ids {missing} are not links of robot_description")
        self.camera_frames = {k: self.frame(f) for k, (_, f, _) in cameras.items()}
        self.pub_description = node.create_publisher(String, description_topic, LATCHED_QOS)
        self.pub_static = node.create_publisher(TFMessage, TF_STATIC_TOPIC, LATCHED_QOS)
        self.pub_tf = node.create_publisher(TFMessage, TF_TOPIC, TF_QOS)
        self.pub_odom = node.create_publisher(Odometry, odom_topic, qos.ROBOT_STATE_QOS)
        self.pub_info = {k: node.create_publisher(CameraInfo, camera_info_topic(t),
                                                  qos.ROBOT_STATE_QOS)
                         for k, (_, _, t) in cameras.items()}
        self._cache: dict[str, TransformStamped] = {}
        self.pub_description.publish(String(data=urdf))
        self.pub_static.publish(TFMessage(transforms=self._stamped(self.tree.fixed(), Time())))

    def frame(self, name: str) -> str:
        return self.prefix + name

    def _stamped(self, edges: Iterable[Edge], stamp: Time) -> list[TransformStamped]:
        """Messages of the edges; one TransformStamped per child frame is kept and refilled,
        since building ~25 fresh ones per joint state cost the physics thread ~1 ms."""
        out = []
        for e in edges:
            t = self._cache.get(e.child)
            if t is None:
                t = self._cache[e.child] = TransformStamped()
                t.header.frame_id = self.prefix + e.parent
                t.child_frame_id = self.prefix + e.child
            t.header.stamp = stamp
            tr, q = t.transform.translation, t.transform.rotation
            tr.x, tr.y, tr.z = (float(v) for v in e.translation)
            q.x, q.y, q.z, q.w = (float(v) for v in e.rotation)
            out.append(t)
        return out

    def publish_joint_state(self, js: JointStateSample, stamp: Time) -> None:
        """/tf of the moving joints and odom -> base_link, and `odom`, at the joint state's stamp."""
        pos = dict(zip(js.names, js.position.tolist(), strict=True))
        vel = dict(zip(js.names, js.velocity.tolist(), strict=True))
        odo = self.odometry(pos, vel)
        base = Edge(ODOM_FRAME, self.tree.root, odo.translation, odo.rotation)
        transforms = self._stamped([base, *self.tree.moving(pos)], stamp)
        self.pub_tf.publish(TFMessage(transforms=transforms))
        msg = Odometry()
        msg.header = transforms[0].header
        msg.child_frame_id = transforms[0].child_frame_id
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        p.x, p.y, p.z = (float(v) for v in odo.translation)
        q.x, q.y, q.z, q.w = (float(v) for v in odo.rotation)
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        lin.x, lin.y, lin.z = (float(v) for v in odo.linear)
        ang.x, ang.y, ang.z = (float(v) for v in odo.angular)
        self.pub_odom.publish(msg)

    def publish_camera_info(self, key: str, header: Header) -> None:
        """CameraInfo of camera `key` with the header of the image it belongs to."""
        self.pub_info[key].publish(camera_info_msg(self.intrinsics[key], header))
