"""ROS messages of one robot -> rerun entities, the same for a recorded bag and the live graph.

`RerunLogger.log(name, msg, t)` takes a message under its name relative to the robot's
namespace (`camera/ego/image_raw`, `xr1/plan/left`; the globals `/tf`, `/tf_static`,
`/diagnostics` as they are) and the time it belongs to (its header stamp when it has one, else
when it was received; node clock, so sim time under the sim). Topics it does not know are
ignored, so a bag without the plan topics shows what it has.

Entities (what the blueprint in `layout.py` lays out):
  cameras/<key>                 the three camera streams (raw, or JPEG with --jpeg-quality)
  world/robot                   the robot as its TF tree: a bone from each frame's parent to it,
                                in the tree's root (odom), at most every TF_PERIOD_S
  world/robot_model             the robot's links as the URDF draws them (rerun's own URDF
                                importer), each on its link's frame
  world/tf                      every TF edge as a rerun frame relation (parent_frame ->
                                child_frame), the moving ones at most every TF_PERIOD_S; the
                                tree's root hangs from the world entity (tf#/world)
  robot_description             the URDF's text
  world/plan/<arm>              each chunk's planned EE path (xr1/plan/<arm>), put in odom by TF
  world/executed/<arm>          the EE path of the last seconds (xr1/executed/<arm>)
  world/markers/<ns>            xr1/plan/markers: committed prefix, new part, gripper, start
  gripper/<arm>/measured|commanded, base/cmd_vel/vx|vy|wz     timelines
  chunks/inference_latency_ms, chunks/prefix_length             one point per chunk
  status/...                    latencies and the chunk-clock scale (from /diagnostics)
  events                        instructions, mode changes and faults, as text
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import rerun as rr

from xr1_msgs_py.image import image_to_numpy
from xr1_msgs_py.stamps import stamp_to_sec
from xr1_policy_node.kinematics.urdf import parse_urdf
from xr1_policy_node.viz.tf_buffer import TfBuffer, homogeneous

CAMERA_KEYS = ("ego", "left_wrist", "right_wrist")
ARMS = ("left", "right")
TIMELINE = "ros_time"
# Colours of the paths (RGB): planned as the markers draw them, executed paler.
PLAN_RGB = {"left": (38, 140, 255), "right": (255, 140, 26)}
EXECUTED_RGB = {"left": (150, 210, 255), "right": (255, 210, 150)}
TF_PERIOD_S = 0.1  # [s] the robot is redrawn at most this often (the bridge sends TF at 50 Hz)
WALL_CLOCK_S = 1e9  # stamps beyond this are epoch times (a real robot), not sim time


def stamp_of(msg, fallback: float) -> float:
    """The message's header stamp [s], or `fallback` when it has none (or a zero one)."""
    header = getattr(msg, "header", None)
    if header is not None:
        t = stamp_to_sec(header.stamp)
        if t > 0:
            return t
    return fallback


class RerunLogger:
    """Logs one robot's messages into the current rerun recording."""

    def __init__(self, recording: rr.RecordingStream | None = None, jpeg_quality: int = 0) -> None:
        """`jpeg_quality`: 1..100 stores the camera images as JPEG (a tenth of the memory, but
        the page decodes each frame it shows, slowly without a GPU); 0 stores them raw."""
        self.rec = recording
        self.jpeg_quality = jpeg_quality
        self._mode = ""
        self._faults: tuple[str, ...] = ()
        self._urdf = ""
        self._wall: bool | None = None  # stamps are epoch times (a robot) or sim time
        self.counts: dict[str, int] = {}
        self.tf = TfBuffer()
        self.root = "odom"  # the TF tree's root: the world entity's frame
        self._robot_drawn = -math.inf
        self._moving: dict[str, tuple] = {}  # child -> (parent, xyz, xyzw): the newest /tf edge
        self._hung_root = ""  # the root last hung from tf#/world

    # ------------------------------------------------------------------ time
    def _at(self, t: float) -> None:
        if self._wall is None:
            self._wall = t > WALL_CLOCK_S
        if self._wall:
            rr.set_time(TIMELINE, timestamp=t, recording=self.rec)
        else:
            rr.set_time(TIMELINE, duration=t, recording=self.rec)

    def _log(self, path: str, *what, static: bool = False) -> None:
        rr.log(path, *what, static=static, recording=self.rec)

    # ------------------------------------------------------------------ dispatch
    def log(self, name: str, msg, t: float) -> bool:
        """Log `msg` (topic `name`, relative to the robot's namespace) at `t` [s]; False when
        the topic is not one the viewer shows."""
        handler = self._handler(name)
        if handler is None:
            return False
        t = stamp_of(msg, t)
        self._at(t)
        handler(name, msg, t)
        self.counts[name] = self.counts.get(name, 0) + 1
        return True

    def _handler(self, name: str):
        if name.startswith("camera/") and name.endswith("/image_raw"):
            return self._image
        return {
            "robot_description": self._robot,
            "/tf": self._tf,
            "/tf_static": self._tf,
            "joint_states": self._joints,
            "joint_trajectory_controller/joint_trajectory": self._command,
            "cmd_vel": self._cmd_vel,
            "xr1/action_chunk": self._chunk,
            "xr1/status": self._status,
            "/diagnostics": self._diagnostics,
            "instruction": self._instruction,
            "xr1/plan/left": self._path,
            "xr1/plan/right": self._path,
            "xr1/executed/left": self._path,
            "xr1/executed/right": self._path,
            "xr1/plan/markers": self._markers,
        }.get(name)

    # ------------------------------------------------------------------ handlers
    def _image(self, name: str, msg, t: float) -> None:
        key = name.split("/")[1]
        img = rr.Image(np.ascontiguousarray(image_to_numpy(msg, "rgb8")))
        self._log(f"cameras/{key}", img.compress(self.jpeg_quality) if self.jpeg_quality else img)

    def _robot(self, name: str, msg, t: float) -> None:
        if msg.data == self._urdf:
            return  # latched: the same description again
        self._urdf = msg.data
        self._log("robot_description", rr.TextDocument(msg.data, media_type="text/plain"),
                  static=True)
        try:
            visuals = urdf_visuals(msg.data)
        except ValueError as exc:  # rerun's importer would only print its error: say it here
            self._log("events", rr.TextLog(f"robot description not drawn: {exc}", level="WARN"))
            return
        # Its links land on frames named as the URDF's links, which the TF edges below move.
        rr.log_file_from_contents("robot_description.urdf", visuals,
                                  entity_path_prefix="world/robot_model", static=True,
                                  recording=self.rec)
        self._log("events", rr.TextLog(f"robot description: {len(msg.data)} bytes of URDF",
                                       level="INFO"))

    def _tf(self, name: str, msg, t: float) -> None:
        """Into the TF buffer; the robot is drawn from it (a bone from each frame's parent to
        it, in the tree's root, odom) at most every TF_PERIOD_S of stamp time, and its edges
        are given to rerun as frame relations (which move the URDF's links)."""
        static = name == "/tf_static"
        for tr in msg.transforms:
            v, q = tr.transform.translation, tr.transform.rotation
            self.tf.set(tr.header.frame_id, tr.child_frame_id,
                        homogeneous((v.x, v.y, v.z), (q.x, q.y, q.z, q.w)))
            edge = (tr.header.frame_id, (v.x, v.y, v.z), (q.x, q.y, q.z, q.w))
            if static:
                self._relation(tr.child_frame_id, *edge, static=True)
            else:
                self._moving[tr.child_frame_id] = edge
        if static or t < self._robot_drawn + TF_PERIOD_S and t >= self._robot_drawn:
            return
        self._robot_drawn = t
        bones, root = self.tf.bones()
        if bones:
            self.root = root
            self._log("world/robot", rr.LineStrips3D(bones, colors=[(200, 200, 210)],
                                                     radii=[0.008]))
            if root != self._hung_root:  # the tree's root is where the world entity is
                self._hung_root = root
                self._log("world/tf_root", rr.Transform3D(parent_frame="tf#/world",
                                                          child_frame=root), static=True)
        for child, edge in self._moving.items():
            self._relation(child, *edge)

    def _relation(self, child: str, parent: str, xyz, xyzw, static: bool = False) -> None:
        self._log("world/tf", rr.Transform3D(translation=xyz, quaternion=rr.Quaternion(xyzw=xyzw),
                                             parent_frame=parent, child_frame=child),
                  static=static)

    def _joints(self, name: str, msg, t: float) -> None:
        for arm in ARMS:
            j = f"{arm}_gripper"
            if j in msg.name:
                self._log(f"gripper/{arm}/measured",
                          rr.Scalars(float(msg.position[list(msg.name).index(j)])))

    def _command(self, name: str, msg, t: float) -> None:
        if not msg.points:
            return
        names = list(msg.joint_names)
        for arm in ARMS:
            j = f"{arm}_gripper"
            if j in names:
                self._log(f"gripper/{arm}/commanded",
                          rr.Scalars(float(msg.points[0].positions[names.index(j)])))

    def _cmd_vel(self, name: str, msg, t: float) -> None:
        tw = getattr(msg, "twist", msg)  # Twist or TwistStamped
        for key, v in (("vx", tw.linear.x), ("vy", tw.linear.y), ("wz", tw.angular.z)):
            self._log(f"base/cmd_vel/{key}", rr.Scalars(float(v)))

    def _chunk(self, name: str, msg, t: float) -> None:
        if math.isfinite(msg.inference_latency):
            self._log("chunks/inference_latency_ms", rr.Scalars(1e3 * msg.inference_latency))
        self._log("chunks/prefix_length", rr.Scalars(float(msg.prefix_length)))

    def _status(self, name: str, msg, t: float) -> None:
        for key in ("inference_latency_p50", "end_to_end_latency_p50"):
            v = getattr(msg, key)
            if math.isfinite(v):
                self._log(f"status/{key}_ms", rr.Scalars(1e3 * v))
        if msg.mode_name != self._mode:
            self._log("events", rr.TextLog(
                f"mode {self._mode or '-'} -> {msg.mode_name} (episode {msg.episode_id})",
                level="WARN" if msg.mode_name in ("HOLDING", "ESTOP", "DEGRADED") else "INFO"))
            self._mode = msg.mode_name
        faults = tuple(msg.faults)
        if faults != self._faults:
            new = sorted(set(faults) - set(self._faults))
            gone = sorted(set(self._faults) - set(faults))
            text = "faults: " + ", ".join([*(f"+{f}" for f in new), *(f"-{f}" for f in gone)])
            self._log("events", rr.TextLog(text, level="ERROR" if new else "INFO"))
            self._faults = faults

    def _diagnostics(self, name: str, msg, t: float) -> None:
        for st in msg.status:
            for kv in st.values:
                if kv.key == "chunk_clock_scale":
                    try:
                        self._log("status/chunk_clock_scale", rr.Scalars(float(kv.value)))
                    except ValueError:
                        pass
                    return

    def _instruction(self, name: str, msg, t: float) -> None:
        self._log("events", rr.TextLog(f"instruction: {msg.data!r}", level="INFO"))

    def _path(self, name: str, msg, t: float) -> None:
        kind, arm = name.split("/")[1:]
        pts = self._in_world(msg.header.frame_id,
                             [(p.pose.position.x, p.pose.position.y, p.pose.position.z)
                              for p in msg.poses])
        rgb = (PLAN_RGB if kind == "plan" else EXECUTED_RGB).get(arm, (200, 200, 200))
        path = f"world/{kind}/{arm}"
        if len(pts) < 2:
            self._log(path, rr.Clear(recursive=False))
            return
        self._log(path, rr.LineStrips3D([pts], colors=[rgb],
                                        radii=[0.004 if kind == "plan" else 0.003]))

    def _in_world(self, frame: str, pts: list) -> list:
        """Points in `frame` -> the TF root (odom) by the newest transforms; as they are when
        TF does not know the frame (a bag without TF)."""
        root, T = self.tf.in_root(frame)
        if root == frame or not pts:
            return pts
        P = np.asarray(pts, dtype=np.float64) @ T[:3, :3].T + T[:3, 3]
        return [tuple(p) for p in P]

    def _markers(self, name: str, msg, t: float) -> None:
        from visualization_msgs.msg import Marker

        for m in msg.markers:
            if m.action == Marker.DELETEALL:
                self._log("world/markers", rr.Clear(recursive=True))
                continue
            if m.action != Marker.ADD:
                continue
            path = f"world/markers/{m.ns}/{m.id}"
            rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
            if m.type == Marker.SPHERE:
                p = m.pose.position
                pts = [(p.x, p.y, p.z)]
            else:
                pts = [(p.x, p.y, p.z) for p in m.points]
            pts = self._in_world(m.header.frame_id, pts)
            if m.type == Marker.LINE_STRIP and len(pts) >= 2:
                self._log(path, rr.LineStrips3D([pts], colors=[rgba], radii=[m.scale.x / 2]))
            elif m.type in (Marker.SPHERE_LIST, Marker.POINTS, Marker.SPHERE) and pts:
                colors = [(c.r, c.g, c.b, c.a) for c in m.colors] or [rgba]
                self._log(path, rr.Points3D(pts, colors=colors, radii=[m.scale.x / 2]))
            elif m.type == Marker.TEXT_VIEW_FACING:
                self._log("plan_label", rr.TextDocument(m.text))


def urdf_visuals(text: str) -> bytes:
    """The URDF without its collision shapes (the importer draws both, one inside the other)
    and with each visual's named colour written in it (the importer does not look the robot's
    materials up); ValueError saying why when it is not a URDF with links."""
    root = parse_urdf(text)
    if root.find("link") is None:
        raise ValueError("it has no <link>")
    colors = {m.get("name"): m.find("color") for m in root.findall("material")}
    for link in root.iter("link"):
        for shape in link.findall("collision"):
            link.remove(shape)
        for material in link.iter("material"):  # a named robot-level colour, put in place
            if material.find("color") is None and colors.get(material.get("name")) is not None:
                material.append(colors[material.get("name")])
    return ET.tostring(root, encoding="utf-8", xml_declaration=True)
